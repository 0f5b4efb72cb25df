# Meals larger than the model's W = [0, 10] at a few steps: the state leaves C∞, the
# controller raises a safety event and transmits every step until it is back inside.
name: big-meal
seed: 0
disturbance:
  - {step: 60, w: [25.0]}
  - {step: 61, w: [25.0]}
  - {step: 150, w: [40.0]}
  - {step: 230, w: [30.0]}
