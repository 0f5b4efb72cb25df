"""The CGM's transmission logic (plain Python, no ROS).

The CGM samples every step but transmits only when a transmission is due: at t = 0, at the
step the controller asked for, and, if the controller's acknowledgment of the last
transmission has not arrived by the next step, again at that step (a retry).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Transmission:
    """One CGM transmission: the step, the measured state and counters."""

    step: int
    state: np.ndarray
    sequence: int
    index: int
    retry: bool


class CgmLogic:
    """When to transmit; counts transmissions."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.next_step = 0
        self.transmissions = 0
        self.retries = 0
        self.sequence = 0
        self.awaiting_ack: int | None = None  # sequence of the unacknowledged transmission
        self.last_step = -1

    def on_sample(self, step: int, state: np.ndarray) -> Transmission | None:
        """A sample at ``step``: the transmission to send, or None (sleeping)."""
        # Called once per step, in order: an unacknowledged transmission means it (or its
        # acknowledgment) was lost, so transmit again now.
        retry = self.awaiting_ack is not None
        if step < self.next_step and not retry:
            return None
        tx = Transmission(step, np.asarray(state, dtype=float), self.sequence,
                          self.transmissions, retry)
        self.retries += int(retry)
        self.awaiting_ack = self.sequence
        self.sequence += 1
        self.transmissions += 1
        self.last_step = step
        return tx

    _STATE = ("next_step", "transmissions", "retries", "sequence", "awaiting_ack", "last_step")

    def snapshot(self) -> dict:
        """Counters to keep across a restart."""
        return {k: getattr(self, k) for k in self._STATE}

    def restore(self, state: dict) -> None:
        """Restore counters saved by :meth:`snapshot` (missing keys keep their defaults)."""
        for k in self._STATE:
            if k in state:
                setattr(self, k, state[k])

    def on_request(self, acknowledged: int, next_step: int) -> str | None:
        """The controller's request; returns a rejection reason or None if accepted."""
        if self.awaiting_ack is None or acknowledged != self.awaiting_ack:
            return f"acknowledges sequence {acknowledged}, expected {self.awaiting_ack}"
        if next_step <= self.last_step:
            return f"next transmission step {next_step} is not after {self.last_step}"
        self.awaiting_ack = None
        self.next_step = next_step
        return None
