#!/usr/bin/env bash
# Soak the fault matrix: run its files (tests/test_faults.py, test_faults_kills.py,
# test_faults_loss.py) N times in a row (default 10) and stop at the first failure. Prints one
# line per round and the tally; exit status 1 if any round failed.
#
#   bash tools/soak.sh [N]        (or: make soak N=10)
set -uo pipefail
cd "$(dirname "$0")/.."
N="${1:-10}"
fails=0
for i in $(seq 1 "$N"); do
  t0=$(date +%s)
  if APS_REQUIRE_ROS=1 .venv/bin/python -m pytest -q -p no:cacheprovider \
      tests/test_faults.py tests/test_faults_kills.py tests/test_faults_loss.py \
      --basetemp="${TMPDIR:-/tmp}/aps_soak_run_$i" \
      > "${TMPDIR:-/tmp}/aps_soak_$i.log" 2>&1; then
    echo "round $i/$N: passed ($(tail -1 "${TMPDIR:-/tmp}/aps_soak_$i.log")) in $(( $(date +%s) - t0 )) s"
  else
    fails=$((fails + 1))
    echo "round $i/$N: FAILED in $(( $(date +%s) - t0 )) s, log: ${TMPDIR:-/tmp}/aps_soak_$i.log"
    grep -E "^(FAILED|ERROR)" "${TMPDIR:-/tmp}/aps_soak_$i.log" || true
    break
  fi
done
echo "soak: $i round(s), $fails failed"
[ "$fails" -eq 0 ]
