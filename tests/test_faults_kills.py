"""The fault matrix, nodes killed and restarted (the controller, the CGM, the pump, the
recorder), each through the harness (separate processes; tests/fault_runs.py).

Expectations come from the fault plans and the paper's guarantee, not from the code under
test: what a plan injects is counted here from the plan itself.
"""

from __future__ import annotations

import itertools

import pytest
import yaml
from aps_common.faults import load_fault_plan
from fault_runs import FAULTS, STEPS, run_with_faults


def test_controller_killed_and_restarted(tmp_path):
    f = FAULTS / "kill-controller.yaml"
    plan = load_fault_plan(f)
    s = run_with_faults(tmp_path, "kill", f, "self-triggered")
    assert s["node_restarts"] == len(plan.kills) == 1
    assert s["state_violations"]["inside_W_guaranteed"] == 0
    assert s["bag_messages_lost"] == 0
    # While the controller is down the CGM keeps transmitting (retries: no acknowledgment
    # comes), so around the kill it transmits on consecutive steps, which a clean
    # self-triggered day (every gap α = 3, STEPS // 3 transmissions) never does.
    kill, alpha = plan.kills[0], 3
    lo, hi = kill["at_step"], kill["at_step"] + kill["restart_after"] + alpha
    tx = s["transmission_steps"]
    retried = [b for a, b in itertools.pairwise(tx) if b - a == 1 and lo <= b <= hi]
    assert len(retried) >= 2, (retried, [t for t in tx if lo - alpha <= t <= hi])
    assert s["transmissions"] > STEPS // 3


@pytest.mark.parametrize("node", ["cgm", "pump"])
def test_cgm_and_pump_kills_are_survived(tmp_path, node):
    f = tmp_path / f"kill-{node}.yaml"
    f.write_text(yaml.safe_dump({"name": f"kill-{node}",
                                 "kill": [{"node": node, "at_step": 30, "restart_after": 3}]}))
    s = run_with_faults(tmp_path, node, f, "self-triggered", steps=72)
    assert s["node_restarts"] == 1
    assert s["state_violations"]["inside_W_guaranteed"] == 0
    assert s["bag_messages_lost"] == 0


def test_recorder_killed_and_restarted_loses_nothing(tmp_path):
    f = FAULTS / "kill-recorder.yaml"
    plan = load_fault_plan(f)
    assert [k["node"] for k in plan.kills] == ["recorder"]
    s = run_with_faults(tmp_path, "krec", f, "self-triggered")
    assert s["node_restarts"] == 1
    # The loop does not wait for the recorder: a clean self-triggered day.
    assert s["transmissions"] == STEPS // 3 and s["state_violations_total"] == 0
    # Two bags (the killed one reindexed); together they hold every published message.
    assert len(s["bag_dirs"]) == 2 and s["bags_reindexed"] == [s["bag_dirs"][0]]
    assert s["bag_messages_lost"] == 0


