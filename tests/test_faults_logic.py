"""Plain-Python tests of fault plans, the barrier on restart, and the guarantee bookkeeping."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from aps_bringup.guarantee import beyond_alpha_since_received, classify_violations, guaranteed_steps
from aps_common.faults import FaultError, load_fault_plan, parse_fault_plan
from aps_common.lockstep import Barrier
from aps_offline.polytope import Polytope

ROOT = Path(__file__).resolve().parents[1]
FAULTS = sorted((ROOT / "scenarios/faults").glob("*.yaml"))


@pytest.mark.parametrize("path", FAULTS, ids=lambda p: p.stem)
def test_shipped_fault_files_parse(path):
    plan = load_fault_plan(path)
    assert plan.name == path.stem
    assert plan.links or plan.kills or plan.disturbance or plan.malformed or plan.rogue


def test_loss_is_deterministic_and_close_to_its_probability():
    plan = parse_fault_plan({"seed": 4, "links": {"cgm_to_controller": {"loss": 0.3}}})
    acts = [plan.action("cgm_to_controller", t, t)[0] for t in range(4000)]
    again = [plan.action("cgm_to_controller", t, t)[0] for t in range(4000)]
    assert acts == again
    rate = acts.count("drop") / len(acts)
    assert abs(rate - 0.3) < 4 * np.sqrt(0.3 * 0.7 / len(acts))  # 4 sigma
    other = parse_fault_plan({"seed": 5, "links": {"cgm_to_controller": {"loss": 0.3}}})
    assert [other.action("cgm_to_controller", t, t)[0] for t in range(4000)] != acts
    assert plan.action("controller_to_pump", 3, 3) == ("deliver", 0)


def test_drop_and_delay_steps():
    plan = parse_fault_plan({"links": {"controller_to_pump": {
        "drop_steps": [5], "delay": {"steps": [7], "by": 2}}}})
    assert plan.action("controller_to_pump", 5, 0) == ("drop", 0)
    assert plan.action("controller_to_pump", 7, 0) == ("delay", 2)
    assert plan.action("controller_to_pump", 6, 0) == ("deliver", 0)


@pytest.mark.parametrize("doc, field", [
    ({"links": {"cgm_to_moon": {"loss": 0.1}}}, "links.cgm_to_moon"),
    ({"links": {"cgm_to_controller": {"loss": 1.5}}}, "loss"),
    ({"kill": [{"node": "plant", "at_step": 3}]}, "kill[0].node"),
    ({"kill": [{"node": "controller", "at_step": 0}]}, "kill[0].at_step"),
    ({"malformed": [{"step": 3, "kind": "cosmic_ray"}]}, "malformed[0].kind"),
    ({"disturbance": [{"step": "noon", "w": [3]}]}, "disturbance[0]"),
    ({"rogue": {"every": 0}}, "rogue"),
])
def test_bad_fault_files_name_the_field(doc, field, tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(doc))
    with pytest.raises(FaultError, match=field.replace("[", r"\[").replace("]", r"\]")):
        load_fault_plan(f)


def test_barrier_of_a_restarted_node_uses_upstream_counts_before_resume():
    b = Barrier(("cgm",), frozenset({"/m"}), resume_step=10)
    b.on_sync("cgm", 10, ["/m"], [7])
    assert not b.ready(10)  # the counts at step 9 are not known yet
    b.on_sync("cgm", 9, ["/m"], [6])  # from the upstream's history
    assert not b.ready(10)  # one message of step 10 is still on its way
    b.on_message("/m")
    assert b.ready(10)


def test_guaranteed_steps_follow_one_plan_for_at_most_alpha_steps():
    # Plans at steps 0 (q=1) and 3 (q=2); the pump applies q1 at 0..2, q2 at 3..5, then basal.
    plan_step = {1: 0, 2: 3}
    delivered = [1, 1, 1, 2, 2, 2, None, None]
    inside = [True] * 9
    g = guaranteed_steps(8, plan_step, delivered, inside, alpha=3)
    assert g == {1, 2, 3, 4, 5, 6}
    # The schedule of step 3 lost: q1's inputs run out, the pump falls back at step 3.
    g2 = guaranteed_steps(8, plan_step, [1, 1, 1, None, None, None, None, None], inside, 3)
    assert g2 == {1, 2, 3}
    # A plan from a state outside C∞ guarantees nothing.
    g3 = guaranteed_steps(8, plan_step, delivered, [False] + [True] * 8, 3)
    assert g3 == {4, 5, 6}


def test_beyond_alpha_since_received():
    assert beyond_alpha_since_received(9, [0, 3, 6], 3) == 0
    assert beyond_alpha_since_received(9, [0, 6], 3) == 3  # steps 4, 5 and 6
    assert beyond_alpha_since_received(4, [], 3) == 4


def test_classify_violations():
    C = Polytope.from_box([-1.0], [1.0])
    W = Polytope.from_box([0.0], [1.0])
    states = [[0.0], [2.0], [0.0], [2.0], [2.0], [0.0]]
    dist = [[0.5], [0.5], [5.0], [0.5], [0.5], [0.0]]
    out = classify_violations(states, dist, C, W, guaranteed={1})
    # t=1 guaranteed; t=3,4 follow a disturbance outside W at step 2 (since inside at 2).
    assert out == {"inside_W_guaranteed": 1, "inside_W_unguaranteed": 0, "outside_W": 2}
