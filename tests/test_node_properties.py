"""Property tests (hypothesis) of the node logic's handling of malformed input.

* PumpLogic.offer never raises on random schedules (random floats incl. nan/inf/huge, random
  lengths, input_dim, sequence numbers, start steps and tags, with and without a key), and
  deliver() only ever returns finite inputs inside U. A reference model written from the
  documented rules (reject whole on any bad field; replace the buffer from start_step on;
  basal when empty) predicts every acceptance and every delivered input.
* check_samples never raises and returns None exactly for well-formed transmissions
  (samples non-empty, finite, steps strictly increasing, the last at the transmission's step).
* CgmLogic never raises on random request sequences; transmission index and sequence count up
  by one, it transmits at 0, then exactly at the accepted next step, and retries every step
  while unacknowledged; every transmission carries exactly the samples since the last
  acknowledged one (backfill), those already sent flagged as such.

Integers are drawn from the ranges of the message fields (int64 steps, uint32 input_dim,
uint64 sequence); out-of-range integers are a known issue, see test_pump_logic.py.
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import itertools
import math

import numpy as np
import yaml
from aps_cgm.sensor import CgmLogic
from aps_controller.observer import check_samples
from aps_offline.design import load_design
from aps_offline.polytope import Polytope
from aps_pump.buffer import PumpLogic, ScheduleData
from conftest import PAPER_PATH as CONFIG
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

DESIGN = load_design(CONFIG)
SYSTEM = DESIGN.system

_DOC = yaml.safe_load(CONFIG.read_text())
CY = np.array(_DOC["C"], dtype=float)
N = len(_DOC["A"])
U_LO = np.array(_DOC["input"]["lower"], dtype=float)
U_HI = np.array(_DOC["input"]["upper"], dtype=float)

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))

INT64 = st.integers(-(2**63), 2**63 - 1)
UINT32 = st.integers(0, 2**32 - 1)
UINT64 = st.integers(0, 2**64 - 1)
NASTY = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308,
                         5e-324, -0.0, 0.0, 100.0, -10.0, 100.001, -10.001, 1e20, -1e20])
WILD_FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), NASTY)

# Pump configurations: the paper's U (m = 1) and a 2-input box.
PUMPS = {
    "paper": (SYSTEM.U, 1, U_LO, U_HI),
    "box2": (Polytope.from_box([-1.0, -2.0], [1.0, 2.0]), 2, np.array([-1.0, -2.0]),
             np.array([1.0, 2.0])),
}


def pump_tol(lo: np.ndarray, hi: np.ndarray) -> float:
    """The pump's stated acceptance tolerance, 1e-9 x scale of U (doubled for round-off)."""
    return 2e-9 * max(np.max(np.abs(lo)), np.max(np.abs(hi)))


# ----- PumpLogic ---------------------------------------------------------------------------

@st.composite
def schedules(draw, m: int, lo: np.ndarray, hi: np.ndarray):
    """A schedule that is sometimes valid and often malformed in one or more fields."""
    good_floats = st.one_of(*[st.floats(float(a), float(b)) for a, b in zip(lo, hi)])
    steps = draw(st.integers(1, 5))
    inputs = draw(st.one_of(
        st.lists(good_floats, min_size=steps * m, max_size=steps * m),  # well-formed
        st.lists(st.one_of(good_floats, WILD_FLOATS), max_size=9),      # anything
    ))
    input_dim = draw(st.one_of(st.just(m), UINT32))
    start_step = draw(st.one_of(st.integers(-2, 25), INT64))
    sequence = draw(st.one_of(st.integers(0, 25), UINT64))
    step = draw(st.one_of(st.just(start_step), INT64))
    nxt = draw(st.one_of(st.integers(-5, 40), INT64))
    policy = draw(st.one_of(st.sampled_from(["periodic", "self-triggered", "adaptive"]),
                            st.text(max_size=12)))
    s = ScheduleData(step, start_step, input_dim, tuple(inputs), nxt, sequence, policy)
    tag_kind = draw(st.sampled_from(["good", "good", "none", "random", "other-key", "flipped"]))
    if tag_kind == "good":
        tag = hmac.new(KEY, s.content(), hashlib.sha256).digest()
    elif tag_kind == "none":
        tag = b""
    elif tag_kind == "random":
        tag = draw(st.binary(max_size=40))
    elif tag_kind == "other-key":
        tag = hmac.new(OTHER_KEY, s.content(), hashlib.sha256).digest()
    else:
        good = hmac.new(KEY, s.content(), hashlib.sha256).digest()
        i = draw(st.integers(0, 31))
        tag = good[:i] + bytes([good[i] ^ 0x40]) + good[i + 1:]
    return dataclasses.replace(s, auth_tag=tag)


@st.composite
def pump_scenarios(draw):
    name = draw(st.sampled_from(sorted(PUMPS)))
    _U, m, lo, hi = PUMPS[name]
    key = draw(st.sampled_from([None, KEY]))
    actions = draw(st.lists(st.one_of(
        st.tuples(st.just("offer"), schedules(m, lo, hi)),
        st.tuples(st.just("deliver"), st.integers(0, 3)),
    ), max_size=14))
    return name, key, actions


class PumpModel:
    """The documented pump rules, independently of PumpLogic."""

    def __init__(self, m: int, lo: np.ndarray, hi: np.ndarray, key: bytes | None) -> None:
        self.m, self.lo, self.hi, self.key = m, lo, hi, key
        self.tol = pump_tol(lo, hi)
        self.buffer: dict[int, np.ndarray] = {}
        self.last_seq = -1
        self.next_step = 0

    def verdict(self, s: ScheduleData) -> bool | None:
        """True: must accept, False: must reject, None: within the tolerance band of U."""
        if self.key is not None:
            good = hmac.new(self.key, s.content(), hashlib.sha256).digest()
            if not hmac.compare_digest(good, bytes(s.auth_tag)):
                return False
        if s.input_dim != self.m or len(s.inputs) == 0 or len(s.inputs) % self.m:
            return False
        u = np.array(s.inputs, dtype=float).reshape(-1, self.m)
        if not np.all(np.isfinite(u)):
            return False
        if np.any(u < self.lo - self.tol) or np.any(u > self.hi + self.tol):
            return False
        if s.sequence <= self.last_seq or s.start_step < self.next_step:
            return False
        if np.any(u < self.lo) or np.any(u > self.hi):
            return None  # outside U by at most the pump's tolerance: either is fine
        return True

    def accept(self, s: ScheduleData) -> None:
        u = np.array(s.inputs, dtype=float).reshape(-1, self.m)
        self.buffer = {k: v for k, v in self.buffer.items() if k < s.start_step}
        self.buffer.update({s.start_step + i: ui for i, ui in enumerate(u)})
        self.last_seq = s.sequence

    def deliver(self, t: int) -> tuple[np.ndarray, bool]:
        self.next_step = t + 1
        u = self.buffer.pop(t, None)
        self.buffer = {k: v for k, v in self.buffer.items() if k > t}
        return (np.zeros(self.m), True) if u is None else (u, False)


@SETTINGS
@given(pump_scenarios())
def test_pump_never_raises_and_never_delivers_outside_U(scenario):
    name, key, actions = scenario
    U, m, lo, hi = PUMPS[name]
    pump, model = PumpLogic(U, m, key=key), PumpModel(m, lo, hi, key)
    tol = pump_tol(lo, hi)
    t = 0
    for kind, arg in actions + [("deliver", 0)] * 6:
        if kind == "offer":
            verdict = model.verdict(arg)
            reason = pump.offer(arg)
            assert reason is None or (isinstance(reason, str) and reason)
            if verdict is not None:
                assert (reason is None) == verdict, (reason, arg)
            if reason is None:
                model.accept(arg)
        else:
            t += arg
            d = pump.deliver(t)
            u_exp, fb_exp = model.deliver(t)
            u = np.asarray(d.u, dtype=float)
            assert d.step == t
            assert u.shape == (m,)
            assert np.all(np.isfinite(u))
            assert np.all(u >= lo - tol) and np.all(u <= hi + tol), u
            assert d.fallback == fb_exp
            np.testing.assert_array_equal(u, u_exp)
            t += 1


@SETTINGS
@given(st.lists(schedules(1, U_LO, U_HI), min_size=1, max_size=6), st.sampled_from([None, KEY]))
def test_rejected_schedules_leave_the_pump_unchanged(offers, key):
    """A pump offered a batch of schedules delivers exactly like a pump offered only the
    accepted ones."""
    pump, twin = PumpLogic(SYSTEM.U, 1, key=key), PumpLogic(SYSTEM.U, 1, key=key)
    for s in offers:
        if pump.offer(s) is None:
            assert twin.offer(s) is None
    for t in range(30):
        a, b = pump.deliver(t), twin.deliver(t)
        assert (a.fallback, a.schedule_sequence) == (b.fallback, b.schedule_sequence)
        np.testing.assert_array_equal(a.u, b.u)


# ----- check_samples ------------------------------------------------------------------------

@st.composite
def transmissions(draw):
    """(samples, step): well-formed most of the time, then broken in one of several ways."""
    n = draw(st.integers(0, 6))
    first = draw(st.integers(0, 1000))
    steps = [first + k for k in range(n)]
    values = draw(st.lists(st.one_of(st.floats(0.0, 1000.0), WILD_FLOATS), min_size=n,
                           max_size=n))
    samples = list(zip(steps, values))
    if samples and draw(st.booleans()):
        i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
        samples[i], samples[j] = samples[j], samples[i]
    step = steps[-1] if steps and draw(st.booleans()) else draw(INT64)
    return samples, step


def expected_samples_ok(samples, step) -> bool:
    if not samples or samples[-1][0] != step:
        return False
    ks = [k for k, _ in samples]
    if any(b <= a for a, b in itertools.pairwise(ks)):
        return False
    return all(math.isfinite(g) for _, g in samples)


@SETTINGS
@given(transmissions())
def test_check_samples_never_raises_and_accepts_only_well_formed(m):
    samples, step = m
    reason = check_samples(samples, step)
    assert reason is None or (isinstance(reason, str) and reason)
    assert (reason is None) == expected_samples_ok(samples, step), (samples, step, reason)


# ----- CgmLogic ----------------------------------------------------------------------------

@st.composite
def request_plans(draw):
    """Per step: a list of requests (ack choice, next-step offset) sent after the sample."""
    n_steps = draw(st.integers(1, 40))
    ack = st.one_of(st.just("last"), st.just("last"), st.just("previous"), UINT64)
    offset = st.one_of(st.integers(-3, 6), INT64)
    return [draw(st.lists(st.tuples(ack, offset), max_size=3)) for _ in range(n_steps)]


@SETTINGS
@given(request_plans())
def test_cgm_random_requests(plan):
    cgm = CgmLogic()
    sent = []                 # transmissions, in order
    awaiting: int | None = None
    next_step = 0
    acked = -1                # step of the last acknowledged transmission
    for t, requests in enumerate(plan):
        x = 100.0 + t
        tx = cgm.on_sample(t, x)
        # When must it transmit? At a due step, or to retry an unacknowledged transmission.
        due = t >= next_step or awaiting is not None
        assert (tx is not None) == due, (t, next_step, awaiting)
        if tx is not None:
            assert tx.step == t
            assert tx.index == len(sent) and tx.sequence == len(sent)
            assert tx.retry == (awaiting is not None)
            assert [q.step for q in tx.samples] == list(range(acked + 1, t + 1))
            assert [q.glucose_mg_dl for q in tx.samples] == [100.0 + k for k in
                                                             range(acked + 1, t + 1)]
            sent_before = {q.step for s_ in sent for q in s_.samples}
            assert [q.quality == 2 for q in tx.samples] == [
                q.step in sent_before for q in tx.samples]
            if sent:
                assert tx.step > sent[-1].step
            sent.append(tx)
            awaiting = tx.sequence
        for ack_kind, off in requests:
            last = sent[-1] if sent else None
            if ack_kind == "last":
                ack = last.sequence if last else 0
            elif ack_kind == "previous":
                ack = last.sequence - 1 if last else 1
            else:
                ack = ack_kind
            nxt = (last.step if last else t) + off
            reason = cgm.on_request(ack, nxt)
            accept = awaiting is not None and ack == awaiting and nxt > last.step
            assert (reason is None) == accept, (ack, nxt, awaiting, reason)
            if accept:
                awaiting, next_step, acked = None, nxt, last.step
    assert cgm.transmissions == len(sent)
    assert cgm.retries == sum(tx.retry for tx in sent)
    assert sent and sent[0].step == 0 and not sent[0].retry
