"""Issue 10: the unannounced-meal correction (aps_controller.uam) and how the clinical loop uses
it. Expected values are the docstring's formula with numbers computed here, the model's drop
from an impulse response simulated here with scipy, the pump's limits from simglucose's table.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from aps_common.pump_model import PumpModel
from aps_controller.bolus import DIA_MIN, NADIR_WINDOW_STEPS
from aps_controller.uam import UamCorrection, UamSettings, insulin_drop_per_u
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

DESIGNS = sorted((ROOT / "designs").glob("*.yaml"))
CR, CF = 10.0, 40.0


def rising(g_now: float, rate: float, n: int = 7) -> list[float]:
    """Filtered glucose rising by ``rate`` mg/dL per step, ending at ``g_now``."""
    return [g_now - rate * (n - 1 - k) for k in range(n)]


def test_a_detected_rise_gets_the_formula_correction() -> None:
    c = UamSettings()
    uam = UamCorrection(CR, CF)
    g, r, iob = 180.0, 5.0, 0.5
    # By hand (docstring steps 2-4): P = min(180 + 5 * 18 / 2, 250) - 40 * 0.5 = 205,
    # R = (205 - 120) / 40 = 2.125 U, B = 1.0 * 2.125 U.
    assert (c.project_steps, c.cap_mg_dl, c.target_mg_dl, c.fraction) == (18, 250.0, 120.0, 1.0)
    assert uam.bolus(0, rising(g, r), iob) == pytest.approx(2.125)
    # The dose factor scales it.
    assert UamCorrection(CR, CF).bolus(0, rising(g, r), iob, factor=0.5) == pytest.approx(
        1.0625)


def test_no_correction_without_a_rise_or_when_low_or_at_the_peak() -> None:
    uam = UamCorrection(CR, CF)
    assert uam.bolus(0, [240.0] * 7, 0.0) == 0.0, "high but flat: no meal"
    assert uam.bolus(0, rising(135.0, 5.0), 0.0) == 0.0, "below above_mg_dl"
    assert uam.bolus(0, rising(200.0, 5.0)[:6], 0.0) == 0.0, "too short a history"
    # Risen 30 mg/dL in 30 min but flat over the last 15 min: at the peak, no insulin.
    peak = [170.0, 180.0, 190.0, 200.0, 200.0, 200.0, 200.0]
    assert uam.rises(peak) == pytest.approx((5.0, 0.0))
    assert uam.bolus(0, peak, 0.0) == 0.0
    assert uam.bolus(0, [float("nan")] * 7, 0.0) == 0.0


def test_insulin_on_board_reduces_and_its_bound_blocks_the_correction() -> None:
    g = rising(220.0, 6.0)
    doses = [UamCorrection(CR, CF).bolus(0, g, iob) for iob in (0.0, 1.0, 2.0, 3.5)]
    # By hand: P = 250 - 40 IOB (capped), B = (130 - 40 IOB) / 40: 3.25, 2.25, 1.25, < 0.
    assert doses[:3] == pytest.approx([3.25, 2.25, 1.25])
    assert doses[0] > doses[1] > doses[2] > 0.0 == doses[3], doses
    # The bound: at most max_iob_u - IOB (60 g / CR = 6 U), nothing at or above it.
    uam = UamCorrection(CR, 5.0)                     # a small CF: a large correction
    assert uam.max_iob_u == pytest.approx(6.0)
    assert uam.bolus(0, g, 4.5) == pytest.approx(1.5)
    assert UamCorrection(CR, 5.0).bolus(0, g, 6.0) == 0.0
    assert UamCorrection(CR, 5.0).bolus(0, g, 7.0) == 0.0
    # ... or max_iob_tdi of the total daily insulin when that is smaller: 0.09 x 40 = 3.6 U.
    tdi = UamCorrection(CR, 5.0, tdi_u_per_day=40.0)
    assert tdi.max_iob_u == pytest.approx(3.6)
    assert tdi.bolus(0, g, 3.0) == pytest.approx(0.6)
    assert UamCorrection(CR, 5.0, tdi_u_per_day=40.0).bolus(0, g, 3.6) == 0.0


def test_gap_between_corrections_and_the_cap() -> None:
    uam = UamCorrection(CR, CF)
    g = rising(200.0, 5.0)
    gap = uam.cfg.gap_steps
    assert uam.bolus(10, g, 0.0) > 0.0
    assert uam.bolus(10 + gap - 1, g, 0.0) == 0.0, "within gap_steps of the last"
    assert uam.bolus(10 + gap, g, 0.0) > 0.0
    # Above the cap the projected glucose no longer grows: 300 and 400 dose the same.
    a = UamCorrection(CR, CF).bolus(0, rising(300.0, 5.0), 0.0)
    b = UamCorrection(CR, CF).bolus(0, rising(400.0, 5.0), 0.0)
    assert a == pytest.approx(b) == pytest.approx((250.0 - 120.0) / CF)


@settings(max_examples=200, deadline=None)
@given(g=st.floats(50.0, 600.0), rate=st.floats(-20.0, 40.0), iob=st.floats(-3.0, 30.0),
       cr=st.floats(2.0, 40.0), cf=st.floats(3.0, 200.0), factor=st.floats(0.4, 1.0))
def test_never_outside_the_pump_limits_nor_the_iob_bound(g: float, rate: float, iob: float,
                                                          cr: float, cf: float,
                                                          factor: float) -> None:
    pump = PumpModel.named("Insulet")
    uam = UamCorrection(cr, cf, pump)
    b = uam.bolus(0, rising(g, rate), iob, factor)
    assert 0.0 <= b <= pump.max_bolus_units(5.0) + 1e-9
    assert b == pytest.approx(pump.bolus_units(b, 5.0)), "a deliverable amount"
    if b > 0.0:
        assert b <= uam.max_iob_u - iob + 1e-9


def test_insulin_drop_per_u_is_the_model_impulse_response() -> None:
    from scipy.signal import lfilter

    k, p1, p2 = -0.002, 0.987, 0.963
    u = np.zeros(1000)
    u[0] = 12.0                                       # 1 U in one 5-min step, as U/h
    den = np.polymul([1.0, -p1], np.polymul([1.0, -p2], [1.0, -p2]))
    y = lfilter([0.0, 0.0, 0.0, k], den, u)
    assert insulin_drop_per_u(k, p1, p2) == pytest.approx(-y.min(), rel=1e-9)
    assert insulin_drop_per_u(0.0, p1, p2) == 0.0
    with pytest.raises(ValueError, match="recent_steps"):
        UamCorrection(CR, CF, settings=UamSettings(recent_steps=7))
    with pytest.raises(ValueError, match="CR and CF"):
        UamCorrection(0.0, CF)


# ----- in the clinical loop -------------------------------------------------------------------

def _loop(design: Path, g0: float, meal_at: int | None = None):
    from aps_controller.clinical_loop import ClinicalLoop, load_clinical

    des, C, alpha = load_clinical(design)
    loop = ClinicalLoop(des, C, alpha, "periodic", cgm0=g0, pump=PumpModel.named(des.pump),
                        meals_announced=False)
    if meal_at is not None:
        loop.announce(meal_at, 40.0)
    return des, loop


def _docstring_bolus(uam, recent: list[float], iob: float, factor: float,
                     since_last: int) -> float:
    """Steps 1-4 of aps_controller.uam's docstring, written out here from the text (not the
    module's code): the correction [U] for the filtered glucose ``recent`` (oldest first)."""
    c = uam.cfg
    n, m = c.rise_steps, c.recent_steps
    if len(recent) <= n or since_last < c.gap_steps:
        return 0.0
    g = recent[-1]
    r, r_recent = (g - recent[-1 - n]) / n, (g - recent[-1 - m]) / m
    if not (g >= c.above_mg_dl and r >= c.rise_mg_dl_per_step
            and r_recent >= c.rise_mg_dl_per_step):
        return 0.0
    projected = min(g + min(r, r_recent) * c.project_steps / 2, c.cap_mg_dl) \
        - uam.cf * max(iob, 0.0)
    units = min(factor * c.fraction * (projected - c.target_mg_dl) / uam.cf,
                uam.max_iob_u - iob)
    return uam.pump.bolus_units_at_most(units, 5.0) if units > 0 else 0.0


def _run(loop, glucose: list[float], basal: float, meal_at: int | None = None) -> list[float]:
    boluses = []
    last = -10 ** 9  # step of the last correction
    for k, g in enumerate(glucose[1:]):
        expect = None
        if k != meal_at:
            expect = _docstring_bolus(loop.uam, list(loop._recent), loop.calc.iob(),
                                      loop.calc.factor, k - last)
        plan = loop.decide(k, glucose[k])
        boluses.append(plan.bolus_u)
        if expect is not None and k - loop._last_meal_step >= np.ceil(DIA_MIN / 5.0):
            assert plan.bolus_u == pytest.approx(expect), k
            if plan.bolus_u > 0:
                last = k
        loop.advance(basal, plan.bolus_u / 5.0, g)
    return boluses


def test_loop_corrects_an_unannounced_rise_but_not_an_announced_meals() -> None:
    des, loop = _loop(DESIGNS[0], 150.0)
    basal = des.basal_u_per_h / 60.0
    rise = [150.0 + 10.0 * k for k in range(12)] + [270.0] * 60
    given_ = [k for k, b in enumerate(_run(loop, rise, basal)) if b > 0]
    assert given_, "a 10 mg/dL per 5 min rise is an unannounced meal"
    assert all(b - a >= loop.uam.cfg.gap_steps for a, b in itertools.pairwise(given_))
    # (in the loop these corrections are set by step 4's insulin-on-board bound, which the
    # comparison with the docstring's steps checks; steps 2-3 are unit-tested above)
    # The same rise after an announced meal's bolus is that meal's: no correction within DIA.
    des, loop = _loop(DESIGNS[0], 150.0, meal_at=0)
    b_meal = _run(loop, [150.0] * 20 + rise, basal, meal_at=0)
    dia_steps = int(np.ceil(DIA_MIN / 5.0))
    assert b_meal[0] > 0.0
    assert all(b == 0.0 for b in b_meal[1:dia_steps])


def test_loop_doses_by_the_model_drop_within_the_patients_iob_bound() -> None:
    from aps_controller.clinical_model import PatientDesign

    for f in DESIGNS:
        des = PatientDesign.load(f)
        _, loop = _loop(f, 150.0)
        drop = insulin_drop_per_u(des.K, des.p1, des.p2)
        assert loop.uam.cf == pytest.approx(max(des.cf, drop))
        tdi = float(des.doc["patient"]["tdi_u_per_day"])
        assert loop.uam.max_iob_u == pytest.approx(min(60.0 / des.cr, 0.09 * tdi))
        if des.patient == "child#001":
            assert loop.uam.cf > 3 * des.cf, "the table's CF overdoses this child"


def test_a_correction_followed_by_a_low_teaches_the_dose_factor() -> None:
    design = next(f for f in DESIGNS if f.stem == "adult001")
    des, loop = _loop(design, 150.0)
    basal = des.basal_u_per_h / 60.0
    rise = [150.0 + 12.0 * k for k in range(10)]
    boluses = _run(loop, rise, basal)
    assert max(boluses) >= loop.uam.cfg.learn_min_u
    assert loop.calc.factor == 1.0
    # The glucose then falls to 50 mg/dL after the first hour: the factor is cut.
    fall = [260.0] + [50.0] * NADIR_WINDOW_STEPS[1]
    k0 = loop.step
    for k, g in enumerate(fall[1:]):
        loop.advance(basal, 0.0, g)
    assert loop.step == k0 + NADIR_WINDOW_STEPS[1]
    assert loop.calc.factor < 1.0


@settings(max_examples=100, deadline=None)
@given(x=st.floats(0.0, 40.0))
def test_pump_rounds_a_bound_down(x: float) -> None:
    from aps_common.pump_model import U2PMOL

    pump = PumpModel.named("Insulet")
    q = pump.bolus_units_at_most(x, 5.0)
    assert q <= x + 1e-12 and q == pytest.approx(pump.bolus_units(q, 5.0))
    if x <= pump.max_bolus_units(5.0):
        assert x - q < pump.inc_bolus / U2PMOL * 5.0 + 1e-12
