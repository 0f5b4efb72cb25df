"""The fault matrix, where the guarantee is conditional: links losing 10 % and 30 % of their
messages (the loss-tolerant policy against the plain self-triggered one) and disturbances
outside W, each through the harness (separate processes; tests/fault_runs.py).

Expectations come from the fault plans and the paper's guarantee, not from the code under
test: what a plan injects is counted here from the plan itself.
"""

from __future__ import annotations

import pytest
from aps_common.faults import load_fault_plan
from fault_runs import FAULTS, STEPS, run_with_faults


@pytest.mark.parametrize("name", ["loss10", "loss30"])
def test_loss_guarantee_and_loss_tolerant_policy(tmp_path, name):
    f = FAULTS / f"{name}.yaml"
    plan = load_fault_plan(f)
    assert plan.policy == "loss-tolerant"
    tol = run_with_faults(tmp_path, "tolerant", f, "loss-tolerant")
    plain = run_with_faults(tmp_path, "plain", f, "self-triggered")
    for s in (tol, plain):
        # With every disturbance inside W, the guarantee is honoured wherever it applies.
        assert s["state_violations"]["inside_W_guaranteed"] == 0
        assert s["state_violations"]["outside_W"] == 0
        assert s["faults_injected"] > 0
        assert s["bag_messages_lost"] == 0
        # ... a check only as strong as the steps it covers: reported, and at least one
        # whole plan (α + 1 steps); at 30 % the loop is lost and little more is covered
        guaranteed = STEPS - s["unguaranteed_steps"]
        print(f"{name} {s['policy']}: {guaranteed} of {STEPS} steps guaranteed")
        assert guaranteed >= 4, (guaranteed, s["state_violations"])
    if name == "loss10":
        # At 30 % loss on every link both policies lose the loop (the pump's basal fallback
        # lets this model's near-triple-integrator dynamics run away; see the README), so
        # the policies are compared where the loop survives.
        assert tol["unguaranteed_steps"] < plain["unguaranteed_steps"]
        assert tol["fallback_steps"] < plain["fallback_steps"]


def test_disturbance_outside_W_switches_to_every_step(tmp_path):
    f = FAULTS / "big-meal.yaml"
    s = run_with_faults(tmp_path, "meal", f, "self-triggered")
    v = s["state_violations"]
    assert v["inside_W_guaranteed"] == 0 and v["outside_W"] > 0
    assert s["safety_events_by_kind"].get("STATE_OUTSIDE_INVARIANT", 0) > 0
    assert s["min_gap"] == 1  # transmitting every step while outside C∞
    assert s["transmissions"] > STEPS // 3


