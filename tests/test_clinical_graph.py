"""Issue 10 through the node graph: a virtual patient, its design file, announced meals.

One day of adolescent#001 runs through ``aps-run`` (separate processes, the harness's own
ROS_DOMAIN_ID, LOCALHOST discovery) with the meals of ``scenarios/patient_week.yaml`` announced
on ``/meal/announcement``. Expectations come from outside the graph: the announcements from the
scenario's meals and its seeded counting error, the pump's quantization from simglucose's own
``InsulinPump``, and the glucose from the in-process loop (``aps-study``'s run, no ROS): the graph
must carry the same decisions between processes, so the patient lives the same day.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
from aps_bag.bagfile import BagReader
from aps_plant.announce import announcements
from aps_plant.patient import load_patient_scenario
from conftest import DESIGN, ROOT
from conftest import PATIENT_WEEK as SCENARIO

STEPS = 288


@pytest.fixture(scope="module")
def graph_day(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("clinical_graph")
    proc = subprocess.run(
        [sys.executable, "-m", "aps_bringup.run", "--config", str(DESIGN), "--scenario",
         str(SCENARIO), "--policy", "self-triggered", "--steps", str(STEPS), "--out", str(out)],
        capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    trace = json.loads((out / "trace.json").read_text())
    bag = BagReader(out / "bag")
    msgs: dict[str, list] = {}
    for m, d in bag.decoded(["/meal/announcement", "/controller/schedule", "/pump/delivery",
                             "/cgm/measurement"]):
        msgs.setdefault(m.topic, []).append(d)
    return {"summary": summary, "trace": trace, "msgs": msgs}


def test_announcements_reach_the_bag(graph_day: dict) -> None:
    sc = load_patient_scenario(SCENARIO)
    meals = sc.meals(STEPS, 5.0, sc.seed)
    want = announcements(meals, sc.carb_error, sc.seed)
    got = graph_day["msgs"]["/meal/announcement"]
    assert len(want) >= 2
    assert [(a.step, a.minute) for a in want] == [(g.step, g.meal_minute) for g in got]
    assert np.allclose([a.announced_g for a in want], [g.carbs_g for g in got], rtol=0,
                       atol=1e-12)
    assert graph_day["summary"]["meal_announcements"] == len(want)


def test_each_announced_meal_gets_a_sample_and_a_bolus(graph_day: dict) -> None:
    from aps_common.pump_model import PumpModel

    steps = [g.step for g in graph_day["msgs"]["/meal/announcement"]]
    tx = {m.step for m in graph_day["msgs"]["/cgm/measurement"]}
    assert set(steps) <= tx, "an announcement must wake the CGM for a sample at its step"
    sched = {s.step: s for s in graph_day["msgs"]["/controller/schedule"]}
    pump = PumpModel.named("Insulet")
    delivered = {d.step: list(d.input) for d in graph_day["msgs"]["/pump/delivery"]}
    assert len(delivered) == STEPS
    for k in steps:
        s = sched[k]
        assert s.input_dim == 2
        bolus = s.inputs[1]
        assert bolus > 0.5, f"no meal bolus at step {k}"
        # The pump delivers the bolus quantized by the Insulet's increments, that step only.
        assert delivered[k][1] == pytest.approx(pump.bolus_units(bolus), abs=1e-12)
        assert delivered[k][1] > 0
    others = [v[1] for k, v in delivered.items() if k not in steps]
    assert max(others) == 0.0, "a bolus outside an announced meal"
    assert graph_day["summary"]["bolus_u"] == pytest.approx(
        sum(v[1] for v in delivered.values()), rel=1e-12)


def test_graph_lives_the_same_day_as_the_in_process_loop(graph_day: dict) -> None:
    from aps_study.clinical import run_one

    r = run_one(str(DESIGN), str(SCENARIO), "self-triggered", STEPS, 1, True, traces=True)
    tr = graph_day["trace"]
    g = np.asarray(tr["glucose"])
    assert g.shape == (STEPS + 1,)
    # Tolerance: the graph passes the delivered temp basal as U/h and the plant converts it
    # back to U/min, which changes the rate by an ulp or so; 1e-6 mg/dL is far above that
    # and far below any clinically visible difference.
    assert np.max(np.abs(g - np.asarray(r["bg"]))) < 1e-6
    assert tr["transmissions"] == r["trace"]["transmissions"]
    s = graph_day["summary"]
    assert s["glucose_metrics"]["tir_70_180_pct"] == pytest.approx(r["row"]["tir_70_180_pct"])
    assert s["transmissions"] == r["row"]["transmissions"] < STEPS / 2
    assert s["deliveries_outside_U"] == 0 and s["fallback_steps"] == 0
    assert s["bag_messages_lost"] == 0


@pytest.mark.parametrize("args, needle", [
    (["--scenario", str(ROOT / "scenarios/paper_day.yaml")], "needs a patient scenario"),
    (["--scenario", str(SCENARIO), "--policy", "loss-tolerant"], "is not one of"),
    (["--scenario", str(SCENARIO), "--sensor-error", "2"], "--sensor-error"),
])
def test_design_file_runs_refuse_bad_input(args: list[str], needle: str, tmp_path) -> None:
    proc = subprocess.run([sys.executable, "-m", "aps_bringup.run", "--config", str(DESIGN),
                           "--out", str(tmp_path), *args], capture_output=True, text=True, check=False,
                          timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr


def test_fixed_k_through_the_graph(tmp_path) -> None:
    """``aps-run --policy fixed-6`` with a design file: the CGM transmits on the controller's
    6-step timer (and at announced meals), as the in-process loop does; the summary has the
    sleeping-CGM metrics."""
    from aps_common.sleep_metrics import unguarded_band_exits
    from aps_study.clinical import run_one

    steps = 96
    proc = subprocess.run(
        [sys.executable, "-m", "aps_bringup.run", "--config", str(DESIGN), "--scenario",
         str(SCENARIO), "--policy", "fixed-6", "--steps", str(steps), "--out", str(tmp_path),
         "--no-bag"], capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    trace = json.loads((tmp_path / "trace.json").read_text())
    r = run_one(str(DESIGN), str(SCENARIO), "fixed-6", steps, 1, True, traces=True)
    tx = r["trace"]["transmissions"]
    assert trace["transmissions"] == tx
    gaps = {b - a for a, b in itertools.pairwise(tx)}
    assert max(gaps) == 6 and len(tx) < steps / 4
    assert np.max(np.abs(np.asarray(trace["glucose"]) - np.asarray(r["bg"]))) < 1e-6
    sm = summary["sleep_metrics"]
    assert sm["unguarded_band_exits"] == unguarded_band_exits(np.asarray(r["bg"]), tx) \
        == r["row"]["unguarded_band_exits"]
    assert sm["cgm_below_70_pct"] == pytest.approx(r["row"]["cgm_below_70_pct"])


@pytest.mark.parametrize("policy", ["self-triggered+guard", "adaptive+guard"])
def test_guard_through_the_graph(policy: str, tmp_path) -> None:
    """Issue 21 item 3: ``aps-run --config designs/child009.yaml --policy POLICY``. The
    controller sends each sleep's tube in its signed transmission request and the CGM node
    transmits at once at a sample outside it: the same guard wakes (at the same steps), the
    same transmissions and glucose as the in-process loop, where the guard is the CGM's side
    within the process (aps-study's run; child009's first 96 steps have wakes and sleeps of
    α and, for adaptive, of 12 steps). The tubes in the bag's requests are the study's."""
    from aps_common.topics import SAFETY_EVENTS, TRANSMISSION_REQUEST
    from aps_msgs.msg import SafetyEvent
    from aps_study.clinical import run_one

    design, steps = ROOT / "designs" / "child009.yaml", 96
    proc = subprocess.run(
        [sys.executable, "-m", "aps_bringup.run", "--config", str(design), "--scenario",
         str(SCENARIO), "--policy", policy, "--steps", str(steps), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    trace = json.loads((tmp_path / "trace.json").read_text())
    r = run_one(str(design), str(SCENARIO), policy, steps, 1, True, traces=True)
    woken = r["trace"]["guard_wake_steps"]
    assert summary["guard_wakes"] == r["row"]["guard_wakes"] == len(woken) > 0
    assert trace["transmissions"] == r["trace"]["transmissions"]
    assert summary["transmissions"] == r["row"]["transmissions"] < steps / 3
    assert np.max(np.abs(np.asarray(trace["glucose"]) - np.asarray(r["bg"]))) < 1e-6
    gaps = {b - a for a, b in itertools.pairwise(trace["transmissions"])}
    assert max(gaps) == (12 if policy.startswith("adaptive") else 6)
    assert summary["safety_events_by_kind"].get("SLEEP_REFUSED", 0) == 0
    bag = BagReader(tmp_path / "bag")
    requests, wakes = [], []
    for m, d in bag.decoded([TRANSMISSION_REQUEST, SAFETY_EVENTS]):
        if m.topic == TRANSMISSION_REQUEST:
            requests.append(d)
        elif d.kind == SafetyEvent.GUARD_WAKE:
            assert d.source_node == "cgm"
            wakes.append(d.step)
    assert wakes == woken
    # The tube in force at each step, as the CGM held it: each request's tube replaces the
    # steps it covers (the study's trace records it the same way).
    held: dict[int, tuple[float, float]] = {}
    for q in sorted(requests, key=lambda q: q.sequence):
        assert len(q.tube_lower_mg_dl) == len(q.tube_upper_mg_dl) == \
            q.next_transmission_step - q.step - 1
        held.update({q.step + 1 + i: (lo, hi) for i, (lo, hi) in
                     enumerate(zip(q.tube_lower_mg_dl, q.tube_upper_mg_dl))})
    want = {k: (lo, hi) for k, lo, hi in r["trace"]["tube"]}
    assert sorted(held) == sorted(want) and len(want) > steps / 2
    got, exp = np.array([held[k] for k in sorted(want)]), np.array([want[k] for k in sorted(want)])
    # 1e-6 mg/dL: the delivered temp basal's U/h round trip (see above) moves e by an ulp.
    assert np.array_equal(np.isnan(got), np.isnan(exp))
    assert np.nanmax(np.abs(got - exp)) < 1e-6


@pytest.mark.parametrize("policy", ["self-triggered+guard", "adaptive+guard"])
def test_paper_runs_refuse_the_guard(policy: str, tmp_path) -> None:
    """The guard's tube is a patient design's (the clinical loop's C∞ on the CGM): the paper's
    model refuses it in one line, exit 2."""
    proc = subprocess.run([sys.executable, "-m", "aps_bringup.run", "--policy", policy,
                           "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                          check=False, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert policy in lines[0] and "design file" in lines[0]
