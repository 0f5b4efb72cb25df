# A rogue node without the CGM's key publishes a plausible 350 mg/dL on /cgm/measurement every
# 2 steps from step 10, with the next sequence number it sniffed. The controller must refuse
# every one (bad tag): 0 accepted, the estimate stays the true state, no insulin on it.
name: rogue-cgm
seed: 0
rogue: {kind: cgm, from_step: 10, every: 2}
