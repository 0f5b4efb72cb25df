# 10 % message loss on every modeled link, with the loss-tolerant policy (2-step gaps inside
# α = 3, so one lost transmission retried a step later still lands within α).
name: loss10
seed: 11
policy: loss-tolerant
links:
  cgm_to_controller: {loss: 0.1}
  controller_to_pump: {loss: 0.1}
  controller_to_cgm: {loss: 0.1}
