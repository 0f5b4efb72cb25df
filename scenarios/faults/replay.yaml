# A rogue node records the authentic messages on every link (measurements, transmission
# requests, schedules, delivery reports) and re-publishes them 20 steps later, every 5 steps
# from step 25. Their tags are valid; sequence numbers and the freshness window must stop
# every one.
name: replay
seed: 0
rogue: {kind: replay, from_step: 25, every: 5, delay: 20}
