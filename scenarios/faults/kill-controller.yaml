# The controller is killed at step 100 and restarted 4 steps later; meanwhile the pump runs
# out of its buffered plan and falls back to basal, and the CGM keeps retrying.
name: kill-controller
seed: 0
kill:
  - {node: controller, at_step: 100, restart_after: 4}
