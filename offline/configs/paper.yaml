# Ghosh, Saxena, Kumar, "Self-Triggered Control in Artificial Pancreas": the insulin-glucose
# model of van Heusden et al. (2011), deviations from the basal rate and from 110 mg/dL.
#
# The paper prints A with third row [0 1 1]; that matrix is unstable (an eigenvalue near 1.955)
# and is not the model the paper cites. Van Heusden et al.'s control-relevant model is the
# controllable canonical form with third row [0 1 0]: poles 0.98, 0.965, 0.965, so
#   a1 = -(2*0.965 + 0.98) = -2.91,  a2 = 2*0.98*0.965 + 0.965^2 = 2.822625,
#   a3 = -0.98*0.965^2 = -0.9126005,  first row [-a1 -a2 -a3],  K = -2.
# This file uses [0 1 0]; paper_as_printed.yaml keeps the printed [0 1 1].
name: paper
sample_time_min: 5
A: [[2.91, -2.822625, 0.9126005],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0]]
B: [[-2.0], [0.0], [0.0]]
E: [[0.0], [0.0], [1.0]]
C: [[0, 0, 1]]
state:       {lower: [-30, -30, -30], upper: [30, 30, 30]}
input:       {lower: [-10], upper: [100]}
disturbance: {lower: [0], upper: [10]}
