"""Issue 21: the fixed-K baseline and the metrics that judge a sleeping CGM.

Expected values come from outside the code under test: transmission steps from the policy's
definition (a timer of K steps, meal wakes from the scenario's announcements), detection
delays and band exits from traces written here by hand.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from aps_common.policy import FIXED_POLICIES, canonical, fixed_k, is_clinical
from aps_common.sleep_metrics import detection_delays, sleep_metrics, unguarded_band_exits
from aps_controller.clinical_decision import ClinicalController
from aps_controller.clinical_model import PatientDesign
from aps_offline.invariant import max_rci
from aps_offline.safe_time import safe_time

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = sorted((ROOT / "designs").glob("*.yaml"))


def test_policy_names() -> None:
    assert FIXED_POLICIES[0] == "fixed-2" and FIXED_POLICIES[-1] == "fixed-12"
    assert [fixed_k(p) for p in FIXED_POLICIES] == list(range(2, 13))
    assert fixed_k("periodic") == 1 and canonical("fixed-1") == "periodic"
    assert fixed_k("self-triggered") is None
    for bad in ("fixed-0", "fixed-13", "fixed-x", "bb", "schedule"):
        assert not is_clinical(bad)
    with pytest.raises(ValueError, match="K must be"):
        fixed_k("fixed-13")


@pytest.mark.parametrize("k", [2, 6, 12])
def test_fixed_k_is_a_timer_inside_and_outside_cinf(k: int) -> None:
    des = PatientDesign.load(DESIGNS[0])
    s = des.system()
    C = max_rci(s).set.minimal()
    alpha = safe_time(s, C, j_max=6).alpha
    ctrl = ClinicalController(des, C, alpha, f"fixed-{k}")
    rng = np.random.default_rng(4)
    Cv = C.vertices()
    V = s.U.vertices()
    seen_outside = False
    for step in range(40):
        z = rng.dirichlet(np.ones(len(Cv))) @ Cv if step % 2 else rng.uniform(-200, 200, 2)
        d = ctrl.decide(step, z, rng.normal(0, 30, ctrl.Ap.shape[0]))
        seen_outside |= not d.inside_invariant
        assert d.horizon == k and d.next_transmission_step == step + k
        # The plan covers the sleep and the robust horizon, and stays in U.
        assert len(d.inputs) == max(k, alpha)
        assert d.inputs.min() >= V.min() - 1e-9 and d.inputs.max() <= V.max() + 1e-9
    assert seen_outside
    # The self-triggered policy, by contrast, asks for the next sample outside C∞.
    st = ClinicalController(des, C, alpha, "self-triggered")
    assert st.decide(0, np.array([0.0, 500.0]), np.zeros(ctrl.Ap.shape[0])).horizon == 1


def test_detection_delay_and_band_exits_by_hand() -> None:
    n = 40
    bg = np.full(n, 120.0)
    cgm = np.full(n, 125.0)
    bg[10:20] = 60.0            # a low excursion of steps 10..19
    cgm[13:22] = 65.0           # the CGM sees it from step 13 on
    bg[30:33] = 65.0            # a short one the CGM never sees
    tx = list(range(0, n, 6))   # 0, 6, 12, 18, 24, 30, 36
    delays, undetected = detection_delays(bg, cgm, tx)
    # The first transmission carrying a CGM < 70 from step 10 on is the one at 18.
    assert delays == [5.0 * (18 - 10)] and undetected == 1
    # Periodic: detected at 13.
    assert detection_delays(bg, cgm, range(n))[0] == [15.0]
    # A low sample transmitted before the excursion started does not count as its detection.
    cgm2 = cgm.copy()
    cgm2[5] = 60.0
    assert detection_delays(bg, cgm2, [5, 18])[0] == [40.0]
    # Band exits: 13 steps below 70; unguarded = those with no transmission at t or t + 1.
    out = [t for t in range(n) if bg[t] < 70]
    expect = sum(1 for t in out if t not in tx and t + 1 not in tx)
    assert unguarded_band_exits(bg, tx) == expect == 13 - 5  # 11, 12, 17, 18, 30 are seen
    assert unguarded_band_exits(bg, range(n)) == 0
    m = sleep_metrics(bg, cgm, tx)
    assert m["detection_delay_median_min"] == m["detection_delay_max_min"] == 40.0
    assert m["low_excursions"] == 2 and m["undetected_lows"] == 1
    assert m["cgm_below_70_pct"] == pytest.approx(100 * 9 / n)
    assert sleep_metrics(np.full(5, 100.0), np.full(5, 100.0), [0])[
        "detection_delay_median_min"] is None


def test_study_fixed_k_rows(tmp_path: Path) -> None:
    """``aps-study --policies periodic,fixed-6`` on one patient-day: fixed-6's transmissions
    are the timer's steps and the meal wakes, nothing else; every row has the new keys."""
    from aps_study.clinical import main

    out = tmp_path / "s"
    rc = main(["--patients", "adult#001", "--days", "1", "--policies",
               "periodic,self-triggered,fixed-6", "--out", str(out), "--quiet",
               "--no-figures", "--traces"])
    assert rc == 0
    doc = json.loads((out / "study.json").read_text())
    rows = {r["policy"]: r for r in doc["rows"]}
    keys = ("patient", "policy", "transmissions", "tir_70_180_pct", "below_70_pct",
            "below_54_pct", "insulin_u_per_day", "detection_delay_median_min",
            "detection_delay_max_min", "unguarded_band_exits", "guard_wakes",
            "cgm_below_70_pct", "cgm_below_54_pct")
    for r in rows.values():
        assert set(keys) <= set(r)
    t = json.loads((out / "traces" / "adult001_fixed-6.json").read_text())
    tx = t["transmissions"]
    meals = sorted({s for s, _ in t["announced"]})
    # Walk the timer: from each transmission the next is 6 steps on unless a meal wakes first.
    expect, nxt = [], 0
    for step in range(288):
        if step >= nxt or step in meals:
            expect.append(step)
            nxt = step + 6
    assert tx == expect
    assert rows["fixed-6"]["transmissions"] == len(tx)
    assert rows["periodic"]["unguarded_band_exits"] == 0
    bg = np.array(t["bg"])
    assert rows["fixed-6"]["unguarded_band_exits"] == unguarded_band_exits(bg, tx)


def test_study_rejects_unknown_fixed_k() -> None:
    r = subprocess.run([sys.executable, "-m", "aps_study.clinical", "--policies",
                        "periodic,fixed-13"], capture_output=True, text=True, check=False)
    assert r.returncode == 2
    assert "fixed-13" in r.stderr and "Traceback" not in r.stderr


# ----- the CGM-side guard -----------------------------------------------------------------

def test_guard_tube_wakes_once_per_exit() -> None:
    from aps_cgm.guard import GuardTube

    g = GuardTube()
    g.set(10, [(80.0, 200.0), (90.0, 190.0), (float("nan"), float("nan"))])
    assert not g.leaves(9, 300.0)           # before the tube: not its business
    assert not g.leaves(10, 80.0)           # on the bound is inside
    assert g.leaves(11, 189.0) is False and g.wakes == 0
    assert not g.leaves(12, 500.0)          # an empty interval never wakes
    g.set(20, [(100.0, 150.0), (100.0, 150.0)])
    assert g.leaves(20, 99.9) and g.wakes == 1
    assert not g.leaves(21, 10.0)           # the tube is spent after a wake


def test_request_tube_is_checked_before_it_is_taken() -> None:
    from aps_cgm.guard import tube_of_request

    nan = float("nan")
    got = tube_of_request(10, 13, [80.0, nan], [200.0, nan])
    assert got[0] == (80.0, 200.0) and all(np.isnan(got[1]))
    assert tube_of_request(10, 11, [], []) == []            # a one-step sleep: no tube
    for lower, upper, needle in [([80.0], [200.0, 190.0], "1 lower and 2 upper"),
                                 ([80.0] * 3, [200.0] * 3, "3 steps for a sleep of 2"),
                                 ([120.0], [110.0], "[120.0, 110.0] of step 11"),
                                 ([nan], [110.0], "of step 11")]:
        reason = tube_of_request(10, 13, lower, upper)
        assert reason.code == "malformed" and needle in str(reason)


def test_cgm_transmits_at_the_sample_that_leaves_the_tube() -> None:
    """The CGM node's guard (aps_cgm.guard with aps_cgm.sensor, no ROS): asleep, a sample in
    its interval changes nothing, one outside it transmits at that step (counted once); a
    sample the CGM transmits anyway (the requested step, a meal wake, a retry) is not a
    wake; a transmission ends the tube."""
    from aps_cgm.guard import GuardTube, wake_if_outside
    from aps_cgm.sensor import CgmLogic

    logic, guard = CgmLogic(max_sleep=6), GuardTube()

    def sample(t: int, g: float):
        left = wake_if_outside(guard, logic, t, g)
        tx = logic.on_sample(t, g)
        if tx is not None:
            guard.clear()
        return left, tx

    _, tx = sample(0, 120.0)
    assert logic.on_request(tx.sequence, 6) is None
    guard.set(1, [(100.0, 150.0)] * 5)
    assert sample(1, 149.0) == (None, None) and sample(2, 100.0) == (None, None)
    left, tx = sample(3, 151.0)
    assert left == (100.0, 150.0) and tx is not None and tx.step == 3 and not tx.retry
    assert guard.wakes == 1 and guard.tube == {}
    assert [s.step for s in tx.samples] == [1, 2, 3]        # the sleep's samples, backfilled
    # No acknowledgment yet: the retry at 4 is no wake, whatever the old tube said.
    guard.set(4, [(100.0, 150.0)])
    left, tx = sample(4, 300.0)
    assert left is None and tx.retry and guard.wakes == 1
    assert logic.on_request(tx.sequence, 7) is None
    guard.set(5, [(100.0, 150.0), (100.0, 150.0)])
    assert logic.wake(6)                                    # a meal announced for step 6
    assert sample(5, 120.0) == (None, None)
    left, tx = sample(6, 300.0)                             # due anyway: not the guard's
    assert left is None and tx is not None and guard.wakes == 1
    assert logic.on_request(tx.sequence, 9) is None
    guard.set(7, [(100.0, 150.0), (100.0, 150.0)])
    left, tx = sample(7, 99.0)                              # below the tube wakes too
    assert left == (100.0, 150.0) and tx.step == 7 and guard.wakes == 2
    restored = GuardTube()
    guard.set(8, [(1.0, 2.0)])
    restored.restore(json.loads(json.dumps(guard.snapshot())))
    assert restored.tube == guard.tube and restored.wakes == 2


def _guarded(policy: str = "self-triggered+guard", f: Path | None = None):
    from aps_common.pump_model import PumpModel
    from aps_controller.clinical_loop import ClinicalLoop

    des = PatientDesign.load(f or DESIGNS[0])
    s = des.system()
    C = max_rci(s).set.minimal()
    alpha = safe_time(s, C, j_max=6).alpha
    return des, s, C, ClinicalLoop(des, C, alpha, policy, 140.0,
                                   pump=PumpModel.named(des.pump))


def test_cgm_interval_is_cinf_on_the_cgm_within_the_shrunk_band() -> None:
    des, _, C, loop = _guarded()
    ctrl = loop.ctrl
    v = ctrl.cfg.guard_sensor_mg_dl
    Cv = C.vertices()
    rng = np.random.default_rng(7)
    ys = np.linspace(20.0, 400.0, 3801)
    for e in np.concatenate([rng.uniform(Cv[:, 0].min() - 20, Cv[:, 0].max() + 20, 30),
                             Cv[:, 0]]):
        lo, hi = ctrl.cgm_interval(float(e))
        inside = np.array([C.contains_point(np.array([e, y - des.gb - e]), 1e-9)
                           and 70 + v <= y <= 250 - v for y in ys])
        if np.isnan(lo):
            assert not inside.any()
        else:  # the interval is the set of grid points that pass, to the grid's 0.1 mg/dL
            assert inside.any()
            assert ys[inside].min() == pytest.approx(lo, abs=0.11)
            assert ys[inside].max() == pytest.approx(hi, abs=0.11)


def test_reach_horizon_by_enumerating_the_disturbance() -> None:
    import itertools

    _, s, C, loop = _guarded()
    ctrl = loop.ctrl
    W = s.W.vertices()[:, 0]
    rng = np.random.default_rng(8)
    n_pos = 0
    for _ in range(25):
        z = rng.uniform([-60, -120], [60, 160])
        u = rng.uniform(s.U.vertices().min(), s.U.vertices().max(), 4)
        j = ctrl.reach_horizon(z, u, 4)
        n_pos += j > 0

        def all_in(k: int, z: np.ndarray = z, u: np.ndarray = u) -> bool:
            """z_1..z_k in C∞ for every vertex sequence of W."""
            for ws in itertools.product(W, repeat=k):
                x = z.copy()
                for i in range(k):
                    x = s.A @ x + s.B[:, 0] * u[i] + s.E[:, 0] * ws[i]
                    if not C.contains_point(x, 1e-7):
                        return False
            return True
        want = max([k for k in range(1, 5) if all(all_in(m) for m in range(1, k + 1))],
                   default=0)
        assert j == want
    assert n_pos >= 5


def test_samples_inside_the_tube_keep_the_robust_state_in_cinf() -> None:
    """The guard's promise: while every sample of the sleep lies in its interval, the robust
    state stays in C∞ (and the CGM inside the shrunk band); checked by feeding the loop
    samples drawn inside the tube, the pump delivering the plan."""
    des, _, C, loop = _guarded("adaptive+guard")
    rng = np.random.default_rng(9)
    pump = loop.pump
    basal = des.basal_u_per_h / 60.0
    t, checked = 0, 0
    cgm = 140.0
    while t < 200:
        p = loop.decide(t, cgm)
        h = p.next_transmission_step - t
        assert len(p.tube) == h - 1
        for k in range(h):
            rate = pump.basal(basal + (p.inputs[k] if k < len(p.inputs) else 0.0) / 60.0)
            if k < h - 1 and not np.isnan(p.tube[k][0]):
                cgm = float(rng.uniform(*p.tube[k]))
                loop.advance(rate, 0.0, cgm)
                assert C.contains_point(loop.z, 1e-7)
                checked += 1
            else:
                cgm = float(rng.uniform(60, 260))  # the next transmission: anything
                loop.advance(rate, 0.0, cgm)
        t += h
    assert checked > 50


def test_study_guard_wakes_are_samples_outside_the_tube(tmp_path: Path) -> None:
    """In a guarded study run the CGM transmits off-plan exactly at the samples that left the
    tube the CGM held; BG outside the band is then seen within one step unless the sensor
    error exceeded the guard's bound."""
    from aps_controller.clinical_decision import ClinicalSettings
    from aps_study.clinical import main

    out = tmp_path / "g"
    assert main(["--patients", "adolescent#002", "--days", "1", "--policies",
                 "self-triggered+guard", "--out", str(out), "--quiet", "--no-figures",
                 "--traces"]) == 0
    row = json.loads((out / "study.json").read_text())["rows"][0]
    t = json.loads((out / "traces" / "adolescent002_self-triggered+guard.json").read_text())
    cgm, bg = np.array(t["cgm"]), np.array(t["bg"])
    tube = {k: (lo, hi) for k, lo, hi in t["tube"]}
    woken = t["guard_wake_steps"]
    assert row["guard_wakes"] == len(woken) > 0
    assert set(woken) <= set(t["transmissions"])
    for k in woken:
        lo, hi = tube[k]
        assert not lo <= cgm[k] <= hi
    v = ClinicalSettings().guard_sensor_mg_dl
    seen = set(t["transmissions"])
    for k in range(len(bg) - 1):
        if (bg[k] < 70 or bg[k] > 250) and k not in seen and k + 1 not in seen:
            assert abs(cgm[k] - bg[k]) > v or k not in tube  # only past the sensor bound
