# A seeded random disturbance, uniform in W at every step.
name: random
seed: 7
disturbance:
  type: random
