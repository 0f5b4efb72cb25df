"""Plain-Python tests of fault plans, the barrier on restart, and the guarantee bookkeeping."""

from __future__ import annotations

import os

import numpy as np
import pytest
import yaml
from aps_bringup.guarantee import beyond_alpha_since_received, classify_violations, guaranteed_steps
from aps_common.faults import FaultError, load_fault_plan, parse_fault_plan
from aps_common.lockstep import Barrier
from aps_offline.polytope import Polytope
from conftest import ROOT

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
    ({"stall": [{"node": "recorder", "at_step": 3}]}, "stall[0].node"),
    ({"stall": [{"node": "cgm", "at_step": -1}]}, "stall[0].at_step"),
    ({"stall": [{"node": "cgm", "step": 3}]}, "stall[0].step"),
    ({"kill": [{"node": "pump"}]}, "kill[0].at_step"),
    ({"slow_release": [{"node": "cgm", "seconds": 2}]}, "slow_release[0].node"),
    ({"slow_release": [{"node": "pump", "seconds": 0}]}, "slow_release[0].seconds"),
    ({"slow_release": [{"node": "pump", "seconds": True}]}, "slow_release[0].seconds"),
    ({"slow_release": [{"node": "pump", "seconds": 1e9}]}, "slow_release[0].seconds"),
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


# ----- authentication of every link (aps_common.auth) -----------------------------------------

def test_verifier_tag_sequence_and_freshness():
    from aps_common import auth

    key = os.urandom(32)
    v = auth.Verifier(key, window=12)
    content = auth.request_bytes(10, 13, 5, 4)
    tag = auth.sign(key, content)
    assert "unauthenticated" in v.check(content, os.urandom(32), 5, 10, 10)
    assert "unauthenticated" in v.check(auth.request_bytes(10, 999, 5, 4), tag, 5, 10, 10)
    assert v.check(content, tag, 5, 10, 10) is None
    assert "stale or repeated" in v.check(content, tag, 5, 10, 10)  # replayed
    later = auth.request_bytes(10, 13, 6, 4)
    assert "freshness window" in v.check(later, auth.sign(key, later), 6, 10, 23)
    assert v.check(later, auth.sign(key, later), 6, 10, 22) is None
    open_run = auth.Verifier(None, window=12)  # no key: sequence and freshness only
    assert open_run.check(b"", b"", 1, 0, 0) is None
    assert open_run.check(b"", b"", 1, 0, 0) is not None


def test_key_files_must_be_private_and_ours(tmp_path, monkeypatch):
    from aps_common import auth

    f = tmp_path / "k.key"
    key = auth.create_key_file(f)
    assert auth.read_key_file(f) == key
    os.chmod(f, 0o640)
    with pytest.raises(PermissionError, match="mode 640"):
        auth.read_key_file(f)
    os.chmod(f, 0o600)
    monkeypatch.setattr(os, "getuid", lambda: os.stat(f).st_uid + 1)
    with pytest.raises(PermissionError, match="owned by uid"):
        auth.read_key_file(f)
    monkeypatch.undo()
    f.write_text("not hex")
    os.chmod(f, 0o600)
    with pytest.raises(ValueError, match="hex key"):
        auth.read_key_file(f)


def test_cgm_caps_a_sleep_longer_than_its_maximum():
    from aps_cgm.sensor import CgmLogic

    cgm = CgmLogic(max_sleep=3)
    tx = cgm.on_sample(0, 110.0)
    assert cgm.on_request(tx.sequence, 1000) is None  # acknowledged, sleep capped
    assert cgm.sleeps_refused == 1 and cgm.next_step == 3
    assert [cgm.on_sample(t, 110.0) is None for t in (1, 2)] == [True, True]
    tx = cgm.on_sample(3, 110.0)
    assert tx is not None and not tx.retry
    assert cgm.on_request(tx.sequence, 6) is None and cgm.sleeps_refused == 1


def test_recorder_caught_up_waits_only_for_topics_it_records():
    """The harness waits for the recorder before it stops the nodes. A fault injector's own
    sync topic reaches the monitor but is not recorded: waiting for it held every run with an
    injector for the wait's whole timeout (60 s). Every recorded topic is still waited for."""
    from collections import Counter
    from types import SimpleNamespace

    from aps_bringup.monitor import Monitor
    from aps_common.topics import CGM_MEASUREMENT, GRAPH_TOPICS, RUN_INFO, sync_topic

    injector_sync = sync_topic("injector")
    assert injector_sync not in {t for t, _, _ in GRAPH_TOPICS}
    m = SimpleNamespace(published=lambda: Counter({CGM_MEASUREMENT: 5}),
                        received=Counter({CGM_MEASUREMENT: 6, injector_sync: 41}),
                        recorded={CGM_MEASUREMENT: 6, RUN_INFO: 1})
    assert Monitor.recorder_caught_up(m)
    m.recorded = {CGM_MEASUREMENT: 5, RUN_INFO: 1}  # one the monitor received is not written
    assert not Monitor.recorder_caught_up(m)
    m.recorded = {CGM_MEASUREMENT: 6}  # nor the RunInfo
    assert not Monitor.recorder_caught_up(m)
