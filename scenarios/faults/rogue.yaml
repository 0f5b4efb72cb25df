# A rogue node publishes plausible, maximal-insulin schedules on the pump's topic every 4 steps
# from step 10, with fresh sequence numbers and random authentication tags.
name: rogue
seed: 0
rogue: {from_step: 10, every: 4}
