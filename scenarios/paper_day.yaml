# One simulated day (288 steps of 5 min) of meals for the paper's model: breakfast at 07:00,
# lunch at 12:00, dinner at 19:00, each the largest meal W allows (w = 10) for 30 min, plus
# a seeded uniform background in [0, 2]; the sum is clipped into W = [0, 10].
name: paper_day
seed: 42
initial_state: [0, 0, 0]
disturbance:
  type: meals
  period: 288
  meals:
    - {step: 84, duration: 6, value: 10}
    - {step: 144, duration: 6, value: 10}
    - {step: 228, duration: 6, value: 10}
  noise: {low: 0.0, high: 2.0}
