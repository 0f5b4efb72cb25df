# A rogue node without the controller's key echoes the CGM's latest sequence in transmission
# requests asking it to sleep 1000 steps, every 3 steps from step 5. The CGM must refuse every
# one (bad tag) and keep transmitting every <= α steps.
name: rogue-sleep
seed: 0
rogue: {kind: sleep, from_step: 5, every: 3, sleep_steps: 1000}
