"""Issue 19, the live graph: an attacker on the same machine (a rogue rclpy process with our
message types and no keys) cannot overdose the patient, stall the loop or falsify a run.

Two halves. The logic without ROS: the verifiers' order and commit rule, the CGM's handling of
a signed request with a wrong acknowledgement, the bolus limits of the controller and of the
pump under announcements no patient would make. Then the graph (``aps-run``, separate
processes, the harness's own ROS_DOMAIN_ID, LOCALHOST discovery) with the rogue as its own
process: forged meal announcements. Expectations come from outside the code under test: the
rogue's own published counts, the in-process loop of ``aps-study`` (no ROS, no attacker) for
what the patient must live, and the limits' definition from the patient's TDI.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from aps_common import auth
from aps_common.insulin import MAX_BOLUS_TDI, MAX_IOB_TDI, BolusLimits, InsulinOnBoard

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "designs" / "adolescent001.yaml"
SCENARIO = ROOT / "scenarios" / "patient_week.yaml"


# ----- verifiers: cheap checks first, sequence recorded only on a message valid in all ------

def test_verifier_checks_sequence_and_freshness_before_hashing() -> None:
    key = os.urandom(32)
    v = auth.Verifier(key, window=12, last_sequence=5)
    built = []

    def content() -> bytes:
        built.append(1)
        return auth.announcement_bytes(10, 50, 200.0, 6)

    assert "stale or repeated" in v.check(content, b"", 5, 10, 10)
    assert "freshness window" in v.check(content, b"", 6, 30, 10)
    assert built == [], "a stale or out-of-window message must cost no hashing"
    assert "unauthenticated" in v.check(content, os.urandom(32), 6, 10, 10)
    assert built == [1]
    tag = auth.sign(key, auth.announcement_bytes(10, 50, 200.0, 6))
    assert v.check(content, tag, 6, 10, 10, commit=False) is None
    assert v.last_sequence == 5, "commit=False records nothing"
    v.commit(6)
    assert "stale or repeated" in v.check(content, tag, 6, 10, 10)


def test_a_signed_request_with_a_wrong_ack_does_not_advance_the_sequence() -> None:
    """Issue 19, item 4: a request signed by the controller's key but acknowledging another
    transmission is refused, and the controller's next genuine request is still taken."""
    from aps_cgm.cgm_node import accept_request
    from aps_cgm.sensor import CgmLogic

    key = os.urandom(32)
    v = auth.Verifier(key, window=12)
    logic = CgmLogic(max_sleep=6)
    tx = logic.on_sample(0, 120.0)  # transmission of sequence tx.sequence awaits its ack

    def request(seq: int, ack: int, next_step: int) -> SimpleNamespace:
        m = SimpleNamespace(step=0, next_transmission_step=next_step, sequence=seq,
                            acknowledged_sequence=ack, tube_lower_mg_dl=[],
                            tube_upper_mg_dl=[], stamp=SimpleNamespace(sec=0, nanosec=0))
        m.auth_tag = auth.sign(key, auth.request_content(m))
        return m

    reason, authentic = accept_request(v, logic, request(7, tx.sequence + 5, 3), 0)
    assert authentic and "acknowledges" in reason
    assert v.last_sequence == -1
    assert logic.next_step == 0 and logic.awaiting_ack == tx.sequence
    # The genuine answer comes with a lower sequence than the refused one: still accepted.
    assert accept_request(v, logic, request(3, tx.sequence, 3), 0) == (None, True)
    assert v.last_sequence == 3 and logic.next_step == 3 and logic.awaiting_ack is None
    forged = request(4, tx.sequence, 3)
    forged.auth_tag = os.urandom(32)
    reason, authentic = accept_request(v, logic, forged, 0)
    assert not authentic and "unauthenticated" in reason


def _guard_request(key: bytes, ack: int):
    """A signed TransmissionRequest of step 0 with a 5-step guard tube (the real message)."""
    from aps_msgs.msg import TransmissionRequest
    from builtin_interfaces.msg import Time

    m = TransmissionRequest(
        stamp=Time(sec=0, nanosec=0), step=0, next_transmission_step=6, sequence=3,
        acknowledged_sequence=ack, tube_lower_mg_dl=[105.0, 106.0, float("nan"), 104.0, 103.0],
        tube_upper_mg_dl=[180.0, 181.0, float("nan"), 179.0, 178.0])
    m.auth_tag = list(auth.sign(key, auth.request_content(m)))
    return m


def test_the_request_tag_covers_every_field_the_tube_included() -> None:
    """Issue 21 item 3: the guard's tube is signed with the request. Each field of
    TransmissionRequest but the tag, changed after signing, makes the tag fail (a field the
    signed bytes left out would not)."""
    import copy

    key = os.urandom(32)
    m = _guard_request(key, 0)
    tag = bytes(m.auth_tag)
    assert auth.verify(key, auth.request_content(m), tag)
    changes = {
        "builtin_interfaces/Time": [lambda v: setattr(v, "sec", v.sec + 1),
                                    lambda v: setattr(v, "nanosec", v.nanosec + 1)],
        "int64": [lambda v: v + 1],
        "uint64": [lambda v: v + 1],
        # a widened bound, a narrowed one, a bound dropped, a step added, NaN made a number
        "sequence<double>": [lambda v: [v[0] - 50.0, *v[1:]], lambda v: [*v[:-1], v[-1] + 1e-9],
                             lambda v: list(v[:-1]), lambda v: [*v, 150.0],
                             lambda v: [*v[:2], 140.0, *v[3:]]],
    }
    fields = {f: t for f, t in type(m).get_fields_and_field_types().items() if f != "auth_tag"}
    assert {"tube_lower_mg_dl", "tube_upper_mg_dl"} <= set(fields)
    for field, typ in fields.items():
        assert typ in changes, f"no change written for {field}: {typ}"
        for change in changes[typ]:
            forged = copy.deepcopy(m)
            v = getattr(forged, field)
            new = change(v)
            if new is not None:  # a value; None: changed in place (the stamp)
                setattr(forged, field, new)
            assert not auth.verify(key, auth.request_content(forged), tag), field


def test_a_forged_tube_is_refused_and_the_genuine_one_taken() -> None:
    """The CGM's side: a request whose tube was widened after signing (an attacker silencing
    the guard) is refused as unauthenticated and leaves the CGM's tube and sleep unchanged; a
    signed request with a malformed tube is the controller's but refused; the genuine one
    sets the tube the CGM checks its samples against."""
    import copy

    from aps_cgm.cgm_node import accept_request
    from aps_cgm.guard import GuardTube
    from aps_cgm.sensor import CgmLogic

    key = os.urandom(32)
    v = auth.Verifier(key, window=12)
    logic, guard = CgmLogic(max_sleep=6), GuardTube()
    tx = logic.on_sample(0, 120.0)
    genuine = _guard_request(key, tx.sequence)
    forged = copy.deepcopy(genuine)
    forged.tube_lower_mg_dl = [0.0] * 5
    forged.tube_upper_mg_dl = [1000.0] * 5
    reason, authentic = accept_request(v, logic, forged, 0, guard)
    assert not authentic and reason.code == "unauthenticated"
    assert guard.tube == {} and logic.awaiting_ack == tx.sequence and v.last_sequence == -1
    bad = copy.deepcopy(genuine)
    bad.tube_upper_mg_dl = list(bad.tube_upper_mg_dl)[:4]
    bad.auth_tag = list(auth.sign(key, auth.request_content(bad)))
    reason, authentic = accept_request(v, logic, bad, 0, guard)
    assert authentic and reason.code == "malformed" and "5 lower and 4 upper" in reason
    assert guard.tube == {} and logic.awaiting_ack == tx.sequence and v.last_sequence == -1
    assert accept_request(v, logic, genuine, 0, guard) == (None, True)
    assert logic.next_step == 6 and v.last_sequence == 3
    assert [k for k in guard.tube] == [1, 2, 3, 4, 5]
    assert guard.tube[1] == (105.0, 180.0) and guard.tube[5] == (103.0, 178.0)


def test_realtime_step_follows_authentic_messages_and_the_wall_clock() -> None:
    from aps_controller.controller_node import realtime_step

    # rate 300: one 5-min step a wall second
    assert realtime_step(40, 100.0, 100.0, 300.0, 5.0) == 40
    assert realtime_step(40, 100.0, 112.5, 300.0, 5.0) == 52
    assert realtime_step(40, 100.0, 99.0, 300.0, 5.0) == 40  # clock never goes back


# ----- the bolus limits (aps_common.insulin): controller and pump ---------------------------

def test_limits_come_from_the_patients_tdi() -> None:
    lim = BolusLimits.for_patient(40.0)
    assert lim.max_bolus_u == pytest.approx(MAX_BOLUS_TDI * 40.0)
    assert lim.max_iob_u == pytest.approx(MAX_IOB_TDI * 40.0)
    assert lim.allowed(3.0, 0.0) == 3.0
    assert lim.allowed(100.0, 0.0) == pytest.approx(lim.max_bolus_u)
    assert lim.allowed(100.0, lim.max_iob_u - 1.0) == pytest.approx(1.0)
    assert lim.allowed(5.0, lim.max_iob_u + 3.0) == 0.0
    with pytest.raises(ValueError):
        BolusLimits.for_patient(float("nan"))


def _loop():
    from aps_common.pump_model import PumpModel
    from aps_controller.clinical_loop import ClinicalLoop, load_clinical

    des, C, alpha = load_clinical(DESIGN)
    pump = PumpModel.named(des.pump)
    return des, pump, ClinicalLoop(des, C, alpha, "periodic", cgm0=140.0, pump=pump)


def test_controller_holds_any_announcements_to_the_limits() -> None:
    """300 g announced every 6 steps (the attack of issue 19, larger, as if the announcer
    itself were compromised): no bolus above the per-bolus limit, insulin on board never above
    the ceiling, counted, and in total a bounded dose."""
    des, pump, loop = _loop()
    lim = BolusLimits.for_patient(des.tdi_u_per_day)
    iob = InsulinOnBoard()  # the test's own count of what was delivered
    basal = des.basal_u_per_h / 60.0
    boluses = []
    for k in range(144):
        if k % 6 == 0:
            loop.announce(k, 300.0)
        plan = loop.decide(k, 140.0)
        assert plan.bolus_u <= lim.max_bolus_u + 1e-9
        assert iob.iob() + plan.bolus_u <= lim.max_iob_u + 1e-9
        rate_basal = pump.basal(basal + float(plan.inputs[0]) / 60.0)
        bolus = pump.bolus_units(plan.bolus_u)
        assert bolus == pytest.approx(plan.bolus_u, abs=1e-12)
        iob.record((rate_basal - basal) * 5.0 + bolus)
        boluses.append(bolus)
        loop.advance(rate_basal, bolus / 5.0, 140.0)
    unlimited = 300.0 / des.cr  # what each announcement alone asks for
    assert unlimited > lim.max_bolus_u, "the attack must ask for more than the limit"
    assert loop.bolus_limited >= 1 and loop.bolus_cut_u > 0
    # 24 announcements x 300 g; what went in is bounded by the ceiling's refills.
    assert sum(boluses) < 24 * unlimited / 3


def test_pump_guard_holds_its_own_deliveries_to_the_limits() -> None:
    """A schedule asking for the pump's largest bolus at every step (a misled or broken
    controller): the pump's own count of insulin on board never passes the ceiling."""
    from aps_common.pump_model import PumpModel
    from aps_pump.bolus_guard import BolusGuard

    pump = PumpModel.named("Insulet")
    lim = BolusLimits.for_patient(30.0)
    guard = BolusGuard(pump, lim)
    iob = InsulinOnBoard()
    delivered = []
    for _ in range(144):
        b = guard.bolus(pump.bolus_units(pump.max_bolus_units()))
        assert b <= lim.max_bolus_u + 1e-9 and iob.iob() + b <= lim.max_iob_u + 1e-9
        guard.delivered(0.0, b)
        iob.record(b)
        delivered.append(b)
    assert guard.cut > 0 and max(delivered) > 0
    assert guard.bolus(0.5) <= 0.5  # never more than asked
    # An ordinary bolus under the limits is delivered untouched.
    fresh = BolusGuard(pump, lim)
    assert fresh.bolus(2.0) == 2.0 and fresh.cut == 0


# ----- the graph: a rogue process without keys ---------------------------------------------

def _aps_run(out: Path, *args: str, timeout: float = 900) -> dict:
    proc = subprocess.run([sys.executable, "-m", "aps_bringup.run", *args, "--out", str(out)],
                          capture_output=True, text=True, timeout=timeout, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "summary.json").read_text())


MEAL_STEPS = 144


def test_forged_meal_announcements_are_rejected(tmp_path: Path) -> None:
    """Issue 19, item 1: 200 g announced every 6 steps by a rogue process (no keys, the
    announcer's next sequence sniffed): the CGM and the controller refuse every one, the
    monitor counts them as forged, and the patient lives the day of the loop without the
    attacker (aps-study's in-process run, same design, scenario and seed): same boluses,
    same glucose."""
    from aps_plant.patient import load_patient_scenario
    from aps_study.clinical import run_one

    faults = tmp_path / "meal.yaml"
    faults.write_text("name: forged-meals\nrogue: {kind: meal, from_step: 1, every: 6, "
                      "carbs_g: 200}\n")
    s = _aps_run(tmp_path / "run", "--config", str(DESIGN), "--scenario", str(SCENARIO),
                 "--policy", "self-triggered", "--steps", str(MEAL_STEPS), "--faults",
                 str(faults), "--no-bag")
    injected = s["faults_injected_by_kind"]["rogue_meal:/meal/announcement"]
    assert injected == len(range(1, MEAL_STEPS, 6))
    assert s["meal_announcements_forged"] == injected
    assert s["meal_announcements_rejected"] == injected  # the controller's bolus logic
    # Each forged one is refused twice (the CGM would wake, the controller would bolus),
    # and nothing else is refused.
    assert s["rejected_messages"] == {"unauthenticated": 2 * injected}
    assert s["unauthenticated_accepted"] == 0 and s["boluses_limited"] == {}
    sc = load_patient_scenario(SCENARIO)
    ref = run_one(str(DESIGN), str(SCENARIO), "self-triggered", MEAL_STEPS, sc.seed, True,
                  traces=True)
    assert s["bolus_u"] == pytest.approx(sum(ref["trace"]["bolus_u"]), abs=1e-9)
    trace = json.loads((tmp_path / "run" / "trace.json").read_text())
    # Tolerance as in test_clinical_graph (U/h <-> U/min round trips: ulps, not mg/dL).
    assert np.max(np.abs(np.asarray(trace["glucose"]) - np.asarray(ref["bg"]))) < 1e-6
    # Not one extra wake-up of the CGM either.
    assert trace["transmissions"] == ref["trace"]["transmissions"]


SYNC_STEPS = 40
#: What a run reports that a forged StepSync or RunInfo must not change (lockstep: a run
#: is a function of its inputs, so the attacked run equals the clean one exactly).
RUN_FIGURES = ("steps", "steps_completed", "transmissions", "transmissions_received",
               "transmission_steps", "reduction_percent", "min_gap", "max_gap",
               "fallback_steps", "state_violations_total", "violation_steps", "schedules",
               "deliveries", "glucose_min_mg_dl", "glucose_max_mg_dl", "samples",
               "unauthenticated_accepted", "unguaranteed_steps", "rejected_messages")


def test_forged_syncs_and_run_info_change_nothing(tmp_path: Path) -> None:
    """Issue 19, item 3: a rogue process (no keys) publishes a forged RunInfo (a run of one
    step) before the start and, at every step, 20 forged StepSyncs on each loop node's
    /sim/sync/<node> claiming the run's last step done with nothing published. The run
    completes all its steps, exit 0, with the summary and trace of a clean run of the same
    seed; the monitor refused every forged sync it saw (the rogue's own counts)."""
    paper = ROOT / "offline" / "configs" / "paper.yaml"
    args = ("--config", str(paper), "--policy", "self-triggered", "--steps", str(SYNC_STEPS),
            "--seed", "3", "--no-bag")
    faults = tmp_path / "sync.yaml"
    faults.write_text("name: forged-syncs\nrogue: {kind: sync, from_step: 0, every: 1, "
                      "burst: 20}\n")
    clean = _aps_run(tmp_path / "clean", *args)
    s = _aps_run(tmp_path / "attacked", *args, "--faults", str(faults))
    forged = {k.split(":", 1)[1]: v for k, v in s["faults_injected_by_kind"].items()
              if k.startswith("rogue_sync:")}
    per_node = forged["/sim/sync/plant"]
    # 20 a step from the step the rogue first saw (its start) to the last
    assert per_node % 20 == 0 and per_node >= 20 * SYNC_STEPS, forged
    assert forged == {**{f"/sim/sync/{n}": per_node
                         for n in ("plant", "cgm", "controller", "pump")}, "/run/info": 1}
    # Every forged StepSync reached the monitor and was refused there (the RunInfo is not
    # the monitor's to receive); the clean run refused none.
    assert s["sync_messages_rejected"] == 4 * per_node
    assert clean["sync_messages_rejected"] == 0
    for k in RUN_FIGURES:
        assert s[k] == clean[k], k
    assert s["steps_completed"] == SYNC_STEPS and s["interrupted"] is False
    a, c = (json.loads((tmp_path / d / "trace.json").read_text()) for d in ("attacked", "clean"))
    for k in ("step", "state", "input", "fallback", "transmissions", "glucose"):
        assert a[k] == c[k], k


FLOOD_STEPS, FLOOD_HZ, FLOOD_S = 14, 500, 4


def test_a_flood_of_forgeries_is_refused_at_a_bounded_reporting_cost(tmp_path: Path) -> None:
    """Issue 19, item 2 (short; bench/bench_flood.py measures the full 2 kHz x 10 s target,
    fallback steps and latency): a rogue process floods every input topic of the loop
    (forged links, meal announcements, the loop's StepSyncs, the RunInfo) at FLOOD_HZ each for
    FLOOD_S wall seconds of a realtime run at --rate 300 (a step a second). Every step is done,
    nothing forged is accepted, every refusal is counted, and the refusals cost a bounded
    number of published safety events per step (aps_common.events.RejectionBudget: at most
    REPORTED_PER_STEP one by one, then one aggregate, per node, topic and refusal code),
    not one each: before the budget, each refusal was an event and a log line, and 286 Hz per
    topic for 4 s gave 9 fallback steps of 14 (the test was a strict xfail on 0 fallback
    steps). Whether the loop keeps 0 fallback steps depends on the CPU the nodes get (2 of 6
    runs had 2-3 at load 14-25 on 2 cores), so that figure is the bench's, not a test's."""
    from aps_common.events import REPORTED_PER_STEP

    paper = ROOT / "offline" / "configs" / "paper.yaml"
    faults = tmp_path / "flood.yaml"
    faults.write_text(f"name: flood\nrogue: {{kind: flood, from_step: 3, rate_hz: {FLOOD_HZ}, "
                      f"duration_s: {FLOOD_S}}}\n")
    s = _aps_run(tmp_path / "run", "--config", str(paper), "--mode", "realtime", "--rate",
                 "300", "--steps", str(FLOOD_STEPS), "--seed", "3", "--no-bag", "--faults",
                 str(faults))
    sent = {k: v for k, v in s["faults_injected_by_kind"].items()
            if k.startswith("rogue_flood:")}
    assert len(sent) == 10 and min(sent.values()) > 0, sent  # every flood topic
    assert s["steps_completed"] == FLOOD_STEPS
    assert s["unauthenticated_accepted"] == 0
    assert s["sync_messages_rejected"] > 0
    assert s["messages_rejected_total"] >= s["sync_messages_rejected"] > 0
    # Refusals reported by the nodes (an aggregate counts as many as it stands for) ...
    by_events = s["messages_rejected_total"] - s["sync_messages_rejected"]
    loop_topics = sum(v for k, v in sent.items() if "/sim/sync/" not in k and "/run/" not in k)
    assert by_events >= loop_topics // 2, (by_events, sent)  # most of the forgeries got in
    # ... at a bounded number of events: per step, each of the 3 loop nodes reports at most
    # REPORTED_PER_STEP + 1 events for each (topic, code) it refuses (<= 5 input topics,
    # one code each here: unauthenticated)
    events = s["published"]["/safety/events"]
    assert events <= (FLOOD_STEPS + 1) * 3 * 5 * (REPORTED_PER_STEP + 1), (events, by_events)
    assert events < by_events  # aggregates happened: the budget was used, not bypassed
