"""The fault matrix: runs through the harness (separate processes) with injected faults.

Expectations come from the fault plans and the paper's guarantee, not from the code under
test: what a plan injects is counted here from the plan itself.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
import yaml
from aps_bringup.harness import RunConfig, run
from aps_common.faults import load_fault_plan
from conftest import ROOT

PAPER = str(ROOT / "offline/configs/paper.yaml")
DAY = str(ROOT / "scenarios/paper_day.yaml")
FAULTS = ROOT / "scenarios/faults"
STEPS = 288


def _run(tmp_path: Path, name: str, faults: Path, policy: str, steps: int = STEPS) -> dict:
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


@pytest.mark.parametrize("name", ["loss10", "loss30"])
def test_loss_guarantee_and_loss_tolerant_policy(tmp_path, name):
    f = FAULTS / f"{name}.yaml"
    plan = load_fault_plan(f)
    assert plan.policy == "loss-tolerant"
    tol = _run(tmp_path, "tolerant", f, "loss-tolerant")
    plain = _run(tmp_path, "plain", f, "self-triggered")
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


def test_rogue_schedules_are_never_accepted(tmp_path):
    f = FAULTS / "rogue.yaml"
    plan = load_fault_plan(f)
    s = _run(tmp_path, "rogue", f, "self-triggered")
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
    s = _run(tmp_path, "malformed", f, "self-triggered")
    assert s["faults_injected_by_kind"]["malformed"] == len(plan.malformed)
    assert sum(s["rejected_messages"].values()) == len(plan.malformed)
    assert s["unauthenticated_accepted"] == 0
    # The real loop is undisturbed: the same transmissions as a clean self-triggered day.
    assert s["transmissions"] == STEPS // 3 and s["fallback_steps"] == 0
    assert s["state_violations_total"] == 0


def test_controller_killed_and_restarted(tmp_path):
    f = FAULTS / "kill-controller.yaml"
    plan = load_fault_plan(f)
    s = _run(tmp_path, "kill", f, "self-triggered")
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


def test_disturbance_outside_W_switches_to_every_step(tmp_path):
    f = FAULTS / "big-meal.yaml"
    s = _run(tmp_path, "meal", f, "self-triggered")
    v = s["state_violations"]
    assert v["inside_W_guaranteed"] == 0 and v["outside_W"] > 0
    assert s["safety_events_by_kind"].get("STATE_OUTSIDE_INVARIANT", 0) > 0
    assert s["min_gap"] == 1  # transmitting every step while outside C∞
    assert s["transmissions"] > STEPS // 3


@pytest.mark.parametrize("node", ["cgm", "pump"])
def test_cgm_and_pump_kills_are_survived(tmp_path, node):
    f = tmp_path / f"kill-{node}.yaml"
    f.write_text(yaml.safe_dump({"name": f"kill-{node}",
                                 "kill": [{"node": node, "at_step": 30, "restart_after": 3}]}))
    s = _run(tmp_path, node, f, "self-triggered", steps=72)
    assert s["node_restarts"] == 1
    assert s["state_violations"]["inside_W_guaranteed"] == 0
    assert s["bag_messages_lost"] == 0


def test_recorder_killed_and_restarted_loses_nothing(tmp_path):
    f = FAULTS / "kill-recorder.yaml"
    plan = load_fault_plan(f)
    assert [k["node"] for k in plan.kills] == ["recorder"]
    s = _run(tmp_path, "krec", f, "self-triggered")
    assert s["node_restarts"] == 1
    # The loop does not wait for the recorder: a clean self-triggered day.
    assert s["transmissions"] == STEPS // 3 and s["state_violations_total"] == 0
    # Two bags (the killed one reindexed); together they hold every published message.
    assert len(s["bag_dirs"]) == 2 and s["bags_reindexed"] == [s["bag_dirs"][0]]
    assert s["bag_messages_lost"] == 0


@pytest.mark.parametrize("name, category", [("rogue-cgm", "unauthenticated"),
                                            ("rogue-sleep", "unauthenticated"),
                                            ("replay", "stale_or_repeated")])
def test_every_link_is_authenticated(tmp_path, name, category):
    """Spoofed glucose, silencing requests without the controller's key, and authentic
    messages replayed later: every one is refused, the loop is a clean self-triggered day."""
    f = FAULTS / f"{name}.yaml"
    plan = load_fault_plan(f)
    s = _run(tmp_path, name, f, "self-triggered")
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
