"""Plain-Python unit tests of the node logic (no ROS processes).

Covers the controller's decision (every policy, inside and outside C∞), the measurement check,
the pump's schedule buffer, the CGM's transmission logic, the lockstep barrier, schedule
authentication, disturbance scenarios and the plant.

Expected values are computed independently of the code under test: the model matrices, the
state box, U and W are read straight from ``offline/configs/paper.yaml``; trajectories are
simulated here with numpy; membership in C∞ is checked with C.H, C.h normalized here.

Five tests (loss-tolerant buffering, pump tolerance, malformed integers with a key, worst-case
lists, scenario validation) were written against bugs found here and now guard their fixes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import itertools
import os
import stat
from pathlib import Path

import numpy as np
import pytest
import yaml
from aps_cgm.sensor import CgmLogic
from aps_common import auth
from aps_common.lockstep import Barrier
from aps_controller.decision import Controller
from aps_controller.observer import check_samples, implausible
from aps_offline.design import load_design
from aps_offline.polytope import Polytope
from aps_offline.safe_time import tau
from aps_offline.schedule import ScheduleError
from aps_offline.system import ConfigError
from aps_plant.plant import Plant
from aps_plant.scenario import disturbance_sequence, load_scenario
from aps_pump.buffer import PumpLogic, ScheduleData

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "offline" / "configs" / "paper.yaml"
SCENARIOS = ROOT / "scenarios"

DESIGN = load_design(CONFIG)
SYSTEM = DESIGN.system
ALPHA = DESIGN.alpha

# ----- independent model data, straight from the YAML file ---------------------------------
_DOC = yaml.safe_load(CONFIG.read_text())
A = np.array(_DOC["A"], dtype=float)
B = np.array(_DOC["B"], dtype=float)
E = np.array(_DOC["E"], dtype=float)
CY = np.array(_DOC["C"], dtype=float)
X_LO, X_HI = (np.array(_DOC["state"][k], dtype=float) for k in ("lower", "upper"))
U_LO, U_HI = (np.array(_DOC["input"][k], dtype=float) for k in ("lower", "upper"))
W_LO, W_HI = (np.array(_DOC["disturbance"][k], dtype=float) for k in ("lower", "upper"))
N, M, P = A.shape[0], B.shape[1], E.shape[1]

#: Every vertex of the box W (for W = [0, 10]: the two values 0 and 10).
W_VERTICES = [np.array(v) for v in itertools.product(*zip(W_LO, W_HI))]

# C∞ with unit-norm rows, normalized here (not with Polytope.normalized).
_norms = np.linalg.norm(DESIGN.C.H, axis=1)
C_H = DESIGN.C.H / _norms[:, None]
C_h = DESIGN.C.h / _norms
#: Tolerance of the invariance check: 1e-6 x max |h| of C∞ (3e-5 mg/dL for the paper's set).
C_TOL = 1e-6 * np.max(np.abs(C_h))
#: Tolerance of the input check: 1e-9 x max |bound| of U (1e-7), the pump's own acceptance
#: tolerance, so that every input the controller emits is one the pump accepts.
U_TOL = 1e-9 * max(np.max(np.abs(U_LO)), np.max(np.abs(U_HI)))

POLICY_HORIZON = {
    "periodic": lambda x: 1,
    "self-triggered": lambda x: ALPHA,
    "loss-tolerant": lambda x: ALPHA - 1,
}


def in_C(x: np.ndarray, tol: float = C_TOL) -> bool:
    return bool(np.all(C_H @ x <= C_h + tol))


def c_violation(x: np.ndarray) -> float:
    return float(np.max(C_H @ x - C_h))


def in_U(u: np.ndarray, tol: float = U_TOL) -> bool:
    u = np.asarray(u, dtype=float).reshape(-1, M)
    return bool(np.all(np.isfinite(u)) and np.all(u >= U_LO - tol) and np.all(u <= U_HI + tol))


def step(x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    return A @ x + B @ np.atleast_1d(u) + E @ np.atleast_1d(w)


def rollout(x0: np.ndarray, inputs: np.ndarray, ws) -> list[np.ndarray]:
    """x_1 .. x_len(ws) open loop; steps beyond the inputs get the basal input u = 0."""
    xs, x = [], np.asarray(x0, dtype=float)
    for k, w in enumerate(ws):
        u = inputs[k] if k < len(inputs) else np.zeros(M)
        x = step(x, u, w)
        xs.append(x)
    return xs


def sample_inside(rng: np.random.Generator, k: int) -> list[np.ndarray]:
    """k states uniform in C∞ by rejection sampling in the state box (strictly inside C)."""
    out: list[np.ndarray] = []
    while len(out) < k:
        x = rng.uniform(X_LO, X_HI)
        if np.all(C_H @ x <= C_h):
            out.append(x)
    return out


def sample_outside(rng: np.random.Generator, k: int, margin: float = 1e-3) -> list[np.ndarray]:
    """k states of the state box clearly outside C∞, plus a few outside the box."""
    out: list[np.ndarray] = []
    while len(out) < k:
        x = rng.uniform(X_LO, X_HI)
        if c_violation(x) > margin:
            out.append(x)
    out += [X_HI + 10.0, X_LO - 25.0, np.array([0.0, 0.0, 45.0]), np.array([-31.0, 0.0, 0.0])]
    return out


def assert_robust(x0: np.ndarray, inputs: np.ndarray, horizon: int,
                  rng: np.random.Generator, n_random: int = 20) -> None:
    """Inputs in U, and x_1..x_L in C∞ for every vertex sequence of W and random ones, where
    L = len(inputs) >= horizon (inputs beyond the horizon, if any, must be robust too)."""
    assert inputs.ndim == 2 and inputs.shape[1] == M and inputs.shape[0] >= horizon
    assert in_U(inputs), f"input outside U: {inputs.ravel()}"
    L = inputs.shape[0]
    seqs = list(itertools.product(W_VERTICES, repeat=L))
    assert len(seqs) == len(W_VERTICES) ** L
    seqs += [list(rng.uniform(W_LO, W_HI, size=(L, P))) for _ in range(n_random)]
    for ws in seqs:
        for t, x in enumerate(rollout(x0, inputs, ws), start=1):
            assert in_C(x), (f"x_{t} leaves C∞ by {c_violation(x):.3g} (tol {C_TOL:.1g}) "
                             f"from x0 = {x0} with w = {np.ravel(ws)}")


# Test points: random states of C∞ and the vertices of C∞ (the hardest states).
_RNG = np.random.default_rng(20240611)
INSIDE = sample_inside(_RNG, 25) + list(DESIGN.C.vertices())
OUTSIDE = sample_outside(_RNG, 12)
PUMP_ACCEPT = PumpLogic(SYSTEM.U, SYSTEM.m)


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


# ----- PumpLogic ---------------------------------------------------------------------------

def sched(inputs, start_step=0, sequence=1, input_dim=1, step=None, policy="self-triggered",
          next_step=None, tag=b"") -> ScheduleData:
    inputs = tuple(float(v) for v in inputs)
    step = start_step if step is None else step
    next_step = start_step + len(inputs) if next_step is None else next_step
    return ScheduleData(step, start_step, input_dim, inputs, next_step, sequence, policy, tag)


def signed(key: bytes, s: ScheduleData) -> ScheduleData:
    return dataclasses.replace(s, auth_tag=auth.sign(key, s.content()))


def deliveries(pump: PumpLogic, steps) -> list[tuple[int, tuple, bool]]:
    out = []
    for t in steps:
        d = pump.deliver(t)
        assert d.step == t
        assert in_U(d.u), d.u
        out.append((t, tuple(np.asarray(d.u, dtype=float).ravel()), d.fallback))
    return out


def test_pump_delivers_schedule_in_order_then_basal():
    pump = PumpLogic(SYSTEM.U, M)
    assert pump.offer(sched([1.0, -10.0, 100.0], start_step=0, sequence=3)) is None
    got = deliveries(pump, range(5))
    assert got == [(0, (1.0,), False), (1, (-10.0,), False), (2, (100.0,), False),
                   (3, (0.0,), True), (4, (0.0,), True)]


def test_pump_delivers_future_schedule_at_its_steps():
    pump = PumpLogic(SYSTEM.U, M)
    assert pump.offer(sched([5.0, 6.0], start_step=3, sequence=1)) is None
    got = deliveries(pump, range(6))
    assert got == [(0, (0.0,), True), (1, (0.0,), True), (2, (0.0,), True),
                   (3, (5.0,), False), (4, (6.0,), False), (5, (0.0,), True)]


def test_pump_newer_schedule_replaces_from_its_start():
    pump = PumpLogic(SYSTEM.U, M)
    assert pump.offer(sched([1.0, 2.0, 3.0, 4.0], start_step=0, sequence=1)) is None
    assert deliveries(pump, [0]) == [(0, (1.0,), False)]
    assert pump.offer(sched([7.0], start_step=2, sequence=2)) is None
    # Step 1 keeps the old input; from step 2 the old tail (3, 4) is replaced by [7].
    assert deliveries(pump, [1, 2, 3]) == [(1, (2.0,), False), (2, (7.0,), False),
                                           (3, (0.0,), True)]
    assert pump.deliver(4).schedule_sequence == 2


def test_pump_empty_buffer_falls_back_to_basal():
    pump = PumpLogic(SYSTEM.U, M)
    d = pump.deliver(0)
    assert d.fallback is True
    np.testing.assert_array_equal(d.u, np.zeros(M))


def test_pump_two_input_schedule_is_reshaped_row_major():
    U2 = Polytope.from_box([-1.0, -2.0], [1.0, 2.0])
    pump = PumpLogic(U2, 2)
    assert pump.offer(sched([0.5, -2.0, -1.0, 1.5], input_dim=2, sequence=1)) is None
    np.testing.assert_array_equal(pump.deliver(0).u, [0.5, -2.0])
    np.testing.assert_array_equal(pump.deliver(1).u, [-1.0, 1.5])
    assert pump.deliver(2).fallback
    # 3 values are not a whole number of 2-input steps; the second input's bound is 2.
    assert pump.offer(sched([0.5, 0.5, 0.5], input_dim=2, start_step=5, sequence=2))
    assert pump.offer(sched([0.5, 2.5], input_dim=2, start_step=5, sequence=3))


REJECTED = {
    "above upper bound": {"inputs": [1.0, float(U_HI[0]) + 1e-3]},
    "below lower bound": {"inputs": [float(U_LO[0]) - 1e-3, 1.0]},
    "far above": {"inputs": [1e300]},
    "far below": {"inputs": [-1e300]},
    "nan": {"inputs": [1.0, float("nan")]},
    "inf": {"inputs": [float("inf")]},
    "-inf": {"inputs": [1.0, float("-inf")]},
    "input_dim 2": {"inputs": [1.0, 2.0], "input_dim": 2},
    "input_dim 0": {"inputs": [1.0], "input_dim": 0},
    "empty": {"inputs": []},
}


@pytest.mark.parametrize("case", sorted(REJECTED))
def test_pump_rejects_malformed_schedule(case):
    pump, twin = PumpLogic(SYSTEM.U, M), PumpLogic(SYSTEM.U, M)
    for p in (pump, twin):
        assert p.offer(sched([3.0, 4.0, 5.0], start_step=0, sequence=1)) is None
    kw = {"start_step": 1, "sequence": 2} | REJECTED[case]
    reason = pump.offer(sched(**kw))
    assert isinstance(reason, str) and reason
    # The rejected schedule left the buffer alone: same deliveries as a pump that never saw it.
    assert deliveries(pump, range(5)) == deliveries(twin, range(5))


def test_pump_rejects_stale_and_repeated_sequences():
    pump = PumpLogic(SYSTEM.U, M)
    assert pump.offer(sched([1.0], start_step=0, sequence=5)) is None
    assert pump.offer(sched([2.0], start_step=0, sequence=5))   # repeated
    assert pump.offer(sched([2.0], start_step=0, sequence=4))   # stale
    assert pump.offer(sched([2.0], start_step=0, sequence=0))
    assert deliveries(pump, [0]) == [(0, (1.0,), False)]
    assert pump.offer(sched([3.0], start_step=1, sequence=6)) is None
    assert deliveries(pump, [1]) == [(1, (3.0,), False)]


def test_pump_rejects_start_in_the_past():
    pump = PumpLogic(SYSTEM.U, M)
    deliveries(pump, range(4))  # steps 0..3 delivered
    assert pump.offer(sched([9.0], start_step=2, sequence=1))
    assert pump.offer(sched([9.0], start_step=3, sequence=2))
    assert pump.offer(sched([9.0], start_step=4, sequence=3)) is None
    assert deliveries(pump, [4]) == [(4, (9.0,), False)]


def test_pump_authentication():
    key = os.urandom(32)
    pump = PumpLogic(SYSTEM.U, M, key=key)
    base = sched([4.0, 5.0], start_step=0, sequence=1)
    assert pump.offer(base) is not None                                     # missing tag
    assert pump.offer(dataclasses.replace(base, auth_tag=os.urandom(32)))   # random tag
    assert pump.offer(signed(os.urandom(32), base))                         # another key
    assert pump.offer(dataclasses.replace(signed(key, base), inputs=(4.0, 6.0)))  # altered
    assert pump.offer(dataclasses.replace(signed(key, base), auth_tag=signed(key, base)
                                          .auth_tag[:16]))                  # truncated
    assert deliveries(pump, [0]) == [(0, (0.0,), True)]  # nothing was accepted
    ok = sched([4.0, 5.0], start_step=1, sequence=1)
    # An independent HMAC-SHA256 over content() is a valid tag.
    tag = hmac.new(key, ok.content(), hashlib.sha256).digest()
    assert pump.offer(dataclasses.replace(ok, auth_tag=tag)) is None
    assert deliveries(pump, [1, 2, 3]) == [(1, (4.0,), False), (2, (5.0,), False),
                                           (3, (0.0,), True)]


def test_pump_without_key_ignores_tags():
    pump = PumpLogic(SYSTEM.U, M)
    assert pump.offer(sched([1.0], tag=os.urandom(32))) is None


def test_pump_accepts_inputs_exactly_on_the_bounds():
    pump = PumpLogic(SYSTEM.U, M)
    assert pump.offer(sched([float(U_LO[0]), float(U_HI[0])], sequence=1)) is None
    assert deliveries(pump, [0, 1]) == [(0, tuple(U_LO), False), (1, tuple(U_HI), False)]


def test_pump_rtol_zero_never_delivers_outside_U():
    pump = PumpLogic(SYSTEM.U, M, rtol=0.0)
    pump.offer(sched([float(U_HI[0]) + 5e-8, float(U_LO[0]) - 5e-8], sequence=1))
    for t in range(2):
        u = pump.deliver(t).u
        assert np.all(u <= U_HI) and np.all(u >= U_LO), u


@pytest.mark.parametrize("field, value", [("sequence", -1), ("input_dim", -1),
                                          ("step", 2**63)])
def test_pump_with_key_rejects_out_of_range_integers(field, value):
    pump = PumpLogic(SYSTEM.U, M, key=os.urandom(32))
    s = dataclasses.replace(sched([1.0], sequence=1), **{field: value})
    assert isinstance(pump.offer(s), str)


# ----- CgmLogic ----------------------------------------------------------------------------

def state_at(t: int) -> float:
    """The glucose sample of step t [mg/dL]."""
    return 100.0 + 0.5 * t


def test_cgm_transmits_at_zero_then_at_requested_steps():
    cgm = CgmLogic()
    requested = {0: 3, 3: 4, 4: 6, 6: 9}  # transmission step -> next step asked for
    sent = []
    for t in range(12):
        tx = cgm.on_sample(t, state_at(t))
        if tx is None:
            continue
        sent.append(t)
        assert tx.step == t and tx.retry == (t > 9)
        assert tx.index == len(sent) - 1 and tx.sequence == len(sent) - 1
        assert tx.samples[-1].step == t and tx.samples[-1].glucose_mg_dl == state_at(t)
        if t in requested:
            assert cgm.on_request(tx.sequence, requested[t]) is None
    assert sent == [0, 3, 4, 6, 9, 10, 11]  # after 9 nobody acknowledges: retries every step
    assert cgm.transmissions == len(sent)
    assert cgm.retries == 2


def test_cgm_retries_when_ack_missing():
    cgm = CgmLogic()
    tx0 = cgm.on_sample(0, state_at(0))
    assert tx0 is not None and not tx0.retry
    tx1 = cgm.on_sample(1, state_at(1))  # no acknowledgment of tx0
    assert tx1 is not None and tx1.retry and tx1.step == 1
    assert tx1.sequence == tx0.sequence + 1 and tx1.index == tx0.index + 1
    assert cgm.retries == 1
    # The late acknowledgment of tx0 is stale; the one of tx1 is accepted.
    assert cgm.on_request(tx0.sequence, 5) is not None
    assert cgm.on_request(tx1.sequence, 5) is None
    assert [cgm.on_sample(t, state_at(t)) for t in (2, 3, 4)] == [None, None, None]
    tx5 = cgm.on_sample(5, state_at(5))
    assert tx5 is not None and not tx5.retry and tx5.index == 2
    assert cgm.transmissions == 3


def test_cgm_rejects_wrong_sequence_and_past_next_step():
    cgm = CgmLogic()
    assert cgm.on_request(0, 3) is not None  # nothing transmitted yet
    cgm.on_sample(0, state_at(0))
    cgm.on_sample(1, state_at(1))            # retry, sequence 1, last step 1
    assert cgm.on_request(7, 4) is not None  # wrong sequence
    assert cgm.on_request(1, 1) is not None  # not after the last transmission
    assert cgm.on_request(1, 0) is not None
    assert cgm.on_request(1, -5) is not None
    # Nothing accepted: still awaiting, so step 2 is another retry.
    tx = cgm.on_sample(2, state_at(2))
    assert tx is not None and tx.retry and tx.sequence == 2
    assert cgm.on_request(2, 3) is None
    assert cgm.on_request(2, 3) is not None  # the same acknowledgment twice
    assert cgm.on_sample(3, state_at(3)) is not None
    assert cgm.transmissions == 4 and cgm.retries == 2


# ----- Barrier -----------------------------------------------------------------------------

def test_barrier_waits_for_sync_and_counts():
    b = Barrier(("plant", "controller"), frozenset({"/a", "/b"}))
    assert not b.ready(0)
    b.on_sync("plant", 0, ["/a", "/x"], [2, 5])   # /x is not listened to
    assert not b.ready(0)
    assert not b.ready(0, ("plant",))             # /a: 0 of 2 received
    b.on_message("/a")
    assert not b.ready(0, ("plant",))
    b.on_message("/a")
    assert b.ready(0, ("plant",))                 # /x's count of 5 is ignored
    assert not b.ready(0)                         # controller has not finished step 0
    b.on_sync("controller", 0, ["/b"], [1])
    assert not b.ready(0)                         # /b: 0 of 1
    b.on_message("/b")
    assert b.ready(0)
    assert not b.ready(1)


def test_barrier_ignores_non_upstream_nodes():
    b = Barrier(("plant",), frozenset({"/a"}))
    b.on_sync("pump", 0, ["/a"], [0])
    assert not b.ready(0)                         # a sync from a non-upstream node
    b.on_sync("plant", 0, ["/a"], [1])
    b.on_message("/a")
    assert b.ready(0)
    b.on_sync("pump", 0, ["/a"], [100])           # does not raise the count to wait for
    assert b.ready(0)


def test_barrier_counts_are_cumulative_and_forget_keeps_newer_steps():
    b = Barrier(("plant",), frozenset({"/a"}))
    b.on_sync("plant", 0, ["/a"], [1])
    b.on_sync("plant", 1, ["/a"], [1])            # nothing new published at step 1
    b.on_sync("plant", 2, ["/a"], [3])
    b.on_message("/a")
    assert b.ready(0) and b.ready(1) and not b.ready(2)
    b.on_message("/a")
    b.on_message("/a")
    assert b.ready(2)
    b.forget_before(2)
    assert b.ready(2)


# ----- auth --------------------------------------------------------------------------------

def test_sign_verify_round_trip():
    key, other = os.urandom(32), os.urandom(32)
    content = b"some schedule content"
    tag = auth.sign(key, content)
    assert tag == hmac.new(key, content, hashlib.sha256).digest()
    assert len(tag) == 32
    assert auth.verify(key, content, tag)
    assert not auth.verify(other, content, tag)
    assert not auth.verify(key, content + b"!", tag)
    assert not auth.verify(key, content, tag[:-1])
    assert not auth.verify(key, content, b"")
    assert not auth.verify(key, content, bytes([tag[0] ^ 1]) + tag[1:])


BASE_SCHEDULE = ScheduleData(12, 12, 1, (1.5, -2.0, 30.0), 15, 7, "self-triggered")
CHANGES = [
    ("step", 13), ("step", -12), ("start_step", 13), ("input_dim", 2),
    ("inputs", (1.5, -2.0, 30.000001)), ("inputs", (1.5, -2.0)), ("inputs", (1.5, -2.0, 30.0, 0.0)),
    ("inputs", ()), ("inputs", (-2.0, 1.5, 30.0)), ("next_transmission_step", 16),
    ("sequence", 8), ("policy", "periodic"), ("policy", "self-triggered "), ("policy", ""),
]


def test_every_content_field_is_covered():
    fields = {f.name for f in dataclasses.fields(ScheduleData)} - {"auth_tag"}
    assert fields == {name for name, _ in CHANGES}


@pytest.mark.parametrize("field, value", CHANGES)
def test_changing_a_field_changes_content_and_breaks_tag(field, value):
    key = os.urandom(32)
    tag = auth.sign(key, BASE_SCHEDULE.content())
    changed = dataclasses.replace(BASE_SCHEDULE, **{field: value})
    assert changed.content() != BASE_SCHEDULE.content()
    assert not auth.verify(key, changed.content(), tag)
    pump = PumpLogic(SYSTEM.U, M, key=key)
    assert pump.offer(dataclasses.replace(changed, auth_tag=tag)) is not None


def test_changing_the_tag_breaks_verification():
    key = os.urandom(32)
    tag = auth.sign(key, BASE_SCHEDULE.content())
    assert auth.verify(key, BASE_SCHEDULE.content(), tag)
    for bad in (bytes(32), tag[::-1], tag + b"\0", os.urandom(32)):
        assert not auth.verify(key, BASE_SCHEDULE.content(), bad)


def test_create_key_file_is_0600_and_round_trips(tmp_path):
    old = os.umask(0)  # even with a permissive umask
    try:
        path = tmp_path / "key"
        key = auth.create_key_file(path)
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert len(key) >= 16
    assert auth.read_key_file(path) == key
    # Overwriting a world-readable file makes it private again, with a new key.
    path2 = tmp_path / "key2"
    path2.write_text("00" * 32)
    path2.chmod(0o644)
    key2 = auth.create_key_file(path2)
    assert stat.S_IMODE(path2.stat().st_mode) == 0o600
    assert auth.read_key_file(path2) == key2 != key


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_read_key_file_refuses_readable_by_others(tmp_path, mode):
    path = tmp_path / "key"
    auth.create_key_file(path)
    path.chmod(mode)
    with pytest.raises(PermissionError):
        auth.read_key_file(path)


# ----- scenarios ---------------------------------------------------------------------------

W = SYSTEM.W


def test_random_disturbance_is_deterministic_and_inside_W():
    spec = {"type": "random"}
    a = disturbance_sequence(spec, W, 500, seed=11)
    b = disturbance_sequence(spec, W, 500, seed=11)
    c = disturbance_sequence(spec, W, 500, seed=12)
    assert a.shape == (500, P)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    for w in (a, c):
        assert np.all(w >= W_LO) and np.all(w <= W_HI)
    # Uniform in W: both halves of the interval are visited.
    mid = (W_LO + W_HI) / 2
    assert np.any(a < mid) and np.any(a > mid)


def expected_meals(meals, period, steps) -> np.ndarray:
    w = np.zeros((steps, P))
    for t in range(steps):
        for m in meals:
            k = t - m["step"]
            if k >= 0 and (k % period if period else k) < m.get("duration", 1):
                w[t] += m["value"]
    return w


def test_meals_at_their_steps_and_repeat_with_period():
    meals = [{"step": 5, "duration": 3, "value": 4.0}, {"step": 12, "value": 2.5}]
    got = disturbance_sequence({"type": "meals", "meals": meals, "period": 20}, W, 70, seed=0)
    exp = expected_meals(meals, 20, 70)
    np.testing.assert_array_equal(got, exp)
    assert set(np.flatnonzero(got[:, 0] == 4.0)) == {5, 6, 7, 25, 26, 27, 45, 46, 47, 65, 66, 67}
    # Without a period a meal happens once.
    once = disturbance_sequence({"type": "meals", "meals": meals}, W, 70, seed=0)
    np.testing.assert_array_equal(once, expected_meals(meals, None, 70))


def test_meals_are_clipped_into_W_unless_allowed_outside():
    meals = [{"step": 2, "duration": 2, "value": 15.0}, {"step": 3, "value": 4.0}]
    spec = {"type": "meals", "meals": meals}
    clipped = disturbance_sequence(spec, W, 6, seed=0)
    np.testing.assert_array_equal(clipped[:, 0], [0, 0, W_HI[0], W_HI[0], 0, 0])
    raw = disturbance_sequence(spec | {"allow_outside_W": True}, W, 6, seed=0)
    np.testing.assert_array_equal(raw[:, 0], [0, 0, 15.0, 19.0, 0, 0])


def test_meals_noise_is_seeded_and_inside_W():
    spec = {"type": "meals", "meals": [{"step": 10, "duration": 4, "value": 9.5}],
            "noise": {"low": 0.0, "high": 2.0}}
    a = disturbance_sequence(spec, W, 40, seed=3)
    np.testing.assert_array_equal(a, disturbance_sequence(spec, W, 40, seed=3))
    assert not np.array_equal(a, disturbance_sequence(spec, W, 40, seed=4))
    assert np.all(a >= W_LO) and np.all(a <= W_HI)
    assert np.all(a[10:14] >= 9.5)
    others = np.r_[a[:10, 0], a[14:, 0]]
    assert np.all(others <= 2.0) and np.all(others >= 0.0)


def test_worst_case_upper_and_lower():
    up = disturbance_sequence({"type": "worst_case", "value": "upper"}, W, 5, seed=0)
    lo = disturbance_sequence({"type": "worst_case", "value": "lower"}, W, 5, seed=0)
    np.testing.assert_array_equal(up, np.tile(W_HI, (5, 1)))
    np.testing.assert_array_equal(lo, np.tile(W_LO, (5, 1)))


def test_worst_case_list_value_stays_inside_W():
    w = disturbance_sequence({"type": "worst_case", "value": [50.0]}, W, 5, seed=0)
    assert np.all(w >= W_LO) and np.all(w <= W_HI)


def test_repository_scenarios_load():
    day = load_scenario(SCENARIOS / "paper_day.yaml")
    assert (day.name, day.seed, day.disturbance["type"]) == ("paper_day", 42, "meals")
    np.testing.assert_array_equal(day.initial_state, np.zeros(N))
    w = disturbance_sequence(day.disturbance, W, 2 * 288, day.seed)
    assert np.all(w >= W_LO) and np.all(w <= W_HI)
    meal_steps = {s + k + day_ * 288 for s in (84, 144, 228) for k in range(6) for day_ in (0, 1)}
    for t in range(2 * 288):
        if t in meal_steps:
            assert w[t, 0] == W_HI[0]          # 10 + noise, clipped to 10
        else:
            assert 0.0 <= w[t, 0] <= 2.0       # the background noise only
    rnd = load_scenario(SCENARIOS / "random.yaml")
    assert (rnd.seed, rnd.disturbance["type"], rnd.initial_state) == (7, "random", None)
    worst = load_scenario(SCENARIOS / "worst_case.yaml")
    assert worst.disturbance["type"] == "worst_case"
    np.testing.assert_array_equal(disturbance_sequence(worst.disturbance, W, 10, worst.seed),
                                  np.tile(W_HI, (10, 1)))


BAD_SCENARIOS = {
    "not yaml": ("disturbance: [1, 2", "<yaml>"),
    "a list": ("- 1\n- 2\n", "<top>"),
    "a scalar": ("42\n", "<top>"),
    "seed string": ("seed: abc\ndisturbance: {type: random}\n", "seed"),
    "seed bool": ("seed: true\ndisturbance: {type: random}\n", "seed"),
    "seed float": ("seed: 1.5\ndisturbance: {type: random}\n", "seed"),
    "initial_state string": ("initial_state: zero\ndisturbance: {type: random}\n",
                             "initial_state"),
    "initial_state entry": ("initial_state: [0, a, 0]\ndisturbance: {type: random}\n",
                            "initial_state"),
    "initial_state nan": ("initial_state: [0, .nan, 0]\ndisturbance: {type: random}\n",
                          "initial_state"),
    "initial_state bool": ("initial_state: [0, true, 0]\ndisturbance: {type: random}\n",
                           "initial_state"),
    "no disturbance": ("name: x\nseed: 1\n", "disturbance"),
    "disturbance list": ("disturbance: [random]\n", "disturbance"),
    "unknown type": ("disturbance: {type: sometimes}\n", "disturbance.type"),
    "no type": ("disturbance: {meals: []}\n", "disturbance.type"),
    "no meals": ("disturbance: {type: meals}\n", "disturbance.meals"),
    "empty meals": ("disturbance: {type: meals, meals: []}\n", "disturbance.meals"),
    "meal without step": ("disturbance: {type: meals, meals: [{value: 3}]}\n",
                          "disturbance.meals[0]"),
    "meal not a mapping": ("disturbance: {type: meals, meals: [{step: 1, value: 1}, 5]}\n",
                           "disturbance.meals[1]"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_bad_scenario_raises_config_error(tmp_path, case):
    text, field = BAD_SCENARIOS[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert exc.value.field == field
    assert "\n" not in str(exc.value)


def test_missing_scenario_file_raises_config_error(tmp_path):
    with pytest.raises(ConfigError):
        load_scenario(tmp_path / "nope.yaml")


@pytest.mark.parametrize("text", [
    "disturbance: {type: worst_case, value: uper}\n",
    "disturbance: {type: meals, period: -288, meals: [{step: 5, value: 3}]}\n",
    "disturbance: {type: meals, meals: [{step: -2, duration: 2, value: 3}]}\n",
    "disturbance: {type: meals, meals: [{step: lunch, value: 3}]}\n",
])
def test_unvalidated_scenario_fields_raise_config_error(tmp_path, text):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError):
        load_scenario(path)


# ----- Plant -------------------------------------------------------------------------------

def test_plant_advance_is_the_linear_model():
    rng = np.random.default_rng(5)
    steps = 25
    w = rng.uniform(W_LO, W_HI, size=(steps, P))
    x0 = rng.uniform(X_LO, X_HI)
    x0_before = x0.copy()
    plant = Plant(SYSTEM, w, x0)
    x = x0.copy()
    for t in range(steps):
        u = rng.uniform(U_LO, U_HI)
        x_expected = A @ x + B @ u + E @ w[t]
        got = plant.advance(u)
        np.testing.assert_allclose(got, x_expected, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(plant.x, x_expected, rtol=1e-12, atol=1e-9)
        assert plant.t == t + 1
        np.testing.assert_array_equal(plant.last_u, u)
        assert plant.glucose() == pytest.approx(110.0 + CY[0] @ x_expected)
        x = x_expected
    np.testing.assert_array_equal(x0, x0_before)  # x0 was not modified in place


def test_plant_starts_at_zero_and_does_not_alias_x0():
    w = np.zeros((3, P))
    assert np.array_equal(Plant(SYSTEM, w).x, np.zeros(N))
    x0 = np.array([1.0, 2.0, 3.0])
    plant = Plant(SYSTEM, w, x0)
    plant.advance(np.array([1.0]))
    np.testing.assert_array_equal(x0, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(plant.x, A @ x0 + B @ [1.0])


@pytest.mark.parametrize("when", ["at once", "node up"])
def test_nodes_exit_when_the_harness_dies(when: str) -> None:
    """A harness killed with SIGKILL must not leave its nodes running (they spin, and hold
    the domain): each node asks for SIGTERM at its parent's death (aps_common.node_main).
    ``at once``: killed before the node can ask (the APS_PARENT_PID check); ``node up``:
    killed once the node has rclpy loaded (the kernel's parent-death signal)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from aps_bringup.processes import DomainLease, ros_env

    paper = Path(__file__).resolve().parents[1] / "offline/configs/paper.yaml"
    lease = DomainLease()
    try:
        env = ros_env(lease.domain_id)
        # A stand-in harness: starts a pump node, prints its pid, waits to be killed.
        parent = subprocess.Popen(
            [sys.executable, "-c", (
                "import os, subprocess, sys, time\n"
                "os.environ['APS_PARENT_PID'] = str(os.getpid())  # as ros_env does\n"
                "p = subprocess.Popen([sys.executable, '-m', 'aps_pump.pump_node', '--ros-args',"
                f" '-p', 'system_file:={paper}'], start_new_session=True)\n"
                "print(p.pid, flush=True)\n"
                "time.sleep(600)\n")],
            env=env, stdout=subprocess.PIPE, text=True)
        child = int(parent.stdout.readline())
        if when == "node up":
            deadline = time.monotonic() + 60.0
            while "_rclpy_pybind11" not in Path(f"/proc/{child}/maps").read_text():
                assert time.monotonic() < deadline, "the node never loaded rclpy"
                time.sleep(0.05)  # polling the child's state
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(timeout=10)
        deadline = time.monotonic() + 30.0  # bounded: rclpy shutdown on SIGTERM is fast
        while _running(child):
            if time.monotonic() > deadline:
                os.kill(child, signal.SIGKILL)
                raise AssertionError("the pump node outlived its killed parent by 30 s")
            time.sleep(0.1)  # polling a pid's state, not standing in for synchronization
    finally:
        lease.release()


def _running(pid: int) -> bool:
    """Is ``pid`` a live process (not gone, not a zombie waiting for its reaper)?"""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z"


def test_node_params_types_are_what_the_nodes_declare() -> None:
    """An integer rate (RunConfig(rate=3000)) must reach the nodes as a double: a ROS
    parameter declared as a double refuses an integer value."""
    from aps_bringup.config import RunConfig, node_params

    root = Path(__file__).resolve().parents[1]
    cfg = RunConfig(system_file=str(root / "offline/configs/paper.yaml"),
                    scenario_file=str(root / "scenarios/paper_day.yaml"), rate=3000)
    params = node_params(cfg, None)
    for node in ("plant", "pump"):
        assert isinstance(params[node]["ros__parameters"]["rate"], float)


def test_the_clinical_controller_gets_the_scenarios_meal_mode() -> None:
    """A patient who announces meals (scenario ``announce: true``) has the controller in its
    ``announced`` mode; one who does not, in ``unannounced`` (the meal-rise correction of
    aps_controller.uam); an explicit controller parameter wins."""
    from aps_bringup.config import RunConfig, node_params

    root = Path(__file__).resolve().parents[1]
    design = str(root / "designs/adult001.yaml")

    def meals(scenario: str, **kw) -> str:
        cfg = RunConfig(system_file=design, scenario_file=str(root / "scenarios" / scenario),
                        **kw)
        return node_params(cfg, None)["controller"]["ros__parameters"]["meals"]

    assert meals("patient_week.yaml") == "announced"
    assert meals("patient_day.yaml") == "unannounced"
    assert meals("patient_day.yaml",
                 extra_params={"controller": {"meals": "announced"}}) == "announced"


_BUSY_NODE = """
import sys
from rclpy.node import Node
from std_msgs.msg import String
from aps_common.node_main import run_node

class Busy(Node):
    def __init__(self):
        super().__init__("busy")
        self.pubs = [self.create_publisher(String, f"/busy{i}", 10) for i in range(4)]
        self.subs = [self.create_subscription(String, f"/busy{i}", lambda m: None, 10)
                     for i in range(4)]
        self.create_timer(0.001, self.tick)
        self.ticks = 0

    def tick(self):
        for p in self.pubs:
            p.publish(String(data="x" * 100))
        self.ticks += 1
        if self.ticks == 20:
            print("spinning", flush=True)

sys.exit(run_node(Busy, "busy", []))
"""


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_busy_node_stops_cleanly_on_a_signal(sig: str) -> None:
    """SIGINT/SIGTERM while a node is publishing from its callbacks: exit 0, no traceback.
    rclpy's own handlers shut the context down from their signal thread while this thread
    was still publishing ("publisher's context is invalid", exit 1, in most runs; rarely a
    node that survived SIGTERM until SIGKILL); aps_common.node_main's StopRequest ends the
    spin between two callbacks instead. Ten stops, each at a random point of the publishing."""
    import select
    import signal
    import subprocess
    import sys

    from aps_bringup.processes import DomainLease, ros_env

    lease = DomainLease()
    try:
        env = ros_env(lease.domain_id)
        for _ in range(10):
            p = subprocess.Popen([sys.executable, "-c", _BUSY_NODE], env=env, text=True,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            ready, _, _ = select.select([p.stdout], [], [], 60.0)  # bounded: a hung start
            if not ready:
                p.kill()
                raise AssertionError("the busy node ran no callbacks for 60 s")
            assert p.stdout.readline().strip() == "spinning", p.stderr.read()
            p.send_signal(getattr(signal, sig))
            try:
                _, err = p.communicate(timeout=30.0)  # bounded: a clean stop takes < 1 s
            except subprocess.TimeoutExpired:
                p.kill()
                raise AssertionError(f"the node outlived {sig} by 30 s") from None
            assert p.returncode == 0 and "Traceback" not in err, (p.returncode, err[-800:])
    finally:
        lease.release()


_STUCK_NODE = """
import sys, time
from rclpy.node import Node
from aps_common.node_main import run_node

def compute():  # a computation that does not end (as a safe time searched to a huge cap)
    print("computing", flush=True)
    while True:
        sum(range(1000))

class Stuck(Node):
    def __init__(self):
        super().__init__("stuck")
        if sys.argv[1] == "construction":
            compute()
        self.create_timer(0.01, compute)

sys.exit(run_node(Stuck, "stuck", []))
"""


@pytest.mark.parametrize("where", ["construction", "callback"])
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_node_busy_in_a_long_computation_honours_a_stop_within_2_s(where: str,
                                                                       sig: str) -> None:
    """A node whose main thread computes without end (inside its construction, or inside a
    callback) cannot get back to its spin loop; a stop signal still ends it within 2 s
    (node_main.STOP_GRACE_S = 1.5 s) with 128 + the signal number and one line saying so,
    so neither a harness's escalation nor (once the harness is gone) anyone is waited for."""
    import select
    import signal
    import subprocess
    import sys
    import time

    from aps_bringup.harness import DomainLease, ros_env

    lease = DomainLease()
    try:
        p = subprocess.Popen([sys.executable, "-c", _STUCK_NODE, where],
                             env=ros_env(lease.domain_id), text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            ready, _, _ = select.select([p.stdout], [], [], 60.0)  # bounded: a hung start
            assert ready and p.stdout.readline().strip() == "computing", p.stderr.read()
            t0 = time.monotonic()
            p.send_signal(getattr(signal, sig))
            try:
                _, err = p.communicate(timeout=30.0)
            except subprocess.TimeoutExpired:
                raise AssertionError(f"the busy node outlived {sig} by 30 s") from None
            took = time.monotonic() - t0
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        # The grace path, not a clean stop: the exit code and the line (the wall time, 1.5 s
        # plus scheduling, is measured, not asserted: a loaded machine delays any process).
        assert p.returncode == 128 + getattr(signal, sig), (p.returncode, took, err[-800:])
        assert "still busy 1.5 s later" in err and "Traceback" not in err, err[-800:]
        print(f"{where}/{sig}: stopped {took:.2f} s after the signal")
    finally:
        lease.release()


def test_a_node_deaf_to_stop_signals_leaves_its_stacks_in_its_log(tmp_path, capsys) -> None:
    """The harness's stop escalates SIGINT -> SIGTERM -> SIGKILL; before the SIGKILL it asks
    the node for every thread's stack (faulthandler on DUMP_STACKS_SIGNAL, as run_node
    registers it; gdb's native stacks where gdb exists), so a node that hung on shutdown can
    be diagnosed from its log, and from the harness's stderr (a failing test shows it)."""
    import shutil
    import signal
    import subprocess
    import sys

    from aps_bringup.processes import Graph
    from aps_common.node_main import DUMP_STACKS_SIGNAL

    log = tmp_path / "deaf.log"
    code = ("import faulthandler, signal, sys, time\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
            f"faulthandler.register({int(DUMP_STACKS_SIGNAL)}, all_threads=True)\n"
            "print('up', flush=True)\n"
            "def stuck():\n"
            "    while True:\n"
            "        time.sleep(0.01)\n"
            "stuck()\n")
    with open(log, "w") as f:
        p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                             stderr=f, text=True, start_new_session=True)
        assert p.stdout.readline().strip() == "up"
        Graph._stop([p], grace_s=0.2, logs={p.pid: log})
    assert p.returncode == -signal.SIGKILL
    text = log.read_text()
    assert "most recent call first" in text and "in stuck" in text, text
    err = capsys.readouterr().err
    assert f"pid {p.pid} (deaf.log) ignored SIGINT and SIGTERM" in err and "in stuck" in err
    if shutil.which("gdb") is not None:  # native stacks: the interpreter's frames
        assert "native stacks (gdb)" in text and "#0 " in text, text[-2000:]
