"""Virtual patients (simglucose) as the plant: unit mapping, patient backend, one patient
through the ROS graph (controller-side Kalman filter), and the cohort command on 2 patients x
2 hours. (The estimators are tested in test_output_feedback.py.)

Expected values are computed here independently: the gain and unit formulas by hand from the
numbers in simglucose's parameter CSVs, the patient backend against a simglucose patient driven
directly with the same insulin, and the cohort's metrics recomputed from its trace files.
"""

from __future__ import annotations

import csv
import itertools
import json
import os
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from aps_bringup.harness import RunConfig, run
from aps_bringup.processes import ros_env
from aps_offline.design import load_design
from aps_plant import mapping
from aps_plant.patient import PatientPlant, load_patient_scenario, patient_names
from aps_study.cohort import main as cohort_main
from aps_study.cohort import run_one
from conftest import ROOT

PAPER = str(ROOT / "offline/configs/paper.yaml")
PRINTED = str(ROOT / "offline/configs/paper_as_printed.yaml")
PATIENT_DAY = str(ROOT / "scenarios/patient_day.yaml")
_DOC = yaml.safe_load(Path(PAPER).read_text())
A, B, C, E = (np.array(_DOC[k], dtype=float) for k in ("A", "B", "C", "E"))
VP = pd.read_csv(files("simglucose") / "params" / "vpatient_params.csv")
QUEST = pd.read_csv(files("simglucose") / "params" / "Quest.csv")


@pytest.fixture(scope="module")
def design():
    return load_design(PAPER)


def _fixed_scenario(tmp_path: Path, meals: list[dict] | None = None, seed: int = 3) -> Path:
    f = tmp_path / "fixed.yaml"
    f.write_text(yaml.safe_dump({"name": "fixed", "seed": seed, "sensor": "GuardianRT",
                                 "meals": {"list": meals or [{"time_min": 1439, "carbs_g": 0}]}}))
    return f


# ----- unit mapping ---------------------------------------------------------------------------

def test_van_heusden_gain_by_hand():
    # TDI = 36 U/day: CF = 1800/36 = 50 mg/dL per U; (1-0.98)(1-0.965)^2 = 0.02 * 0.001225
    # = 2.45e-5; K_i = -60 * 2.45e-5 * 50 = -0.0735 mg/dL per (U/min).
    assert mapping.vh_gain(36.0) == pytest.approx(-0.0735, rel=1e-12)
    assert mapping.vh_gain(36.0, safety_factor=1.5) == pytest.approx(-0.11025, rel=1e-12)
    # Steady state: -0.0735 / 2.45e-5 = -3000 mg/dL per (U/min) = -50 per (U/h) = -CF.
    assert mapping.steady_state_gain_per_u_per_h(-0.0735) == pytest.approx(-50.0, rel=1e-12)
    # One model unit: K / K_i = -2 / -0.0735 = 27.2108843... U/min.
    s = mapping.model_unit(-2.0, 36.0)
    assert s == pytest.approx(27.210884353741497, rel=1e-12)
    # The paper's K u_model equals the patient's K_i (rate - basal).
    basal = 0.0125
    rate = mapping.to_rate(0.001, basal, s)
    assert rate == pytest.approx(0.0125 + 0.027210884353741497, rel=1e-12)
    assert -2.0 * 0.001 == pytest.approx(mapping.vh_gain(36.0) * (rate - basal), rel=1e-12)
    assert mapping.to_model(rate, basal, s) == pytest.approx(0.001, rel=1e-9)
    assert mapping.deviation(150.0) == 40.0 and mapping.deviation(95.5) == -14.5
    assert mapping.clip_rate(-0.3, 0.05) == 0.0 and mapping.clip_rate(0.07, 0.05) == 0.05
    with pytest.raises(ValueError):
        mapping.vh_gain(0.0)
    with pytest.raises(ValueError):
        mapping.model_unit(2.0, 36.0)  # a positive model gain cannot be a patient's


def test_patient_constants_from_csv():
    # adolescent#001 in vpatient_params.csv: u2ss = 1.21697571391 pmol/(kg min), BW = 68.706
    # kg -> 1.21697571391 * 68.706 / 6000 = 0.0139355889 U/min (0.836 U/h); Quest.csv TDI.
    row = VP.loc[VP.Name == "adolescent#001"].iloc[0]
    assert mapping.basal_u_per_min(row.u2ss, row.BW) == pytest.approx(0.013935588899983,
                                                                      rel=1e-12)
    tdi = float(QUEST.loc[QUEST.Name == "adolescent#001", "TDI"].iloc[0])
    assert tdi == pytest.approx(36.7339146827)
    assert mapping.model_unit(-2.0, tdi) == pytest.approx(
        2.0 / (60 * 0.02 * 0.035 ** 2 * 1800 / tdi), rel=1e-12)
    assert len(patient_names()) == 30
    assert {n.split("#")[0] for n in patient_names()} == {"adolescent", "adult", "child"}


def test_structure_check():
    assert mapping.check_vh_structure(A, B, C) == -2.0
    printed = yaml.safe_load(Path(PRINTED).read_text())
    with pytest.raises(ValueError, match="van Heusden"):
        mapping.check_vh_structure(np.array(printed["A"]), B, C)


def test_model_gain_against_the_simulator():
    """The 1800-rule gain and simglucose agree to within a small factor: a sustained extra
    0.1 U/h for 24 h lowers adolescent#001's glucose by about 2.3 CF (measured: 11.3 mg/dL
    against CF * 0.1 = 4.9 mg/dL)."""
    from aps_plant.patient import make_patient
    from simglucose.patient.t1dpatient import Action

    row = VP.loc[VP.Name == "adolescent#001"].iloc[0]
    basal = mapping.basal_u_per_min(row.u2ss, row.BW)
    p = make_patient("adolescent#001")
    for _ in range(1440):
        p.step(Action(CHO=0.0, insulin=basal + 0.1 / 60.0))
    drop = row.Gb - p.observation.Gsub
    tdi = float(QUEST.loc[QUEST.Name == "adolescent#001", "TDI"].iloc[0])
    model_drop = -mapping.steady_state_gain_per_u_per_h(mapping.vh_gain(tdi)) * 0.1
    assert model_drop == pytest.approx(1800.0 / tdi * 0.1, rel=1e-12)  # one CF per U/h
    # simglucose's drop is 2.3 CF (11.3 / 4.9 mg/dL, deterministic: no sensor noise in
    # Gsub); +-13 % around it, so that a gain off by a third (a 1200 or 2400 rule) fails
    assert 2.0 < drop / model_drop < 2.6, (drop, model_drop)


def test_fast_patient_is_simglucose_patient():
    """make_patient's parameters as floats integrate exactly like T1DPatient.withName's
    Series (with simglucose's own right-hand side; aps_plant.patient_ode's, the default, is
    compared with it in tests/test_patient_ode.py)."""
    from aps_plant.patient import make_patient
    from simglucose.patient.t1dpatient import Action, T1DPatient

    a, b = T1DPatient.withName("child#004"), make_patient("child#004", fast=False)
    for k in range(60):
        act = Action(CHO=40.0 if k == 5 else 0.0, insulin=0.05 if k % 7 == 0 else 0.004)
        a.step(act)
        b.step(act)
    np.testing.assert_array_equal(a.state, b.state)
    assert a.observation.Gsub == b.observation.Gsub and a.name == b.name == "child#004"


# ----- the patient backend --------------------------------------------------------------------

def test_patient_delivers_what_the_mapping_says(tmp_path, design):
    from aps_plant.patient import make_patient
    from simglucose.patient.t1dpatient import Action

    sc = load_patient_scenario(_fixed_scenario(tmp_path))
    plant = PatientPlant(design.system, "adult#003", sc, steps=12)
    ref = make_patient("adult#003")
    row = VP.loc[VP.Name == "adult#003"].iloc[0]
    basal = row.u2ss * row.BW / 6000.0
    tdi = float(QUEST.loc[QUEST.Name == "adult#003", "TDI"].iloc[0])
    s = 2.0 / (60 * 0.02 * 0.035 ** 2 * 1800 / tdi)
    assert plant.basal == pytest.approx(basal) and plant.scale == pytest.approx(s)
    assert plant.bg == pytest.approx(row.Gb)
    # u = 0: basal; a large u: the pump's maximum, 4 x basal; a negative u: suspended;
    # a small u: exactly basal + s * u.
    for u, rate in ((0.0, basal), (5.0, 4 * basal), (-10.0, 0.0), (1e-4, basal + s * 1e-4)):
        plant.advance(np.array([u]))
        for _ in range(5):
            ref.step(Action(CHO=0.0, insulin=rate))
        assert plant.last_rate == pytest.approx(rate, rel=1e-12)
        assert plant.saturated == (u in (5.0, -10.0))
        assert plant.last_u[0] == pytest.approx((rate - basal) / s, rel=1e-9, abs=1e-15)
        np.testing.assert_array_equal(plant.patient.state, ref.state)
        assert plant.bg == ref.observation.Gsub
    assert plant.t == 4 and 39.0 <= plant.glucose() <= 600.0


def test_patient_meals_and_seeds(tmp_path, design):
    meals = [{"time_min": 12, "carbs_g": 30}, {"time_min": 60, "carbs_g": 50}]
    sc = load_patient_scenario(_fixed_scenario(tmp_path, meals))
    plant = PatientPlant(design.system, "child#002", sc, steps=36)
    assert plant.meals == [(12, 30.0), (60, 50.0)]
    # Minute 12 is in step 2 (minutes 10..14), minute 60 in step 12.
    assert [float(plant.disturbance(t)[0]) for t in (1, 2, 3, 12)] == [0.0, 30.0, 0.0, 50.0]
    g0 = plant.bg
    for _ in range(36):
        plant.advance(np.zeros(1))
    assert plant.bg > g0 + 30  # 80 g of unannounced carbohydrate on basal insulin
    rnd = load_patient_scenario(PATIENT_DAY)
    day = rnd.meals(288, 5.0)
    assert day == rnd.meals(288, 5.0) and day != rnd.meals(288, 5.0, seed=2)
    assert 2 <= len(day) <= 6 and all(0 <= t < 1440 and g > 0 for t, g in day)
    # The same seed gives the same sensor noise.
    a = PatientPlant(design.system, "child#002", sc, steps=4, seed=9)
    b = PatientPlant(design.system, "child#002", sc, steps=4, seed=9)
    c = PatientPlant(design.system, "child#002", sc, steps=4, seed=10)
    assert a.cgm() == b.cgm() != c.cgm()


# ----- one patient through the ROS graph ------------------------------------------------------

def test_one_patient_through_the_graph(tmp_path, design):
    steps = 36  # 3 simulated hours
    s = run(RunConfig(system_file=PAPER, scenario_file=PATIENT_DAY, policy="self-triggered",
                      steps=steps, out_dir=str(tmp_path / "graph"),
                      extra_params={"plant": {"backend": "simglucose",
                                              "patient": "adolescent#001"}}))
    trace = json.loads((Path(s["out_dir"]) / "trace.json").read_text())
    ref = run_one(PAPER, PATIENT_DAY, "adolescent#001", "self-triggered", steps)["trace"]
    # The graph (separate processes) reproduces the in-process loop exactly; the patient
    # has no model state, the controller's Kalman filter (its side, from the CGM samples and
    # the pump's reports) estimates it.
    assert trace["transmissions"] == ref["transmissions"] == s["transmission_steps"]
    assert all(x == [] for x in trace["state"])
    est = {int(k): v for k, v in trace["estimate"].items()}
    assert sorted(est) == trace["transmissions"]
    np.testing.assert_allclose([est[t] for t in sorted(est)],
                               [ref["state"][t] for t in sorted(est)], rtol=0, atol=1e-9)
    np.testing.assert_allclose(trace["input"][:steps], ref["input"][:steps], rtol=0, atol=1e-9)
    np.testing.assert_allclose(trace["cgm"], ref["cgm"], rtol=0, atol=1e-12)
    assert s["glucose_min_mg_dl"] == pytest.approx(min(ref["bg"]))
    assert s["glucose_max_mg_dl"] == pytest.approx(max(ref["bg"]))
    # Steps outside C∞ judged on the estimates, recomputed with C∞'s H, h.
    P = design.C.normalized()
    outside = [t for t in sorted(est)
               if np.any(P.H @ np.asarray(est[t]) > P.h + 1e-6 * np.max(np.abs(P.h)))]
    assert s["estimate_violation_steps"] == outside and s["state_violations_total"] == 0
    # Adolescent#001 starts at 149 mg/dL (its basal steady state), 39 above the band: the
    # first transmissions find the state outside C∞ and are answered every step.
    assert 0 in outside and trace["transmissions"][:3] == [0, 1, 2]
    assert s["safety_events_by_kind"].get("STATE_OUTSIDE_INVARIANT", 0) >= 1
    assert s["fallback_steps"] == 0 and s["deliveries"] == steps
    gaps = np.diff(trace["transmissions"])
    assert np.all((gaps >= 1) & (gaps <= design.alpha))
    assert [d[0] for d in trace["disturbance"]] == [
        sum(g for m, g in ref["meals"] if 5 * t <= m < 5 * t + 5) for t in range(steps + 1)]


def test_plant_node_refuses_unknown_patient(tmp_path):
    f = tmp_path / "params.yaml"
    f.write_text(yaml.safe_dump({"plant": {"ros__parameters": {
        "system_file": PAPER, "scenario_file": PATIENT_DAY, "backend": "simglucose",
        "patient": "adult#042"}}}))
    p = subprocess.run([sys.executable, "-m", "aps_plant.plant_node", "--ros-args", "-r",
                        "__node:=plant", "--params-file", str(f)],
                       env=ros_env(200 + os.getpid() % 30), capture_output=True, text=True,
                       check=False, timeout=120)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "refusing to start" in p.stdout + p.stderr and "adult#042" in p.stdout + p.stderr


# ----- the cohort command ---------------------------------------------------------------------

def _read_rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def test_cohort_two_patients_two_hours(tmp_path, design, capsys):
    args = ["--config", PAPER, "--scenario", PATIENT_DAY, "--patients",
            "adolescent#001,child#001", "--policies", "periodic,self-triggered",
            "--steps", "24", "--quiet"]
    assert cohort_main(args + ["--out", str(tmp_path / "a")]) == 0
    out = tmp_path / "a"
    for f in ("cohort.csv", "cohort.md", "cohort.json", "fig_tir.png", "fig_glucose.png",
              "fig_transmissions.png"):
        assert (out / f).is_file(), f
    rows = _read_rows(out / "cohort.csv")
    runs = [r for r in rows if r["patient"] != "median"]
    assert [(r["patient"], r["policy"]) for r in runs] == [
        ("adolescent#001", "periodic"), ("adolescent#001", "self-triggered"),
        ("child#001", "periodic"), ("child#001", "self-triggered")]
    for r in runs:
        tr = json.loads((out / "traces" /
                         f"{r['patient'].replace('#', '')}_{r['policy']}.json").read_text())
        bg = np.array(tr["bg"])
        assert len(bg) == 25
        assert float(r["tir_70_180_pct"]) == pytest.approx(
            100 * np.count_nonzero((bg >= 70) & (bg <= 180)) / 25, abs=1e-3)
        assert float(r["below_70_pct"]) == pytest.approx(
            100 * np.count_nonzero(bg < 70) / 25, abs=1e-3)
        assert float(r["mean_bg_mg_dl"]) == pytest.approx(bg.mean(), abs=1e-3)
        tx = len(tr["transmissions"])
        assert int(r["transmissions"]) == tx
        assert float(r["reduction_pct"]) == pytest.approx(100 * (24 - tx) / 24, abs=1e-3)
        if r["policy"] == "periodic":
            assert tr["transmissions"] == list(range(24))
        else:
            assert np.all(np.diff(tr["transmissions"]) <= design.alpha)
        # Transmissions are every step exactly while the state is outside C∞: a
        # transmission whose state is outside is followed by one at the next step, and
        # (self-triggered) one whose state is inside by a gap of alpha.
        P = design.C.normalized()
        outside = [bool(np.any(P.H @ np.asarray(x) > P.h + 1e-6 * np.max(np.abs(P.h))))
                   for x in tr["state"]]
        assert int(r["outside_cinf_steps"]) == sum(outside)
        txs = tr["transmissions"]
        for a, b in itertools.pairwise(txs):
            if outside[a]:
                assert b == a + 1, (a, b)
            elif r["policy"] == "self-triggered":
                assert b == a + design.alpha, (a, b)
    med = [r for r in rows if r["patient"] == "median"]
    assert [m["policy"] for m in med] == ["periodic", "self-triggered"]
    for m in med:
        vals = [float(r["tir_70_180_pct"]) for r in runs if r["policy"] == m["policy"]]
        assert float(m["tir_70_180_pct"]) == pytest.approx(float(np.median(vals)), abs=1e-3)
    meta = json.loads((out / "cohort.json").read_text())["meta"]
    assert meta["seed"] == 1 and meta["scenario_yaml"] == Path(PATIENT_DAY).read_text()
    assert "median" in (out / "cohort.md").read_text()
    # A rerun with the recorded settings reproduces the table.
    assert cohort_main(args + ["--out", str(tmp_path / "b"), "--no-figures"]) == 0
    assert (tmp_path / "b" / "cohort.csv").read_text() == (out / "cohort.csv").read_text()
    assert cohort_main(args + ["--out", str(tmp_path / "c"), "--patients", "adult#099"]) == 2
    assert "adult#099" in capsys.readouterr().err
