"""The CGM's transmission logic (plain Python, no ROS).

The CGM samples glucose every step but transmits only when a transmission is due:

1. at t = 0, and at the step the controller asked for in its last acknowledgment;
2. again at the next step if the acknowledgment of the last transmission has not arrived by
   then (a retry: the transmission or its acknowledgment was lost);
3. a transmission carries every sample taken since the last *acknowledged* transmission
   (backfill, as real CGMs do on reconnection), oldest first; samples already sent in an
   unacknowledged transmission are marked ``QUALITY_BACKFILL``;
4. at most ``max_backfill`` samples are kept; older ones are dropped (the controller then sees
   a gap in the steps and says so);
5. an acknowledgment releases the samples up to the transmission it acknowledges; after a
   restart the readings the sensor took while the transmitter was down are read back into
   the buffer (:meth:`CgmLogic.record`), so that they are backfilled too;
6. a requested sleep longer than ``max_sleep`` steps (the design's α, at most a clinical
   maximum) is refused: the acknowledgment is taken, the next transmission capped at
   last + ``max_sleep``, and the refusal counted (a controller, or an attacker with its
   key, cannot silence the CGM).

A sample is glucose only (mg/dL): the model state is the controller's business.
"""

from __future__ import annotations

from dataclasses import dataclass

from aps_common.reasons import Reason

#: What the sensor can report [mg/dL]; readings at the limits are flagged ``CLIPPED``.
SENSOR_RANGE_MG_DL = (39.0, 600.0)
QUALITY_OK, QUALITY_CLIPPED, QUALITY_BACKFILL = 0, 1, 2
#: Default bound of the backfill buffer: one day of 5-min samples.
MAX_BACKFILL = 288


@dataclass(frozen=True)
class Sample:
    """One glucose sample: step, glucose [mg/dL], quality flag (``QUALITY_*``)."""

    step: int
    glucose_mg_dl: float
    quality: int = QUALITY_OK


@dataclass(frozen=True)
class Transmission:
    """One CGM transmission: the step, its samples (oldest first) and counters."""

    step: int
    samples: tuple[Sample, ...]
    sequence: int
    index: int
    retry: bool


def sample_quality(glucose_mg_dl: float) -> int:
    """``QUALITY_CLIPPED`` at or beyond the sensor's range limits, else ``QUALITY_OK``."""
    lo, hi = SENSOR_RANGE_MG_DL
    return QUALITY_CLIPPED if not lo < glucose_mg_dl < hi else QUALITY_OK


class CgmLogic:
    """When to transmit and what; counts transmissions and samples."""

    def __init__(self, max_backfill: int = MAX_BACKFILL, max_sleep: int | None = None) -> None:
        if max_backfill < 1:
            raise ValueError("max_backfill must be at least 1")
        if max_sleep is not None and max_sleep < 1:
            raise ValueError("max_sleep must be at least 1")
        self.max_backfill = int(max_backfill)
        self.max_sleep = None if max_sleep is None else int(max_sleep)
        self.sleeps_refused = 0
        self.next_step = 0
        self.transmissions = 0
        self.samples_sent = 0
        self.retries = 0
        self.sequence = 0
        self.awaiting_ack: int | None = None  # sequence of the unacknowledged transmission
        self.last_step = -1
        self.last_sample_step = -1  # the newest step sampled (transmitted or not)
        self.buffer: list[Sample] = []  # samples not yet acknowledged, oldest first
        self.sent_steps: set[int] = set()  # of those, the ones sent at least once
        self.dropped = 0

    def record(self, step: int, glucose_mg_dl: float) -> bool:
        """Keep a sample taken while the transmitter was down (the sensor's own log, read back
        after a restart) without transmitting; False if it is not newer than what is kept."""
        g = float(glucose_mg_dl)
        known = {s.step for s in self.buffer}
        if step <= self.last_step or step in known:
            return False
        self.buffer.append(Sample(int(step), g, sample_quality(g)))
        self.buffer.sort(key=lambda q: q.step)
        self.buffer = self.buffer[-self.max_backfill:]
        return True

    def on_sample(self, step: int, glucose_mg_dl: float,
                  quality: int | None = None) -> Transmission | None:
        """A sample at ``step``: the transmission to send, or None (sleeping)."""
        g = float(glucose_mg_dl)
        self.last_sample_step = max(self.last_sample_step, int(step))
        self.buffer.append(Sample(int(step), g, sample_quality(g) if quality is None
                                  else int(quality)))
        if len(self.buffer) > self.max_backfill:
            drop = len(self.buffer) - self.max_backfill
            for s in self.buffer[:drop]:
                self.sent_steps.discard(s.step)
            self.buffer = self.buffer[drop:]
            self.dropped += drop
        # Called once per step, in order: an unacknowledged transmission means it (or its
        # acknowledgment) was lost, so transmit again now.
        retry = self.awaiting_ack is not None
        if step < self.next_step and not retry:
            return None
        samples = tuple(Sample(s.step, s.glucose_mg_dl, QUALITY_BACKFILL)
                        if s.step in self.sent_steps and s.quality == QUALITY_OK else s
                        for s in self.buffer)
        tx = Transmission(int(step), samples, self.sequence, self.transmissions, retry)
        self.sent_steps.update(s.step for s in self.buffer)
        self.retries += int(retry)
        self.awaiting_ack = self.sequence
        self.sequence += 1
        self.transmissions += 1
        self.samples_sent += len(samples)
        self.last_step = int(step)
        return tx

    def wake(self, step: int) -> bool:
        """The patient asked for a reading at ``step`` (a meal announced on the phone, which
        then reads the sensor, as a phone scans a CGM): transmit at ``step`` even if the
        controller let the CGM sleep longer. False if that changes nothing."""
        if step >= self.next_step or step <= self.last_sample_step:
            return False  # already due then, or a step already sampled
        self.next_step = int(step)
        return True

    _STATE = ("next_step", "transmissions", "samples_sent", "retries", "sequence",
              "awaiting_ack", "last_step", "dropped", "sleeps_refused", "last_sample_step")

    def snapshot(self) -> dict:
        """What to keep across a restart (the counters and the unacknowledged samples: a
        CGM keeps its readings in non-volatile memory)."""
        state = {k: getattr(self, k) for k in self._STATE}
        state["buffer"] = [[s.step, s.glucose_mg_dl, s.quality] for s in self.buffer]
        state["sent_steps"] = sorted(self.sent_steps)
        return state

    def restore(self, state: dict) -> None:
        """Restore what :meth:`snapshot` saved (missing keys keep their defaults)."""
        for k in self._STATE:
            if k in state:
                setattr(self, k, state[k])
        if "buffer" in state:
            self.buffer = [Sample(int(a), float(b), int(c)) for a, b, c in state["buffer"]]
            self.sent_steps = set(state.get("sent_steps", []))

    def on_request(self, acknowledged: int, next_step: int) -> str | None:
        """The controller's request; returns a rejection reason or None if accepted (a sleep
        beyond ``max_sleep`` is accepted capped; see :attr:`sleeps_refused`)."""
        if self.awaiting_ack is None or acknowledged != self.awaiting_ack:
            return Reason(f"acknowledges sequence {acknowledged}, expected {self.awaiting_ack}",
                          "unexpected_ack")
        if next_step <= self.last_step:
            return Reason(f"next transmission step {next_step} is not after {self.last_step}",
                          "other")
        self.awaiting_ack = None
        if self.max_sleep is not None and next_step - self.last_step > self.max_sleep:
            self.sleeps_refused += 1
            next_step = self.last_step + self.max_sleep
        self.next_step = next_step
        # The acknowledged transmission delivered every sample up to its step.
        self.buffer = [s for s in self.buffer if s.step > self.last_step]
        self.sent_steps = {k for k in self.sent_steps if k > self.last_step}
        return None
