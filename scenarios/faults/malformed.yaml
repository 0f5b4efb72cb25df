# Every kind of malformed message, injected by a separate process at a few steps each.
name: malformed
seed: 0
malformed:
  - {step: 20, kind: nan_measurement}
  - {step: 25, kind: inf_measurement}
  - {step: 30, kind: neg_inf_measurement}
  - {step: 35, kind: glucose_out_of_range}
  - {step: 40, kind: unordered_samples}
  - {step: 42, kind: empty_samples}
  - {step: 45, kind: stale_sequence}
  - {step: 50, kind: repeated_sequence}
  - {step: 55, kind: schedule_outside_U}
  - {step: 60, kind: schedule_past}
  - {step: 65, kind: schedule_nan}
  - {step: 70, kind: schedule_wrong_dim}
  - {step: 120, kind: nan_measurement}
  - {step: 121, kind: schedule_outside_U}
