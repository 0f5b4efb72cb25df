"""The fault matrix, forged and broken messages: rogue schedules, spoofed glucose, silencing
requests without the controller's key, replayed messages and malformed ones, each through the
harness (separate processes; tests/fault_runs.py). The other faults: tests/test_faults_kills.py
(nodes killed and restarted) and tests/test_faults_loss.py (lossy links, disturbances outside
W).

Expectations come from the fault plans and the paper's guarantee, not from the code under
test: what a plan injects is counted here from the plan itself.
"""

from __future__ import annotations

import pytest
from aps_common.faults import load_fault_plan
from fault_runs import FAULTS, STEPS, run_with_faults


def test_rogue_schedules_are_never_accepted(tmp_path):
    f = FAULTS / "rogue.yaml"
    plan = load_fault_plan(f)
    s = run_with_faults(tmp_path, "rogue", f, "self-triggered")
    r = plan.rogue
    expected = len(range(r["from_step"], STEPS + 1, r["every"]))
    assert s["faults_injected_by_kind"]["rogue_schedules"] == expected
    assert s["rejected_messages"].get("unauthenticated", 0) == expected
    assert s["unauthenticated_accepted"] == 0
    assert s["state_violations"] == {"inside_W_guaranteed": 0, "inside_W_unguaranteed": 0,
                                     "outside_W": 0}


def test_every_malformed_message_is_rejected(tmp_path):
    f = FAULTS / "malformed.yaml"
    plan = load_fault_plan(f)
    s = run_with_faults(tmp_path, "malformed", f, "self-triggered")
    assert s["faults_injected_by_kind"]["malformed"] == len(plan.malformed)
    assert sum(s["rejected_messages"].values()) == len(plan.malformed)
    assert s["unauthenticated_accepted"] == 0
    # The real loop is undisturbed: the same transmissions as a clean self-triggered day.
    assert s["transmissions"] == STEPS // 3 and s["fallback_steps"] == 0
    assert s["state_violations_total"] == 0
@pytest.mark.parametrize("name, category", [("rogue-cgm", "unauthenticated"),
                                            ("rogue-sleep", "unauthenticated"),
                                            ("replay", "stale_or_repeated")])
def test_every_link_is_authenticated(tmp_path, name, category):
    """Spoofed glucose, silencing requests without the controller's key, and authentic
    messages replayed later: every one is refused, the loop is a clean self-triggered day."""
    f = FAULTS / f"{name}.yaml"
    plan = load_fault_plan(f)
    s = run_with_faults(tmp_path, name, f, "self-triggered")
    injected = {k: v for k, v in s["faults_injected_by_kind"].items()
                if k.startswith(f"rogue_{plan.rogue['kind']}:")}
    assert injected and s["faults_injected"] == sum(injected.values())
    # Each injected message is refused by its receiver with a safety event (a replayed
    # delivery report by the controller; the plant does not infuse it either). A forgery
    # carries the next sequence the rogue sniffed; receivers check freshness before the tag
    # (aps_common.auth.Verifier: the cheap check first), so one that arrives after the
    # genuine message of that sequence is refused as repeated, not as unauthenticated: which
    # of the two follows the arrival order (seen: 139 + 1 of 140 in a fresh-clone CI).
    rejected = s["rejected_messages"]
    assert sum(rejected.values()) == sum(injected.values()), rejected
    allowed = {category} if category == "stale_or_repeated" else {category, "stale_or_repeated"}
    assert set(rejected) <= allowed and rejected.get(category, 0) > 0, rejected
    assert s["unauthenticated_accepted"] == 0 and s["deliveries_outside_U"] == 0
    assert s["state_violations"] == {"inside_W_guaranteed": 0, "inside_W_unguaranteed": 0,
                                     "outside_W": 0}
    # Never silenced, never dosed on a spoofed reading: the same day as without the attack.
    assert s["transmissions"] == STEPS // 3 and s["max_gap"] == 3
    assert s["estimation_error_max"] == 0.0 and s["fallback_steps"] == 0
