"""The controller's view of the patient: glucose samples and delivered inputs, merged and
checked, feeding the state estimator (plain Python, no ROS).

1. **Samples** arrive in transmissions (backfill: a transmission repeats every sample since
   the last acknowledged one). :func:`check_samples` refuses a transmission that is empty,
   non-finite, not strictly increasing in step, or not ending at its own step; a resent
   sample must carry the value received before (else: refused). If the newest sample is
   outside what a CGM can report (:func:`implausible`) no decision is taken on it; an older
   one must not poison every later retry that backfills it.
2. **Inputs** come from the pump's delivery reports. When the report of a step is missing
   the input is assumed: the pump published nothing (it was down; the infusion then is
   basal, u = 0) or the report was lost on the link (the scheduled input, from the last
   plan covering that step; basal when none does). Assumed inputs are counted.
3. **Estimate** at step t: the estimator is advanced one step at a time up to t, each step
   with its sample (None if the CGM could not backfill it) and its input.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from aps_common.reasons import Reason
from aps_offline.system import System
from aps_offline.system import glucose_deviation as deviation

from .estimator import StateEstimator

#: How many consumed samples are kept to check resent ones against (the CGM's backfill bound).
CONSUMED_KEPT = 288
#: Glucose a CGM can report at all [mg/dL]; anything outside is not a reading.
PLAUSIBLE_MG_DL = (0.0, 1000.0)


def implausible(samples: Sequence[tuple[int, float]],
                glucose_range: tuple[float, float] = PLAUSIBLE_MG_DL) -> list[int]:
    """Steps of the (finite) samples outside what a CGM can report."""
    lo, hi = glucose_range
    return [k for k, g in samples if not lo <= g <= hi]


def range_reason(g: float, glucose_range: tuple[float, float] = PLAUSIBLE_MG_DL) -> str:
    """The refusal text of an implausible sample."""
    return Reason(f"glucose {g:g} mg/dL outside the sensor range [{glucose_range[0]:g}, "
                  f"{glucose_range[1]:g}]", "glucose_out_of_range")


def check_samples(samples: Sequence[tuple[int, float]], step: int) -> str | None:
    """Why a transmission's samples ((step, glucose mg/dL), oldest first) are unreadable —
    empty, non-finite, out of order, not ending at its step — or None."""
    if not samples:
        return Reason("no samples", "no_samples")
    prev = None
    for k, g in samples:
        if not math.isfinite(g):
            return Reason(f"non-finite value in the sample of step {k}", "non_finite")
        if prev is not None and k <= prev:
            return Reason(f"sample steps out of order ({k} after {prev})", "samples_out_of_order")
        prev = k
    if samples[-1][0] != step:
        return Reason(f"last sample is of step {samples[-1][0]}, the transmission of step {step}",
                      "wrong_last_sample")
    return None


class Observer:
    """Samples, deliveries and plans in; the state estimate at a step out."""

    def __init__(self, system: System, estimator: StateEstimator,
                 record: bool = False) -> None:
        self.system, self.estimator = system, estimator
        #: with ``record``: the estimate of every step it passed through (studies, tests)
        self.history: dict[int, np.ndarray] | None = {} if record else None
        self.samples: dict[int, float] = {}
        self.consumed: dict[int, float] = {}  # samples already in the estimate (bounded)
        self.delivered: dict[int, np.ndarray] = {}
        self.not_delivered: set[int] = set()
        self.planned: dict[int, np.ndarray] = {}
        self.duplicates = 0

    def add_samples(self, samples: Sequence[tuple[int, float]]) -> str | None:
        """Merge a checked transmission's samples; a refusal reason if a resent sample
        conflicts with the one received before (then nothing is merged)."""
        fresh = []
        for k, g in samples:
            if k <= self.estimator.step or k in self.samples:
                known = self.samples.get(k, self.consumed.get(k))
                if known is not None and known != g:
                    return Reason(f"sample of step {k} ({g:g} mg/dL) conflicts with the one "
                                  f"received before ({known:g})", "conflicting_sample")
                self.duplicates += 1
                continue
            fresh.append((k, g))
        self.samples.update(fresh)
        return None

    def add_delivery(self, step: int, u: Sequence[float]) -> None:
        """The pump's report of the input delivered at ``step``."""
        self.delivered[int(step)] = np.asarray(u, dtype=float).reshape(self.system.m)

    def mark_not_delivered(self, step: int) -> None:
        """The pump published nothing for ``step`` (it was down): the infusion was basal."""
        self.not_delivered.add(int(step))

    def add_plan(self, start_step: int, inputs: np.ndarray) -> None:
        """A plan sent to the pump: inputs (k, m) for steps start_step .. start_step + k - 1."""
        for j, u in enumerate(np.asarray(inputs, dtype=float).reshape(-1, self.system.m)):
            self.planned[int(start_step) + j] = u

    def input_at(self, step: int) -> tuple[np.ndarray, bool]:
        """(u, assumed) for ``step``: reported, else basal if not delivered, else planned."""
        if step in self.delivered:
            return self.delivered[step], False
        if step in self.not_delivered:
            return np.zeros(self.system.m), True
        return self.planned.get(step, np.zeros(self.system.m)), True

    def estimate(self, step: int) -> np.ndarray:
        """x̂(step): the estimator advanced through every step up to ``step``."""
        est = self.estimator
        if step < est.step:
            raise ValueError(f"estimate of step {step} asked after step {est.step}")
        x = est.x
        while est.step < step:
            k = est.step + 1
            g = self.samples.pop(k, None)
            y = None if g is None else deviation(g)
            if g is not None:
                self.consumed[k] = g
                self.consumed.pop(k - CONSUMED_KEPT, None)
            if est.x is None:
                x = est.update(y)
                if self.history is not None:
                    self.history[k] = np.asarray(x, dtype=float).copy()
                continue
            u, assumed = self.input_at(k - 1)
            x = est.update(y, u, assumed)
            if self.history is not None:
                self.history[k] = np.asarray(x, dtype=float).copy()
            # Bounded memory: what is behind the estimate is no longer needed.
            self.delivered.pop(k - 1, None)
            self.planned.pop(k - 1, None)
            self.not_delivered.discard(k - 1)
        return np.asarray(x, dtype=float).copy()

    def snapshot(self) -> dict:
        """What to keep across a controller restart."""
        return {"estimator": self.estimator.snapshot(),
                "samples": {str(k): g for k, g in self.samples.items()},
                "consumed": {str(k): g for k, g in self.consumed.items()},
                "delivered": {str(k): u.tolist() for k, u in self.delivered.items()},
                "planned": {str(k): u.tolist() for k, u in self.planned.items()},
                "not_delivered": sorted(self.not_delivered)}

    def restore(self, s: dict) -> None:
        """Restore a :meth:`snapshot`."""
        if not s:
            return
        self.estimator.restore(s.get("estimator", {}))
        self.samples = {int(k): float(g) for k, g in s.get("samples", {}).items()}
        self.consumed = {int(k): float(g) for k, g in s.get("consumed", {}).items()}
        self.delivered = {int(k): np.asarray(u, dtype=float)
                          for k, u in s.get("delivered", {}).items()}
        self.planned = {int(k): np.asarray(u, dtype=float)
                        for k, u in s.get("planned", {}).items()}
        self.not_delivered = {int(k) for k in s.get("not_delivered", [])}
