# A synthetic 8-state scaling case for the offline set computations (bench/bench_offline.py):
# a chain of first-order lags, NOT a physiological model and not from the paper.
#
#   x_1(t+1) = 0.8 x_1(t) + u_1(t) + w(t)
#   x_i(t+1) = 0.8 x_i(t) + 0.24 x_(i-1)(t),   i = 2..8   (each lag: pole 0.8, DC gain 1.2)
#   a second input enters state 5 (B[4][1] = 1).
# Every lag amplifies (gain 1.2 > 1), so the box on the downstream states constrains the
# upstream ones and C∞ is a proper subset of X. A is lower-triangular with every eigenvalue
# 0.8 (stable). Boxes: states +-30, inputs +-25, disturbance [0, 20] (entering x_1).
# Results (C∞ facets / vertices, α) are printed by `aps-offline reproduce` and recorded by
# bench/bench_offline.py in bench/results/bench_offline.json.
name: chain8
sample_time_min: 5
A: [[0.8, 0, 0, 0, 0, 0, 0, 0],
    [0.24, 0.8, 0, 0, 0, 0, 0, 0],
    [0, 0.24, 0.8, 0, 0, 0, 0, 0],
    [0, 0, 0.24, 0.8, 0, 0, 0, 0],
    [0, 0, 0, 0.24, 0.8, 0, 0, 0],
    [0, 0, 0, 0, 0.24, 0.8, 0, 0],
    [0, 0, 0, 0, 0, 0.24, 0.8, 0],
    [0, 0, 0, 0, 0, 0, 0.24, 0.8]]
B: [[1, 0],
    [0, 0],
    [0, 0],
    [0, 0],
    [0, 1],
    [0, 0],
    [0, 0],
    [0, 0]]
E: [[1],
    [0],
    [0],
    [0],
    [0],
    [0],
    [0],
    [0]]
C: [[0, 0, 0, 0, 0, 0, 0, 1]]
state:       {lower: [-30, -30, -30, -30, -30, -30, -30, -30], upper: [30, 30, 30, 30, 30, 30, 30, 30]}
input:       {lower: [-25, -25], upper: [25, 25]}
disturbance: {lower: [0], upper: [20]}
