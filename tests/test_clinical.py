"""Issue 10: identification, pump model, bolus, per-patient designs, the clinical decision and
the multi-day study runner.

Expected values come from outside the code under test: the identification from a linear plant
simulated here with chosen parameters, the pump model from simglucose's own ``InsulinPump``, the
bolus from the formula with numbers computed here, the robust guarantee from the design's own
matrices, the study's metrics recomputed from its trace files.
"""

from __future__ import annotations

import csv
import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from aps_common.pump_model import PumpModel
from aps_controller.bolus import DIA_MIN, BolusCalculator, iob_fraction
from aps_controller.clinical_decision import ClinicalController
from aps_controller.clinical_model import PatientDesign, RobustState
from aps_design.model import InsulinModel, MealModel, fit_insulin, fit_meal, nrmse
from aps_offline.invariant import max_rci
from aps_offline.safe_time import open_loop_constraints, safe_time
from aps_offline.system import load_system
from conftest import ROOT

DESIGNS = sorted((ROOT / "designs").glob("*.yaml"))


# ----- identification -------------------------------------------------------------------------

def test_fit_insulin_recovers_known_parameters() -> None:
    rng = np.random.default_rng(3)
    u = np.zeros(400)
    u[20] = 24.0                      # a 2-U bolus
    u[150:190] = 1.0                  # a temp basal
    u[260:300] = -0.8                 # a suspension
    true = (-0.012, 0.975, 0.93)
    y = lfilter_ref(u, *true)
    got = fit_insulin(y, u)
    assert got.K == pytest.approx(true[0], rel=1e-3)
    assert sorted([got.p1, got.p2, got.p2]) == pytest.approx(
        sorted([true[1], true[2], true[2]]), abs=1e-3)
    # With measurement noise the fit is still close and its NRMSE small.
    yn = y + rng.normal(0, 0.5, y.size)
    noisy = fit_insulin(yn, u)
    assert noisy.steady_state_gain() == pytest.approx(
        true[0] / ((1 - true[1]) * (1 - true[2]) ** 2), rel=0.05)
    assert nrmse(y, noisy.simulate(u)) < 0.05


def lfilter_ref(u: np.ndarray, K: float, p1: float, p2: float) -> np.ndarray:
    """y(t) = a1 y(t-1) + a2 y(t-2) + a3 y(t-3) + K u(t-3), written out (not scipy)."""
    a1, a2, a3 = p1 + 2 * p2, -(2 * p1 * p2 + p2 ** 2), p1 * p2 ** 2
    y = np.zeros(u.size + 1)
    for t in range(3, u.size + 1):
        y[t] = a1 * y[t - 1] + a2 * y[t - 2] + a3 * y[t - 3] + K * u[t - 3]
    return y


def test_fit_meal_recovers_delay_and_poles() -> None:
    c = np.zeros(300)
    c[10], c[120] = 50.0, 70.0
    true = MealModel(0.35, 0.9, 0.97, 3)
    y = true.simulate(c)
    got = fit_meal(y, c)
    assert got.d == 3
    assert got.Km == pytest.approx(0.35, rel=1e-3)
    assert sorted([got.q1, got.q2]) == pytest.approx([0.9, 0.97], abs=1e-3)


def test_canonical_form_matches_transfer_function() -> None:
    im = InsulinModel(-0.01, 0.97, 0.95)
    A, B, C = im.canonical()
    u = np.sin(np.arange(100) / 7.0)
    x, ys = np.zeros(3), [0.0]
    for ut in u:
        x = A @ x + B[:, 0] * ut
        ys.append(float((C @ x)[0]))
    assert np.allclose(ys, im.simulate(u), atol=1e-12)


# ----- pump and bolus -------------------------------------------------------------------------

def test_pump_model_is_simglucose_insulet() -> None:
    from simglucose.actuator.pump import InsulinPump

    ref = InsulinPump.withName("Insulet")
    pm = PumpModel.named("Insulet")
    rng = np.random.default_rng(0)
    for r in np.concatenate([rng.uniform(-1, 40, 200), [0.0, 30.0, 31.0, 1e-7]]):
        assert pm.basal(r) == pytest.approx(ref.basal(r), abs=1e-15)
        assert pm.bolus_rate(r) == pytest.approx(ref.bolus(r), abs=1e-15)
    with pytest.raises(ValueError, match="unknown pump"):
        PumpModel.named("nope")


def test_pump_delivers_both_channels_as_simglucose() -> None:
    from simglucose.actuator.pump import InsulinPump

    ref = InsulinPump.withName("Insulet")
    pm = PumpModel.named("Insulet")
    basal = 0.0183  # U/min
    for temp, bolus in [(0.0, 0.0), (0.9, 0.0), (-5.0, 0.0), (2.0, 4.33), (600.0, 99.0)]:
        got_temp, got_bolus = pm.deliver(basal, temp, bolus)
        assert basal + got_temp / 60.0 == pytest.approx(ref.basal(basal + temp / 60.0),
                                                        abs=1e-15)
        assert got_bolus == pytest.approx(ref.bolus(bolus / 5.0) * 5.0, abs=1e-15)
    assert pm.deliver(basal, -5.0, 0.0)[0] == pytest.approx(-60.0 * basal)  # suspend, not < 0


def test_iob_curve() -> None:
    f = [iob_fraction(t) for t in np.arange(0, DIA_MIN + 10, 5)]
    assert f[0] == 1.0 and f[-1] == 0.0
    assert all(a >= b for a, b in itertools.pairwise(f))
    assert 0.4 < iob_fraction(120.0) < 0.8   # about half on board after 2 h


def test_bolus_logic() -> None:
    calc = BolusCalculator(cr_g_per_u=10.0, cf_mg_dl_per_u=40.0)
    assert calc.bolus(60.0, 120.0) == pytest.approx(6.0)          # meal only
    for g in (100.0, 101.0, 125.0, 149.0, 150.0):                 # no correction 100..150
        assert calc.bolus(60.0, g) == pytest.approx(6.0), g
    assert calc.bolus(60.0, 151.0) == pytest.approx(6.0 + 11.0 / 40)  # just above: (151-140)/40
    assert calc.bolus(60.0, 99.0) == pytest.approx(6.0 - 1.0 / 40)    # just below: (99-100)/40
    assert calc.bolus(60.0, 200.0) == pytest.approx(6.0 + 1.5)    # + (200-140)/40
    assert calc.bolus(60.0, 80.0) == pytest.approx(6.0 - 0.5)     # (80-100)/40: less when low
    calc.record(1.5)                                              # 1.5 U just given
    iob = calc.iob()
    assert iob == pytest.approx(1.5 * iob_fraction(5.0))
    assert calc.bolus(60.0, 200.0) == pytest.approx(6.0 + max(0.0, 1.5 - iob))
    small = PumpModel("small", 0.0, 0.6, 0.05, 0.0, 30.0, 0.05)   # at most 3 U in 5 min
    assert BolusCalculator(10.0, 40.0, small).bolus(100.0, 120.0) == pytest.approx(3.0)
    with pytest.raises(ValueError):
        calc.bolus(-1.0, 100.0)


# ----- per-patient designs --------------------------------------------------------------------

def test_thirty_design_files() -> None:
    assert len(DESIGNS) == 30
    for f in DESIGNS:
        s = load_system(f)
        res = max_rci(s, time_budget_s=10.0)
        assert res.converged, f.name
        assert safe_time(s, res.set, j_max=6).alpha >= 1, f.name
        des = PatientDesign.load(f)
        assert des.doc["design"]["status"] in ("ok", "ok-below-basal"), f.name
        assert des.doc["versions"]["simglucose"] == "0.2.11"
        assert {"insulin", "meal", "validation", "residual"} <= set(des.doc["experiments"])
        assert s.U.vertices().min() == pytest.approx(-des.basal_u_per_h)  # no negative insulin


def _controller(policy: str = "self-triggered", f: Path | None = None):
    des = PatientDesign.load(f or DESIGNS[0])
    s = des.system()
    C = max_rci(s).set.minimal()
    alpha = safe_time(s, C, j_max=6).alpha
    return des, s, C, alpha, ClinicalController(des, C, alpha, policy)


@pytest.mark.parametrize("f", [DESIGNS[0], DESIGNS[15], DESIGNS[25]], ids=lambda p: p.stem)
def test_controller_never_plans_outside_U_and_keeps_the_guarantee(f: Path) -> None:
    _, s, C, _, ctrl = _controller("self-triggered", f)
    V = s.U.vertices()
    lo, hi = float(V.min()), float(V.max())
    rng = np.random.default_rng(1)
    Cv = C.vertices()
    n_inside = 0
    for k in range(150):
        if k % 3:   # inside C∞: convex combinations of its vertices
            lam = rng.dirichlet(np.ones(len(Cv)))
            z = lam @ Cv
        else:       # anywhere, also far outside
            z = rng.uniform(-150, 150, 2)
        xhat = rng.normal(0, 40, ctrl.Ap.shape[0])
        known = (rng.choice([0.0, 60.0]), rng.choice([0.0, 50.0]))
        d = ctrl.decide(k, z, xhat, known)
        u = d.inputs[:, 0]
        assert np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9)
        if d.inside_invariant:
            n_inside += 1
            # The robust guarantee: every w sequence in W keeps z_1..z_j in C∞.
            j = len(u)
            olc = open_loop_constraints(s, C, j)
            ns = olc.n_state_rows
            assert np.all(olc.F[:ns] @ z + olc.G[:ns] @ u <= olc.g[:ns] + 1e-6)
    assert n_inside >= 90


def test_robust_state_is_exact() -> None:
    des, s, _, _, _ = _controller()
    st = RobustState(des, 150.0)
    rng = np.random.default_rng(2)
    for _ in range(50):
        z0 = st.z
        u = rng.uniform(-1, 2)
        cgm = rng.uniform(60, 300)
        w = st.update(u, cgm)
        assert np.allclose(st.z, s.A @ z0 + s.B[:, 0] * u + s.E[:, 0] * w)
        # the split is exact: insulin effect + residual + basal glucose is the CGM value
        assert st.e + st.r + des.gb == pytest.approx(cgm, abs=1e-9)
        assert st.e == pytest.approx(des.pe * z0[0] + des.ke * u)


# ----- the study runner -----------------------------------------------------------------------

def _study(out: Path, policies: str, extra: list[str] | None = None) -> list[dict]:
    from aps_study.clinical import main

    rc = main(["--patients", "adult#001,child#002", "--days", "1", "--policies", policies,
               "--out", str(out), "--quiet", "--no-figures", "--traces"] + (extra or []))
    assert rc == 0
    with open(out / "study.csv") as f:
        return list(csv.DictReader(f))


def test_study_two_patients_one_day(tmp_path: Path) -> None:
    rows = _study(tmp_path / "a", "periodic,self-triggered,bb,basal")
    assert len(rows) == 8
    by = {(r["patient"], r["policy"]): r for r in rows}
    for (p, pol), r in by.items():
        t = json.loads((tmp_path / "a" / "traces" /
                        f"{p.replace('#', '')}_{pol}.json").read_text())
        bg = np.array(t["bg"])
        assert bg.size == 289
        assert float(r["tir_70_180_pct"]) == pytest.approx(
            100 * np.mean((bg >= 70) & (bg <= 180)), abs=1e-3)
        assert float(r["below_54_pct"]) == pytest.approx(100 * np.mean(bg < 54), abs=1e-3)
        assert int(r["transmissions"]) == len(t["transmissions"])
        if pol == "basal":
            assert sum(t["bolus_u"]) == 0.0
        else:   # announced meals got a bolus
            assert sum(t["bolus_u"]) > 0.0
            assert all(t["bolus_u"][s] > 0 for s, _ in t["announced"])
    for p in ("adult#001", "child#002"):
        assert int(by[(p, "self-triggered")]["transmissions"]) < \
            int(by[(p, "periodic")]["transmissions"]) / 2
        assert int(by[(p, "periodic")]["outside_unexplained_steps"]) == 0
        assert int(by[(p, "self-triggered")]["outside_unexplained_steps"]) == 0
    # Determinism: the same command gives the same table.
    again = _study(tmp_path / "b", "periodic,self-triggered,bb,basal")
    assert again == rows
    # Unannounced: no meal bolus; only unannounced-meal corrections (aps_controller.uam), each
    # at a transmission and at least gap_steps after the last.
    from aps_controller.uam import UamSettings

    UAM_GAP_STEPS = UamSettings().gap_steps

    un = _study(tmp_path / "c", "self-triggered", ["--no-announce"])
    assert un[0]["policy"] == "self-triggered"
    for p in ("adult001", "child002"):
        t = json.loads((tmp_path / "c" / "traces" / f"{p}_self-triggered.json").read_text())
        assert t["announced"] == []
        given = [k for k, b in enumerate(t["bolus_u"]) if b > 0]
        assert set(given) <= set(t["transmissions"])
        assert all(b - a >= UAM_GAP_STEPS for a, b in itertools.pairwise(given))


@pytest.mark.parametrize("cmd", [
    ["aps_study.clinical", "--patients", "nobody"],
    ["aps_study.clinical", "--designs", "/nonexistent", "--patients", "adult#001"],
    ["aps_study.clinical", "--settings", "{bad"],
    ["aps_design.cli", "identify", "--patient", "nobody"],
    ["aps_design.cli", "identify", "--band", "250,70"],
])
def test_bad_input_one_line_exit_2(cmd: list[str]) -> None:
    r = subprocess.run([sys.executable, "-m", *cmd], capture_output=True, text=True,
                       timeout=120, check=False)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


# ----- the clinical loop (controller side, graph and study alike) -----------------------------

def test_design_file_alpha_is_capped_by_the_file() -> None:
    from aps_offline.design import load_design

    f = DESIGNS[0]
    cap = PatientDesign.load(f).doc["design"]["alpha_cap"]
    d = load_design(f)
    C = max_rci(load_system(f)).set
    assert d.alpha == min(cap, safe_time(load_system(f), C, j_max=cap).alpha)
    assert d.alpha <= cap


def test_clinical_loop_due_announce_and_bolus() -> None:
    from aps_controller.clinical_loop import ClinicalLoop, load_clinical

    des, C, alpha = load_clinical(DESIGNS[0])
    loop = ClinicalLoop(des, C, alpha, "self-triggered", cgm0=des.gb,
                        pump=PumpModel.named(des.pump))
    assert loop.due(0)
    plan = loop.decide(0, des.gb)
    assert plan.bolus_u == 0.0 and plan.next_transmission_step == alpha
    basal = des.basal_u_per_h / 60.0
    for k in range(2):
        loop.advance(basal, 0.0, des.gb)
    assert not loop.due(2)
    loop.announce(2, 60.0)
    assert loop.due(2), "an announced meal is a decision"
    plan = loop.decide(2, des.gb)
    calc = BolusCalculator(des.cr, des.cf, PumpModel.named(des.pump))
    assert plan.bolus_u == pytest.approx(calc.bolus(60.0, des.gb)) and plan.bolus_u > 0
    with pytest.raises(ValueError, match="states are at step 2"):
        loop.decide(5, des.gb)
    with pytest.raises(ValueError, match=">= 0 g"):
        loop.announce(3, -1.0)
    with pytest.raises(ValueError, match="no controller"):
        ClinicalLoop(des, C, alpha, None, des.gb).decide(0, des.gb)


def test_cgm_wakes_for_an_announced_meal() -> None:
    from aps_cgm.sensor import CgmLogic

    cgm = CgmLogic(max_sleep=6)
    assert cgm.on_sample(0, 120.0) is not None
    assert cgm.on_request(0, 6) is None  # sleep until step 6
    assert cgm.on_sample(1, 121.0) is None
    assert cgm.wake(3) and not cgm.wake(9) and not cgm.wake(1)
    assert cgm.on_sample(2, 122.0) is None
    tx = cgm.on_sample(3, 123.0)
    assert tx is not None and [s.step for s in tx.samples] == [1, 2, 3]


def test_consensus_metrics_by_hand() -> None:
    from aps_common.glycemia import consensus_metrics

    bg = [50.0, 60.0, 70.0, 180.0, 181.0, 260.0, 100.0, 100.0]
    m = consensus_metrics(bg)
    assert m["tir_70_180_pct"] == pytest.approx(100 * 4 / 8)
    assert m["below_70_pct"] == pytest.approx(100 * 2 / 8)
    assert m["below_54_pct"] == pytest.approx(100 * 1 / 8)
    assert m["above_180_pct"] == pytest.approx(100 * 2 / 8)
    assert m["above_250_pct"] == pytest.approx(100 * 1 / 8)
    mean = sum(bg) / 8
    sd = (sum((b - mean) ** 2 for b in bg) / 8) ** 0.5
    assert m["cv_pct"] == pytest.approx(100 * sd / mean) and m["mean_bg_mg_dl"] == mean
    with pytest.raises(ValueError):
        consensus_metrics([])


def test_adaptive_horizon_without_lps_equals_tau() -> None:
    """τ(z) from the vertex test (X_j = C∞ up to the cap, computed once) is τ(z) by LPs."""
    from aps_controller.clinical_decision import ClinicalController
    from aps_controller.clinical_loop import load_clinical
    from aps_offline.safe_time import tau

    des, C, alpha = load_clinical(DESIGNS[7])
    ctrl = ClinicalController(des, C, alpha, "adaptive")
    rng = np.random.default_rng(5)
    V = C.vertices()
    pts = [w @ V for w in rng.dirichlet(np.ones(len(V)), 40)]  # convex combinations: in C∞
    for z in [*pts, *V]:
        j, _ = tau(des.system(), C, z, j_max=ctrl.cfg.adaptive_max)
        assert ctrl.planned_horizon(z) == max(j, 1)


# ----- the fixes of the per-patient lows (issue 10, target: < 54 mg/dL <= 1 % for everyone) ------

def test_run_to_run_factor_reduces_the_bolus_after_a_low_only() -> None:
    from aps_controller.bolus import FACTOR_MIN, NADIR_MG_DL, NADIR_WINDOW_STEPS

    cr, cf = 10.0, 40.0
    calc = BolusCalculator(cr, cf)
    b = calc.bolus(60.0, 120.0)
    assert b == pytest.approx(6.0)
    calc.meal_bolus_given(b)
    for k in range(NADIR_WINDOW_STEPS[1]):      # in range all the time: no change
        calc.record(0.0, 100.0)
    assert calc.bolus(60.0, 120.0) == pytest.approx(6.0)
    calc.meal_bolus_given(6.0)
    nadir = 50.0
    for k in range(NADIR_WINDOW_STEPS[1]):
        # a low inside the first hour is not the bolus's; the later one is
        g = 40.0 if k < NADIR_WINDOW_STEPS[0] - 1 else (nadir if k == 30 else 110.0)
        calc.record(0.0, g)
    # By hand: 6 U had (90 - 50) / 40 = 1 U too much; f = 1 - 1 / 6.
    excess = (NADIR_MG_DL - nadir) / cf
    f = 1.0 - excess / 6.0
    assert calc.factor == pytest.approx(f) and f < 1.0
    assert calc.bolus(60.0, 120.0) == pytest.approx(6.0 * f)
    # A high nadir after a meal never raises the dose (the temp basal corrects highs).
    calc.meal_bolus_given(6.0 * f)
    for _ in range(NADIR_WINDOW_STEPS[1]):
        calc.record(0.0, 250.0)
    assert calc.factor == pytest.approx(f)
    # A nadir between LOW (80) and 90 is not a low: no change.
    calc.meal_bolus_given(5.0)
    for _ in range(NADIR_WINDOW_STEPS[1]):
        calc.record(0.0, 85.0)
    assert calc.factor == pytest.approx(f)
    # The insulin on board shares the blame: 2 U on board + 2 U bolus, 1 U too much.
    on_board = BolusCalculator(cr, cf)
    on_board.record(2.0 / iob_fraction(5.0))     # leaves exactly 2 U on board
    assert on_board.iob() == pytest.approx(2.0)
    on_board.meal_bolus_given(2.0)
    for _ in range(NADIR_WINDOW_STEPS[1]):
        on_board.record(0.0, 50.0)
    assert on_board.factor == pytest.approx(1.0 - 1.0 / 4.0)
    # The next meal bolus closes a window early; repeated lows stop at FACTOR_MIN.
    for _ in range(20):
        calc.meal_bolus_given(5.0)
        for _ in range(NADIR_WINDOW_STEPS[0] + 1):
            calc.record(0.0, 20.0)
    calc.meal_bolus_given(0.0)
    assert calc.factor == pytest.approx(FACTOR_MIN)


def test_predictor_does_not_extrapolate_cgm_noise() -> None:
    """With no insulin and no meal, CGM noise around Gb must not make the predictor expect
    large excursions 3 h ahead (the earlier filter, process noise through the insulin chain's
    poles near 1, predicted swings of hundreds of mg/dL)."""
    from aps_controller.clinical_model import SIGMA_V, Predictor

    for f in (DESIGNS[0], DESIGNS[22], DESIGNS[27]):
        des = PatientDesign.load(f)
        pred = Predictor(des, des.gb)
        A36 = np.linalg.matrix_power(pred.A, 36)
        rng = np.random.default_rng(3)
        worst = 0.0
        for _ in range(600):
            pred.update(0.0, 0.0, des.gb + rng.normal(0.0, SIGMA_V))
            worst = max(worst, abs(float((pred.C @ A36 @ pred.x)[0])))
        assert worst < 3 * SIGMA_V, (f.stem, worst)


def test_no_temp_basal_above_basal_when_glucose_is_low() -> None:
    """At a filtered glucose below 90 mg/dL with 60 g of carbohydrate announced and no bolus,
    the QP's plan adds insulin (checked with the rule switched off); the decision does not."""
    from aps_controller.clinical_decision import ClinicalSettings

    des = PatientDesign.load(DESIGNS[0])
    s = des.system()
    C = max_rci(s).set.minimal()
    alpha = safe_time(s, C, j_max=6).alpha
    z = C.vertices().mean(axis=0)
    on = ClinicalController(des, C, alpha, "self-triggered")
    off = ClinicalController(des, C, alpha, "self-triggered",
                             ClinicalSettings(no_high_temp_mg_dl=0.0))
    for glucose in (85.0, 200.0):
        x = np.zeros(on.Ap.shape[0])
        x[-2] = glucose - des.gb          # the offset: filtered glucose = ``glucose``
        assert des.gb + float((on.Cp @ x)[0]) == pytest.approx(glucose)
        d_off = off.decide(0, z, x, (0.0, 60.0))
        d_on = on.decide(0, z, x, (0.0, 60.0))
        assert np.max(d_off.inputs) > 0.0, "the QP doses for the meal"
        if glucose < on.cfg.no_high_temp_mg_dl:
            assert np.all(d_on.inputs <= 1e-12) and d_on.status == "no-high-temp"
        else:
            assert np.allclose(d_on.inputs, d_off.inputs)


def test_unannounced_rise_gets_a_partial_correction_once() -> None:
    # A patient who announces meals (the default mode): the conservative correction.
    from aps_controller.clinical_loop import (
        UAM_FRACTION,
        UAM_GAP_STEPS,
        UAM_MEAL_GAP_STEPS,
        ClinicalLoop,
        load_clinical,
    )

    des, C, alpha = load_clinical(DESIGNS[0])
    basal = des.basal_u_per_h / 60.0

    def run(glucose: list[float], meal_at: int | None = None
            ) -> tuple[ClinicalLoop, list[float]]:
        loop = ClinicalLoop(des, C, alpha, "periodic", cgm0=glucose[0],
                            pump=PumpModel.named(des.pump))
        if meal_at is not None:
            loop.announce(meal_at, 40.0)
        boluses = []
        calc = loop.calc
        for k, g in enumerate(glucose[1:]):
            # The correction as the module docstring states it, written out here: a fraction
            # of the pump-rounded full correction of the filtered glucose to the target, less
            # the insulin on board (not the calculator's own bolus()).
            full = max(0.0, (loop.pred.glucose() - calc.target) / calc.cf
                       - max(calc.iob(), 0.0))
            expect = UAM_FRACTION * calc.pump.bolus_units(calc.factor * full, 5.0)
            plan = loop.decide(k, glucose[k])
            boluses.append(plan.bolus_u)
            if plan.bolus_u > 0 and k != meal_at:
                assert plan.bolus_u == pytest.approx(expect) and expect > 0
            loop.advance(basal, plan.bolus_u / 5.0, g)
        return loop, boluses

    flat = [240.0] * 60
    _, b_flat = run(flat)
    assert sum(b_flat) == 0.0, "high but not rising: no meal"
    rising = [150.0 + 10.0 * k for k in range(12)] + [270.0] * 60
    _, b_rise = run(rising)
    given = [k for k, b in enumerate(b_rise) if b > 0]
    assert given, "a 10 mg/dL per 5 min rise above 180 is a meal"
    assert all(b - a >= UAM_GAP_STEPS for a, b in itertools.pairwise(given))
    # The same rise after an announced meal's bolus is that meal's: no correction within DIA.
    late = [150.0] * 20 + rising
    _, b_meal = run(late, meal_at=0)
    assert b_meal[0] > 0.0
    dia_steps = int(np.ceil(DIA_MIN / 5.0))
    assert UAM_MEAL_GAP_STEPS == dia_steps
    assert all(b == 0.0 for b in b_meal[1:dia_steps])
