"""The pump's schedule buffer and its checks (plain Python, no ROS).

The pump never delivers an input outside U: a schedule with any input outside U (or NaN,
inf, a wrong shape), a stale or repeated sequence number, a step outside the freshness window
around the pump's own step (``window`` steps), a start in the past or a bad authentication tag
is rejected whole. When the buffer has no input for a step, the pump
delivers the basal rate (u = 0 in deviation units) and reports a fallback.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from aps_common import auth
from aps_common.reasons import Reason
from aps_offline.polytope import Polytope


@dataclass(frozen=True)
class ScheduleData:
    """The content of an InsulinSchedule message."""

    step: int
    start_step: int
    input_dim: int
    inputs: tuple[float, ...]
    next_transmission_step: int
    sequence: int
    policy: str
    auth_tag: bytes = b""

    def content(self) -> bytes:
        """Canonical bytes signed by the controller."""
        return auth.schedule_bytes(self.step, self.start_step, self.input_dim, self.inputs,
                                   self.next_transmission_step, self.sequence, self.policy)


@dataclass(frozen=True)
class Delivery:
    """What the pump delivers at a step."""

    step: int
    u: np.ndarray
    fallback: bool
    schedule_sequence: int


class PumpLogic:
    """Schedule buffer with validation; :meth:`deliver` gives one input per step."""

    def __init__(self, U: Polytope, m: int, key: bytes | None = None,
                 rtol: float = 1e-9,
                 limits: tuple[np.ndarray, np.ndarray] | None = None,
                 window: int | None = None) -> None:
        self.U, self.m, self.key, self.rtol = U, m, key, rtol
        #: Largest |schedule step - next step to deliver| accepted (None: no window).
        self.window = window
        #: What the pump hardware can infuse (model units; None: all of U): a scheduled input
        #: beyond it is delivered at the limit, and the delivery says so (what was infused).
        self.limits = None if limits is None else (np.asarray(limits[0], dtype=float),
                                                    np.asarray(limits[1], dtype=float))
        # For a box U, accepted inputs are also clipped into it, so that a value accepted
        # within the tolerance is still delivered exactly inside U.
        V = U.vertices()
        self._box = (V.min(axis=0), V.max(axis=0)) if _is_box(U) else None
        self.basal = np.zeros(m)
        if not U.contains_point(self.basal):
            raise ValueError("the basal input u = 0 is outside U")
        self.buffer: dict[int, np.ndarray] = {}
        self.authenticated = False  # of the last schedule checked (see check)
        self.last_sequence = -1
        self.last_accepted_sequence = 0
        self.next_step = 0  # first step not yet delivered
        #: A pump that is not active (lifecycle) holds no schedule and infuses basal only.
        self.suspended = False

    def suspend(self) -> None:
        """Not active: drop the buffer; schedules are refused until :meth:`resume`."""
        self.suspended = True
        self.buffer = {}

    def resume(self) -> None:
        """Active again: schedules are accepted (the next one refills the buffer)."""
        self.suspended = False

    def authentic(self, s: ScheduleData) -> bool:
        """Does ``s`` come from the controller? (Valid tag; without a key: well-formed.)"""
        if self.key is None:
            return s.input_dim == self.m and len(s.inputs) > 0
        try:
            return auth.verify(self.key, s.content(), s.auth_tag)
        except (struct.error, UnicodeEncodeError, OverflowError, TypeError):
            return False

    def check(self, s: ScheduleData) -> str | None:
        """Why ``s`` must be rejected, or None if it is acceptable (the cheap checks of
        sequence and freshness before the tag's hashing). Sets :attr:`authenticated`: the
        schedule is the controller's message of now (fresh, and its tag verified), even if
        its content is then refused."""
        self.authenticated = False
        if s.sequence <= self.last_sequence:
            return Reason(f"stale or repeated sequence {s.sequence} (last {self.last_sequence})",
                          "stale_or_repeated")
        if self.window is not None and abs(int(s.step) - self.next_step) > self.window:
            return Reason(f"step {s.step} outside the freshness window of {self.window} "
                          f"steps around {self.next_step} (stale or repeated)",
                          "stale_or_repeated")
        if self.key is not None:
            try:
                content = s.content()
            except (struct.error, UnicodeEncodeError, OverflowError, TypeError) as exc:
                return Reason(f"malformed schedule: {exc}", "malformed")
            if not auth.verify(self.key, content, s.auth_tag):
                return Reason("authentication tag invalid or missing", "unauthenticated")
            self.authenticated = True
        if s.input_dim != self.m:
            return Reason(f"input_dim {s.input_dim}, expected {self.m}", "wrong_input_dim")
        if len(s.inputs) == 0 or len(s.inputs) % self.m:
            return Reason(f"{len(s.inputs)} inputs is not a positive multiple of {self.m}",
                          "other")
        self.authenticated = True  # without a key: a fresh, well-formed schedule
        u = np.asarray(s.inputs, dtype=float).reshape(-1, self.m)
        if not np.all(np.isfinite(u)):
            return Reason("non-finite input", "non_finite")
        if not all(self.U.contains_point(ui, self.rtol) for ui in u):
            return Reason("input outside U", "outside_U")
        if s.start_step < self.next_step:
            return Reason(f"starts at step {s.start_step}, already past (now {self.next_step})",
                          "past_start")
        return None

    def offer(self, s: ScheduleData) -> str | None:
        """Accept ``s`` into the buffer (replacing what it covers onwards) or say why not."""
        reason = self.check(s)
        if reason is not None:
            return reason
        if self.suspended:
            return Reason("pump not active: schedule refused", "node_not_active")
        u = np.asarray(s.inputs, dtype=float).reshape(-1, self.m)
        self.buffer = {k: v for k, v in self.buffer.items() if k < s.start_step}
        if self._box is not None:
            u = np.clip(u, *self._box)
        for i, ui in enumerate(u):
            self.buffer[s.start_step + i] = ui
        self.last_sequence = s.sequence
        self.last_accepted_sequence = s.sequence
        return None

    def deliver(self, step: int) -> Delivery:
        """The input for ``step``: from the buffer, else basal (a fallback); basal while
        suspended."""
        self.next_step = step + 1
        if self.suspended:
            self.buffer = {}
        u = self.buffer.pop(step, None)
        for k in [k for k in self.buffer if k < step]:
            del self.buffer[k]
        if u is None:
            return Delivery(step, self.basal.copy(), True, self.last_accepted_sequence)
        if self.limits is not None:
            u = np.clip(u, *self.limits)
        return Delivery(step, u, False, self.last_accepted_sequence)


def _is_box(U: Polytope) -> bool:
    """True if every (normalized) row of U is ±e_i."""
    H = U.normalized().H
    return bool(np.all(np.sum(np.abs(H) > 0, axis=1) == 1))
