# disturbance H has 2 columns, E has 1
# expect-field: disturbance.H
name: bad
sample_time_min: 5
A: [[2.91, -2.822625, 0.9126005],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0]]
B: [[-2.0], [0.0], [0.0]]
E: [[0.0], [0.0], [1.0]]
C: [[0, 0, 1]]
state:       {lower: [-30, -30, -30], upper: [30, 30, 30]}
input:       {lower: [-10], upper: [100]}
disturbance:
  H: [[1, 0], [-1, 0]]
  h: [10, 0]
