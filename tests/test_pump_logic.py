"""Plain-Python tests of the pump's schedule buffer (no ROS): delivery order, fallback to
basal, every rejection, authentication and the tolerance on U.

Expected values are computed independently of the code under test (:mod:`paper_model`: the model
read straight from ``offline/configs/paper.yaml``, trajectories simulated with numpy).
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import os

import numpy as np
import pytest
from aps_common import auth
from aps_offline.polytope import Polytope
from aps_pump.buffer import PumpLogic, ScheduleData
from paper_model import (
    SYSTEM,
    U_HI,
    U_LO,
    M,
    in_U,
)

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
