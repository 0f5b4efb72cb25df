# The worst case of W for glucose: the largest meal at every step (w = upper bound of W).
name: worst_case
seed: 0
disturbance:
  type: worst_case
  value: upper
