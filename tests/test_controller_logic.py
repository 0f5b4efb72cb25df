"""Plain-Python tests of the paper's controller (no ROS): the decision of every policy,
inside and outside C∞, and the check of a transmission's samples.

Expected values are computed independently of the code under test (:mod:`paper_model`: the model
read straight from ``offline/configs/paper.yaml``, trajectories simulated with numpy).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from aps_controller.decision import Controller
from aps_controller.observer import check_samples, implausible
from aps_offline.safe_time import tau
from aps_offline.schedule import ScheduleError
from aps_pump.buffer import ScheduleData
from paper_model import (
    ALPHA,
    DESIGN,
    INSIDE,
    OUTSIDE,
    POLICY_HORIZON,
    PUMP_ACCEPT,
    SYSTEM,
    W_HI,
    W_LO,
    W_VERTICES,
    A,
    B,
    E,
    M,
    P,
    assert_robust,
    c_violation,
    in_C,
    in_U,
    rollout,
)


def test_independent_data_matches_design():
    """Sanity check of the independent data used by the other tests."""
    np.testing.assert_array_equal(A, SYSTEM.A)
    np.testing.assert_array_equal(B, SYSTEM.B)
    np.testing.assert_array_equal(E, SYSTEM.E)
    assert ALPHA >= 2  # the loss-tolerant policy needs α >= 2
    assert all(in_C(x) for x in INSIDE)
    assert not any(in_C(x) for x in OUTSIDE)


# ----- Controller.decide -----------------------------------------------------------------

@pytest.mark.parametrize("policy", sorted(POLICY_HORIZON))
def test_decide_fixed_horizon_policies(policy):
    ctrl = Controller(SYSTEM, DESIGN.C, ALPHA, policy)
    rng = np.random.default_rng(1)
    for i, x in enumerate(INSIDE):
        t = 7 * i + 3
        d = ctrl.decide(t, x)
        j = POLICY_HORIZON[policy](x)
        assert d.step == t
        assert d.inside_invariant
        assert d.horizon == j
        assert d.next_transmission_step == t + j
        assert d.status in ("optimal", "fallback-lp")
        # At least α inputs are buffered whatever the horizon (one lost transmission).
        assert d.inputs.shape == (max(j, ALPHA), M)
        assert_robust(x, np.asarray(d.inputs), len(d.inputs), rng)
        # Everything the controller emits must pass the pump's checks.
        assert PUMP_ACCEPT.check(ScheduleData(t, t, M, tuple(d.inputs.ravel()), t + j, 1,
                                              policy)) is None


def test_decide_adaptive_horizon_is_tau():
    j_max = ALPHA + 3
    ctrl = Controller(SYSTEM, DESIGN.C, ALPHA, "adaptive", adaptive_max=j_max)
    rng = np.random.default_rng(2)
    for i, x in enumerate(INSIDE):
        j_tau, _ = tau(SYSTEM, DESIGN.C, x, j_max=j_max)
        d = ctrl.decide(i, x)
        assert d.inside_invariant
        assert d.horizon == j_tau
        # X_α = C∞, so every state of C∞ is safe for at least α steps.
        assert ALPHA <= d.horizon <= j_max
        assert d.next_transmission_step == i + d.horizon
        assert_robust(x, np.asarray(d.inputs), d.horizon, rng, n_random=10)


def expected_schedule(prefix: list[int], horizon: int) -> list[int]:
    """The prefix, then its gaps repeated in order, below ``horizon``."""
    gaps = [b - a for a, b in itertools.pairwise(prefix)]
    out = list(prefix)
    for g in itertools.cycle(gaps):
        if out[-1] + g >= horizon:
            break
        out.append(out[-1] + g)
    return out


def test_decide_schedule_follows_extended_schedule():
    prefix = [0, 2, 4, 7, 10]
    expected = expected_schedule(prefix, 80)
    assert expected[:10] == [0, 2, 4, 7, 10, 12, 14, 17, 20, 22]
    ctrl = Controller(SYSTEM, DESIGN.C, ALPHA, "schedule", schedule=prefix)
    rng = np.random.default_rng(3)
    for start in range(4):
        x = INSIDE[start]
        t, visited = 0, [0]
        while t < 60:
            d = ctrl.decide(t, x)
            nxt = expected[expected.index(t) + 1]
            assert d.inside_invariant
            assert d.next_transmission_step == nxt
            assert d.horizon == nxt - t
            assert_robust(x, np.asarray(d.inputs), d.horizon, rng, n_random=5)
            # Closed loop with a random disturbance until the next transmission.
            x = rollout(x, d.inputs, rng.uniform(W_LO, W_HI, size=(d.horizon, P)))[-1]
            assert in_C(x)
            t = nxt
            visited.append(t)
        assert visited == [s for s in expected if s <= t]


def test_decide_schedule_off_schedule_step_goes_to_next_entry():
    """A retry one step after a scheduled transmission keeps to the schedule."""
    ctrl = Controller(SYSTEM, DESIGN.C, ALPHA, "schedule", schedule=[0, 2, 4, 7, 10])
    x = INSIDE[0]
    for t, nxt in [(1, 2), (3, 4), (5, 7), (8, 10), (11, 12), (15, 17)]:
        d = ctrl.decide(t, x)
        assert d.next_transmission_step == nxt
        assert d.horizon == nxt - t


@pytest.mark.parametrize("schedule", [[0, 2, 6, 8], [0, 4], [0, 1, 2, 3, 7]])
def test_schedule_with_gap_of_4_is_rejected(schedule):
    with pytest.raises(ScheduleError, match="gap of 4"):
        Controller(SYSTEM, DESIGN.C, ALPHA, "schedule", schedule=schedule)


@pytest.mark.parametrize("schedule", [None, [], [1, 2, 3], [0, 2, 2]])
def test_schedule_policy_needs_a_valid_schedule(schedule):
    with pytest.raises(ScheduleError):
        Controller(SYSTEM, DESIGN.C, ALPHA, "schedule", schedule=schedule)


def test_controller_rejects_bad_arguments():
    with pytest.raises(ValueError, match="unknown policy"):
        Controller(SYSTEM, DESIGN.C, ALPHA, "sometimes")
    with pytest.raises(ValueError):
        Controller(SYSTEM, DESIGN.C, 0, "periodic")
    with pytest.raises(ValueError, match="loss-tolerant"):
        Controller(SYSTEM, DESIGN.C, 1, "loss-tolerant")


@pytest.mark.parametrize("policy", ["periodic", "self-triggered", "loss-tolerant", "adaptive"])
def test_decide_outside_invariant(policy):
    ctrl = Controller(SYSTEM, DESIGN.C, ALPHA, policy)
    for i, x in enumerate(OUTSIDE):
        d = ctrl.decide(100 + i, x)
        assert not d.inside_invariant
        assert d.horizon == 1
        assert d.next_transmission_step == 100 + i + 1
        assert d.status == "outside"
        assert d.inputs.shape == (ALPHA, M)  # a recovery plan over α steps
        assert in_U(d.inputs), d.inputs


def test_decide_outside_invariant_schedule_policy():
    ctrl = Controller(SYSTEM, DESIGN.C, ALPHA, "schedule", schedule=[0, 2, 4, 7, 10])
    for x in OUTSIDE[:4]:
        d = ctrl.decide(2, x)
        assert (d.inside_invariant, d.horizon, d.next_transmission_step) == (False, 1, 3)
        assert in_U(d.inputs)


def test_loss_tolerant_survives_one_lost_transmission():
    """The point of α-1: the transmission at t+α-1 is lost, the CGM retries at t+α. The pump
    delivers what it holds (basal when the buffer is empty); x_1..x_α must stay in C∞."""
    ctrl = Controller(SYSTEM, DESIGN.C, ALPHA, "loss-tolerant")
    for x in INSIDE:
        d = ctrl.decide(0, x)
        for ws in itertools.product(W_VERTICES, repeat=ALPHA):
            for t, xt in enumerate(rollout(x, d.inputs, ws), start=1):
                assert in_C(xt), f"x_{t} leaves C∞ by {c_violation(xt):.3g} from x0 = {x}"


# ----- check_samples (a transmission's glucose samples) --------------------------------------

@pytest.mark.parametrize("samples, step", [
    ([], 0),
    ([(0, np.nan)], 0),
    ([(0, np.inf)], 0),
    ([(0, -np.inf)], 0),
    ([(1, 110.0), (0, 110.0)], 1),  # out of order
    ([(1, 110.0), (1, 110.0)], 1),  # repeated step
    ([(0, 110.0)], 1),              # does not end at the transmission's step
    ([(0, 110.0), (1, 110.0)], 0),
])
def test_check_samples_rejects(samples, step):
    reason = check_samples(samples, step)
    assert isinstance(reason, str) and reason


@pytest.mark.parametrize("samples, step", [
    ([(0, 110.0)], 0), ([(3, 0.0)], 3), ([(5, 1000.0)], 5),
    ([(1, 80.5), (2, 90.0), (3, 140.0)], 3), ([(0, 110.0), (7, 95.0)], 7),
])
def test_check_samples_accepts(samples, step):
    assert check_samples(samples, step) is None


def test_implausible_samples_are_named_by_step():
    assert implausible([(0, -0.001), (1, 0.0), (2, 1000.0), (3, 1000.001), (4, 110.0)]) == [0, 3]
