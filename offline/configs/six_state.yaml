# A synthetic 6-state benchmark for the offline set computations (bench/bench_offline.py).
# NOT a physiological model and not from the paper: it only exists to measure how the RCI and
# safe-time code scales from n = 3, m = 1 (paper.yaml) to n = 6, m = 2, p = 2.
#
# Two glucose-like third-order chains in controllable canonical form, as in paper.yaml:
#   chain 1 (states 1-3): the paper's model, poles 0.98, 0.965, 0.965
#                         first row [2.91, -2.822625, 0.9126005]
#   chain 2 (states 4-6): a faster chain, poles 0.95, 0.9, 0.9
#                         a1 = -(2*0.9 + 0.95) = -2.75, a2 = 2*0.95*0.9 + 0.9^2 = 2.52,
#                         a3 = -0.95*0.9^2 = -0.7695, first row [2.75, -2.52, 0.7695]
#   weak coupling: the output of chain 1 (state 3) enters the top of chain 2 (state 4) with
#   gain -0.05 (A[3][2] in 0-based indices). A stays stable: |eig| = 0.98, 0.965, 0.965,
#   0.95, 0.9, 0.9 (the coupling is one-way, so A is block lower-triangular).
# Inputs: one insulin-like input per chain (B = -2 on the top state, as in the paper).
# Disturbances: one meal-like disturbance per chain, entering its output state.
# Bounds are the paper's: states +-30, inputs [-10, 100], disturbances [0, 10].
# With aps_offline (HiGHS): C∞ converges in 5 iterations to 19 facets / 203 vertices in about
# 1 s, and α = 3 (X_4 is empty).
name: six_state
sample_time_min: 5
A: [[2.91, -2.822625, 0.9126005, 0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, -0.05, 2.75, -2.52, 0.7695],
    [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]]
B: [[-2.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, -2.0], [0.0, 0.0], [0.0, 0.0]]
E: [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 1.0]]
C: [[0, 0, 1, 0, 0, 0], [0, 0, 0, 0, 0, 1]]
state:       {lower: [-30, -30, -30, -30, -30, -30], upper: [30, 30, 30, 30, 30, 30]}
input:       {lower: [-10, -10], upper: [100, 100]}
disturbance: {lower: [0, 0], upper: [10, 10]}
