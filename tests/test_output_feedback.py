"""Output feedback without ROS: the controller-side estimators and the observer that feeds
them glucose samples and delivered inputs.

Reference trajectories come from :class:`aps_plant.plant.Plant` (the plant's own arithmetic)
or from numpy written here; nothing is compared with values produced by the code under test.
"""

from __future__ import annotations

import numpy as np
import pytest
from aps_controller.estimator import StateEstimator
from aps_controller.observer import Observer
from aps_offline.design import load_design
from aps_offline.system import glucose_deviation as deviation
from aps_plant.plant import Plant
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

DESIGN = load_design(ROOT / "offline/configs/paper.yaml")
SYSTEM = DESIGN.system
A, B, C, E = SYSTEM.A, SYSTEM.B, SYSTEM.C, SYSTEM.E


def plant_run(steps: int, seed: int, x0=None, v_max: float = 0.0):
    """A linear plant driven by random inputs in U and meals in W."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.0, 10.0, (steps, 1))
    plant = Plant(SYSTEM, w, x0, v_max, seed)
    xs, gs, us = [plant.x.copy()], [plant.cgm()], []
    for _ in range(steps):
        u = np.array([rng.uniform(-1.0, 3.0)])
        plant.advance(u)
        xs.append(plant.x.copy())
        gs.append(plant.cgm())
        us.append(u)
    return np.array(xs), gs, us


# ----- exact estimator (noise-free CGM, the paper's model) -----------------------------------

@settings(max_examples=20, deadline=None, derandomize=True)
@given(st.integers(0, 2**31 - 1))
def test_exact_estimator_is_the_plant_bit_for_bit(seed):
    xs, gs, us = plant_run(288, seed)
    est = StateEstimator(SYSTEM, "exact")
    assert np.array_equal(est.update(deviation(gs[0])), xs[0])  # at rest: x0 = 0
    for t in range(1, 289):
        assert np.array_equal(est.update(deviation(gs[t]), us[t - 1]), xs[t]), t


def test_exact_estimator_needs_the_exact_data():
    """Why the estimator must see exactly what the plant computed: the error dynamics on
    (x1, x2) have |λ| = 1.68, so one ulp on one sample grows by orders of magnitude."""
    lam = np.abs(np.linalg.eigvals(np.array([[2.91, -2.822625], [1.0, 0.0]])))
    assert lam == pytest.approx([np.sqrt(2.822625)] * 2, rel=1e-12)  # 1.68
    xs, gs, us = plant_run(80, 5)
    est = StateEstimator(SYSTEM, "exact")
    est.update(deviation(gs[0]))
    for t in range(1, 81):
        y = deviation(gs[t]) + (np.spacing(110.0) if t == 10 else 0.0)
        err = np.max(np.abs(est.update(y, us[t - 1]) - xs[t]))
    assert err > 1e6 * np.spacing(110.0)


def test_exact_estimator_initial_condition():
    x0 = np.array([5.0, 3.0, 1.0])  # not at rest
    xs, gs, us = plant_run(30, 7, x0=x0)
    flat = StateEstimator(SYSTEM, "exact")
    given_x0 = StateEstimator(SYSTEM, "exact", x0=x0)
    assert np.array_equal(flat.update(deviation(gs[0])), [1.0, 1.0, 1.0])  # flat history
    assert np.array_equal(given_x0.update(deviation(gs[0])), x0)
    for t in range(1, 31):
        flat.update(deviation(gs[t]), us[t - 1])
        assert np.array_equal(given_x0.update(deviation(gs[t]), us[t - 1]), xs[t])
    assert np.max(np.abs(flat.x - xs[30])) > 1.0  # a wrong x0 is never forgotten


def test_exact_estimator_refuses_other_output_maps():
    from dataclasses import replace

    with pytest.raises(ValueError, match="C = e_i"):
        StateEstimator(replace(SYSTEM, C=np.array([[0.0, 1.0, 1.0]])), "exact")
    with pytest.raises(ValueError, match="unknown estimator"):
        StateEstimator(SYSTEM, "magic")


# ----- Kalman and deadbeat ---------------------------------------------------------------------

def _free_run(steps: int, seed: int):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-20, 20, 3)
    xs, ys, us = [x.copy()], [float(x[2])], []
    for _ in range(steps):
        u = rng.uniform(-1, 1)
        x = A @ x + B[:, 0] * u
        xs.append(x.copy())
        ys.append(float(x[2]))
        us.append(np.array([u]))
    return np.array(xs), ys, us


def test_deadbeat_is_exact_without_disturbance():
    xs, ys, us = _free_run(20, seed=1)
    est = StateEstimator(SYSTEM, "deadbeat")
    est.update(ys[0])
    for t in range(1, 21):
        xh = est.update(ys[t], us[t - 1])
        if t >= 2:  # three samples determine the state
            np.testing.assert_allclose(xh, xs[t], atol=1e-7)


def test_kalman_converges_and_tracks():
    xs, ys, us = _free_run(150, seed=2)
    est = StateEstimator(SYSTEM, "kalman")
    est.update(ys[0])
    err = [np.max(np.abs(est.update(ys[t], us[t - 1]) - xs[t])) for t in range(1, 151)]
    assert err[-1] < 1e-3 * max(1.0, err[0])
    assert np.allclose(StateEstimator(SYSTEM, "kalman").update(42.0), [42.0, 42.0, 42.0])


# ----- the observer: backfill, lost reports, gaps ---------------------------------------------

def test_observer_backfill_duplicates_and_conflicts():
    xs, gs, us = plant_run(12, 3)
    obs = Observer(SYSTEM, StateEstimator(SYSTEM, "exact"))
    for t in range(12):
        obs.add_delivery(t, us[t])
    assert obs.add_samples([(0, gs[0])]) is None
    assert np.array_equal(obs.estimate(0), xs[0])
    # A retry repeats samples already received (backfill): ignored, not refused.
    assert obs.add_samples([(0, gs[0]), (1, gs[1]), (2, gs[2])]) is None
    assert obs.add_samples([(1, gs[1]), (2, gs[2]), (3, gs[3])]) is None
    assert obs.duplicates == 3
    assert np.array_equal(obs.estimate(3), xs[3])
    # A resent sample whose value changed is refused, and nothing of it is merged.
    assert "conflicts" in obs.add_samples([(3, gs[3] + 1.0), (4, gs[4])])
    assert 4 not in obs.samples
    with pytest.raises(ValueError):
        obs.estimate(2)  # the estimate never goes back


def test_observer_lost_reports_use_the_plan_and_a_dead_pump_basal():
    xs, gs, us = plant_run(10, 4)
    obs = Observer(SYSTEM, StateEstimator(SYSTEM, "exact"))
    obs.add_samples([(k, gs[k]) for k in range(10)])
    obs.add_plan(0, np.array(us[:6]))       # the plan the pump was given
    for t in (0, 2, 3):
        obs.add_delivery(t, us[t])
    # Steps 1, 4, 5: reports lost, the pump followed the plan: still exact, but counted.
    assert np.array_equal(obs.estimate(7 - 1), xs[6])
    assert obs.estimator.assumed_inputs == 3
    # Step 6: the pump was down (published nothing); the plant got basal, u = 0.
    obs.mark_not_delivered(6)
    obs.add_plan(6, np.array([[50.0]]))      # a plan that never reached a running pump
    u, assumed = obs.input_at(6)
    assert assumed and u[0] == 0.0


def test_observer_gap_predicts_and_counts():
    xs, gs, us = plant_run(6, 8)
    obs = Observer(SYSTEM, StateEstimator(SYSTEM, "exact"), record=True)
    for t in range(6):
        obs.add_delivery(t, us[t])
    obs.add_samples([(0, gs[0]), (1, gs[1]), (3, gs[3])])  # step 2 never arrived
    obs.estimate(3)
    assert obs.estimator.missing_samples == 1 and sorted(obs.history) == [0, 1, 2, 3]
    # x3 is measured again at step 3; x1, x2 carry the error of the unmeasured meal.
    assert obs.history[3][2] == xs[3][2]


def test_observer_snapshot_restores_exactly():
    xs, gs, us = plant_run(20, 9)
    a = Observer(SYSTEM, StateEstimator(SYSTEM, "exact"))
    for t in range(20):
        a.add_delivery(t, us[t])
    a.add_samples([(k, gs[k]) for k in range(8)])
    a.estimate(7)
    b = Observer(SYSTEM, StateEstimator(SYSTEM, "exact"))
    import json

    b.restore(json.loads(json.dumps(a.snapshot())))  # through JSON, as the state file
    for obs in (a, b):
        obs.add_samples([(k, gs[k]) for k in range(8, 20)])
    assert np.array_equal(a.estimate(19), b.estimate(19))
    assert np.array_equal(b.estimate(19), xs[19])


# ----- a bounded CGM error: α(v_max) ------------------------------------------------------------

def test_alpha_without_sensor_error_is_the_papers():
    from aps_offline.output_feedback import safe_time_with_error

    r = safe_time_with_error(SYSTEM, DESIGN.C, 0.0)
    assert r.estimator == "exact" and r.alpha == DESIGN.alpha == 3
    assert np.all(r.error_box == 0)


@pytest.mark.parametrize("v_max", [1.0, 2.0])
def test_alpha_is_zero_with_any_sensor_error_and_why(v_max):
    """α(v) = 0 for v > 0 on the paper's model. Not an artefact of a loose error bound: the
    Kalman observer's actual error, driven by meals and noise at the bounds, exceeds the
    extent of C∞ in x1 (simulated here from the error recursion, with numpy)."""
    from aps_offline.output_feedback import kalman_gain, safe_time_with_error

    r = safe_time_with_error(SYSTEM, DESIGN.C, v_max)
    assert r.alpha == 0 and r.estimator == "kalman" and r.spectral_radius < 1
    L = kalman_gain(SYSTEM, v_max)
    IL = np.eye(3) - L @ C
    F, Gw, Gv = IL @ A, IL @ E, -L
    e, worst = np.zeros(3), 0.0
    rng = np.random.default_rng(0)
    for k in range(3000):  # long meals and long fasts, noise at its bounds
        w = 5.0 if (k // 40) % 2 else -5.0  # w - w̄ with W = [0, 10], w̄ = 5
        v = v_max * rng.choice([-1.0, 1.0])
        e = F @ e + Gw[:, 0] * w + Gv[:, 0] * v
        worst = max(worst, abs(e[0]))
    extent = np.max(np.abs(DESIGN.C.vertices()[:, 0]))
    assert worst > extent
    assert worst <= r.error_box[0] * (1 + 1e-9)  # and the bound holds


def test_untightened_controller_leaves_cinf_with_a_noisy_cgm():
    """With |v| <= 2 mg/dL (seed 0) the exact estimator, which assumes a noise-free CGM,
    diverges (|λ| = 1.68) and the true state leaves C∞; without noise it never does."""
    from aps_bringup.loop import simulate
    from aps_plant.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios/paper_day.yaml")
    for v_max, leaves in ((0.0, False), (2.0, True)):
        tr = simulate(DESIGN, sc, "self-triggered", 288, seed=0, sensor_error_mg_dl=v_max)
        out = [t for t, x in enumerate(tr["state"])
               if not DESIGN.C.contains_point(np.asarray(x), 1e-6)]
        assert bool(out) == leaves, (v_max, out[:5])


# ----- properties: lost transmissions, retries, duplicates, disorder ---------------------------

@st.composite
def link_plans(draw):
    """Per step: is the transmission lost, is the acknowledgment lost, is an older
    transmission delivered again (a duplicate or out-of-order arrival)."""
    n = draw(st.integers(5, 40))
    return [(draw(st.booleans()) and draw(st.booleans()),
             draw(st.booleans()) and draw(st.booleans()),
             draw(st.booleans()) and draw(st.booleans())) for _ in range(n)]


@settings(max_examples=60, deadline=None, derandomize=True)
@given(link_plans(), st.integers(0, 2**16))
def test_backfill_survives_any_loss_and_the_estimate_stays_exact(plan, seed):
    """A CGM (CgmLogic) and the controller's observer over a lossy link: transmissions and
    acknowledgments lost, old transmissions arriving again. Nothing raises; a refused
    transmission says why; whatever arrives, the estimate at each delivered transmission is
    the plant's state bit for bit (backfill leaves no gap)."""
    from aps_cgm.sensor import CgmLogic
    from aps_controller.observer import check_samples

    steps = len(plan)
    xs, gs, us = plant_run(steps, seed)
    cgm = CgmLogic()
    obs = Observer(SYSTEM, StateEstimator(SYSTEM, "exact"))
    sent = []
    for t, (lost, ack_lost, replay_old) in enumerate(plan):
        obs.add_delivery(t - 1, us[t - 1]) if t > 0 else None
        tx = cgm.on_sample(t, gs[t])
        arrivals = []
        if replay_old and sent:
            arrivals.append(sent[len(sent) // 2])  # an old one again
        if tx is not None:
            sent.append(tx)
            if not lost:
                arrivals.append(tx)
        for a in arrivals:
            samples = [(s.step, s.glucose_mg_dl) for s in a.samples]
            assert check_samples(samples, a.step) is None
            reason = obs.add_samples(samples)
            assert reason is None  # resent values never differ
            if a is tx:
                assert np.array_equal(obs.estimate(t), xs[t])
                if not ack_lost:
                    assert cgm.on_request(tx.sequence, t + 2) is None
            elif a.step > obs.estimator.step:  # an old transmission not yet estimated
                obs.estimate(a.step)
