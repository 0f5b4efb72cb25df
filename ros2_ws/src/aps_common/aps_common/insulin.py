"""Insulin on board and the bolus limits no announcement can exceed (plain Python, no ROS).

One implementation for the controller's bolus calculator (:mod:`aps_controller.bolus`) and
the pump's own guard (:mod:`aps_pump.bolus_guard`), so both count insulin on board alike:

1. **Insulin on board** [U]: every dose above basal (bolus and temp-basal deviation, U per
   5-min step, signed) weighted by the fraction still to act,
   ``IOB = Σ_s dose_s · f((t - s) · 5 min)``, with the exponential insulin-action curve of
   OpenAPS/Loop (duration of action DIA = 6 h, peak 75 min, :func:`iob_fraction`).
2. **Limits** (:class:`BolusLimits`, per patient from the total daily insulin TDI [U/day]):
   one bolus is at most ``MAX_BOLUS_TDI · TDI`` (a limit per announcement: however many
   grams are announced), and a bolus never brings the insulin on board above
   ``MAX_IOB_TDI · TDI`` (a ceiling: however many announcements come). Both fractions sit
   above the largest bolus and the largest insulin on board after a bolus that any of the 30
   patients' genuine runs asks for (``bench/bench_bolus_limits.py`` measures them with the
   limits off and prints the margins; ``bench/results/bolus_limits.json``), so they do not
   touch a genuine dose, while 200 g announced every half hour (the attack of issue 19) is
   held to the ceiling. The ceiling bounds an attack by a compromised announcer; it does not
   make one harmless (insulin up to the ceiling, again as it decays, is still an overdose):
   the announcer's key is the defence, the limits the backstop.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

#: Duration of insulin action [min] and peak activity [min] (OpenAPS "rapid-acting" curve).
DIA_MIN = 360.0
PEAK_MIN = 75.0
STEP_MIN = 5.0
#: Step 2: the largest bolus and the highest insulin on board a bolus may bring it to,
#: as fractions of the patient's total daily insulin.
MAX_BOLUS_TDI = 0.50
MAX_IOB_TDI = 0.60
#: Rounding slack [U] before a bolus counts as over a limit (far below any pump's increment,
#: 0.05 U for simglucose's): a bolus the controller limited is not cut again by the pump for
#: a last-bit difference.
TOL_U = 1e-9


def iob_fraction(t_min: float, dia: float = DIA_MIN, peak: float = PEAK_MIN) -> float:
    """Fraction of a dose still on board ``t_min`` minutes after it (exponential curve).

    With ``τ = tp (1 - tp/td) / (1 - 2 tp/td)``, ``a = 2τ/td``,
    ``S = 1 / (1 - a + (1 + a) e^{-td/τ})``:
    ``f(t) = 1 - S (1 - a) ((t² / (τ td (1 - a)) - t/τ - 1) e^{-t/τ} + 1)`` for 0 ≤ t ≤ td,
    1 before the dose, 0 after td.
    """
    if t_min <= 0:
        return 1.0
    if t_min >= dia:
        return 0.0
    tau = peak * (1 - peak / dia) / (1 - 2 * peak / dia)
    a = 2 * tau / dia
    s = 1 / (1 - a + (1 + a) * math.exp(-dia / tau))
    return 1 - s * (1 - a) * ((t_min ** 2 / (tau * dia * (1 - a)) - t_min / tau - 1)
                              * math.exp(-t_min / tau) + 1)


class InsulinOnBoard:
    """Step 1: the doses of the last DIA, one per 5-min step, newest first."""

    def __init__(self, dia_min: float = DIA_MIN, peak_min: float = PEAK_MIN) -> None:
        n = math.ceil(dia_min / STEP_MIN)
        # weights[k]: fraction on board k+1 steps after a dose given at a step's start.
        self._w = np.array([iob_fraction((k + 1) * STEP_MIN, dia_min, peak_min)
                            for k in range(n)])
        self._doses: deque[float] = deque([0.0] * n, maxlen=n)

    def record(self, units_above_basal: float) -> None:
        """The insulin [U] delivered above basal in the step just finished (signed)."""
        self._doses.appendleft(float(units_above_basal))

    def iob(self) -> float:
        """Insulin on board [U] now (after the recorded steps)."""
        return float(np.dot(self._w, np.fromiter(self._doses, float, len(self._w))))


@dataclass(frozen=True)
class BolusLimits:
    """Step 2: the largest bolus [U] and the insulin-on-board ceiling [U] of one patient."""

    max_bolus_u: float
    max_iob_u: float

    @classmethod
    def for_patient(cls, tdi_u_per_day: float) -> BolusLimits:
        """The limits of a patient with total daily insulin ``tdi_u_per_day`` [U/day]
        (inf: a design without one, no limits; ``aps-design identify`` always writes it)."""
        tdi = float(tdi_u_per_day)
        if not tdi > 0:
            raise ValueError(f"total daily insulin must be > 0, got {tdi_u_per_day}")
        return cls(MAX_BOLUS_TDI * tdi, MAX_IOB_TDI * tdi)

    def allowed(self, units: float, iob_u: float) -> float:
        """The part of a requested bolus of ``units`` [U] the limits allow with ``iob_u`` [U]
        on board (0 at or above the ceiling)."""
        return max(0.0, min(float(units), self.max_bolus_u, self.max_iob_u - float(iob_u)))
