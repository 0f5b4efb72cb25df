# The bag recorder is killed (SIGKILL) at step 100 and restarted 4 steps later, writing a
# second bag (bag_1/). The loop does not wait for the recorder, so it is undisturbed; the
# killed bag is recovered by `aps-bag reindex`, and the restarted recorder receives the
# publishers' transient-local history, so the two bags together hold every message.
name: kill-recorder
seed: 0
kill:
  - {node: recorder, at_step: 100, restart_after: 4}
