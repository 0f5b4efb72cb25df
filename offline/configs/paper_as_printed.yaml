# The model exactly as the paper prints it: third row of A is [0 1 1].
# That matrix is unstable (an eigenvalue near 1.955) and is NOT the van Heusden et al. model the
# paper cites (which has third row [0 1 0]; see paper.yaml). Kept to show that the Pre-set
# iteration on it does not converge within a bounded budget.
name: paper_as_printed
sample_time_min: 5
A: [[2.91, -2.822625, 0.9126005],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 1.0]]
B: [[-2.0], [0.0], [0.0]]
E: [[0.0], [0.0], [1.0]]
C: [[0, 0, 1]]
state:       {lower: [-30, -30, -30], upper: [30, 30, 30]}
input:       {lower: [-10], upper: [100]}
disturbance: {lower: [0], upper: [10]}
