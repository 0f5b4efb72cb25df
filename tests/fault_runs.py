"""One run of the fault matrix: the paper's day through the harness (separate processes) with a
fault file, and the checks every faulted run must pass, whatever its fault.

Shared by the fault-matrix files (tests/test_faults.py: forged, replayed and malformed
messages; tests/test_faults_kills.py: nodes killed and restarted; tests/test_faults_loss.py:
lossy links and disturbances outside W), which pytest-xdist runs on different workers.
"""

from __future__ import annotations

from pathlib import Path

from aps_bringup.harness import RunConfig, run
from aps_common.faults import load_fault_plan
from conftest import DAY, PAPER, ROOT

FAULTS = ROOT / "scenarios/faults"
#: The paper's day.
STEPS = 288


def run_with_faults(tmp_path: Path, name: str, faults: Path, policy: str,
                    steps: int = STEPS) -> dict:
    """The summary of one recorded run of ``steps`` steps with the fault file ``faults``."""
    s = run(RunConfig(system_file=PAPER, scenario_file=DAY, policy=policy, steps=steps,
                      out_dir=str(tmp_path / name), faults_file=str(faults), record=True))
    # Nothing outside U, ever, and no node crashed (killed nodes were restarted).
    assert s["deliveries_outside_U"] == 0
    assert all(code == 0 for code in s["exit_codes"].values()), s["exit_codes"]
    # Every step has a delivery record, except while the pump itself is down.
    pump_down = sum(k.get("restart_after", 0) for k in load_fault_plan(faults).kills
                    if k["node"] == "pump")
    assert steps - pump_down <= s["deliveries"] <= steps
    return s
