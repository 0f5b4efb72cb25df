"""Meal bolus from an announced meal, insulin-on-board aware (a standard bolus calculator).

At an announcement of ``carbs`` grams at step t with CGM glucose G [mg/dL]:

1. **Meal insulin** ``M = carbs / CR`` [U] (CR: the patient's carbohydrate ratio, g/U).
2. **Insulin on board** ``IOB`` [U]: every earlier bolus and every temp-basal deviation from
   basal (U above basal per step, signed) weighted by the fraction still to act,
   ``IOB = Σ_s dose_s · f((t - s) · 5 min)``, with the exponential insulin-action curve of
   OpenAPS/Loop (duration of action DIA = 6 h, peak 75 min, :func:`iob_fraction`).
3. **Correction** [U] (CF: correction factor, mg/dL per U), with simglucose's BBController
   thresholds: above 150 mg/dL ``K = max(0, (G - 140) / CF - max(IOB, 0))`` (the positive IOB
   reduces it); below 100 mg/dL a reverse correction ``K = (G - 100) / CF < 0`` (less meal
   insulin when low); otherwise 0.
4. **Bolus** ``B = max(0, M + K)``, then what the pump can deliver in one 5-min step
   (:meth:`aps_pump.pump_model.PumpModel.bolus_units`: its increments and ``max_bolus``).
5. The bolus goes to the pump with the step's basal/temp-basal plan; it is recorded in the IOB.

Pure Python; the controller node and the in-process study call :class:`BolusCalculator`.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

#: Duration of insulin action [min] and peak activity [min] (OpenAPS "rapid-acting" curve).
DIA_MIN = 360.0
PEAK_MIN = 75.0
#: Correction target and threshold, reverse-correction level [mg/dL].
TARGET_MG_DL = 140.0
CORRECT_ABOVE_MG_DL = 150.0
REVERSE_BELOW_MG_DL = 100.0
STEP_MIN = 5.0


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


class BolusCalculator:
    """IOB bookkeeping and the bolus of one patient (see the module docstring)."""

    def __init__(self, cr_g_per_u: float, cf_mg_dl_per_u: float, pump=None,
                 target_mg_dl: float = TARGET_MG_DL, dia_min: float = DIA_MIN,
                 peak_min: float = PEAK_MIN) -> None:
        if not (cr_g_per_u > 0 and cf_mg_dl_per_u > 0):
            raise ValueError("CR and CF must be > 0")
        self.cr, self.cf, self.target, self.pump = (float(cr_g_per_u), float(cf_mg_dl_per_u),
                                                    float(target_mg_dl), pump)
        n = math.ceil(dia_min / STEP_MIN)
        # weights[k]: fraction on board k+1 steps after a dose given at a step's start.
        self._w = np.array([iob_fraction((k + 1) * STEP_MIN, dia_min, peak_min)
                            for k in range(n)])
        self._doses: deque[float] = deque([0.0] * n, maxlen=n)

    def record(self, units_above_basal: float) -> None:
        """Record the insulin [U] delivered above basal in the step just finished (signed:
        a suspension records minus one step of basal)."""
        self._doses.appendleft(float(units_above_basal))

    def iob(self) -> float:
        """Insulin on board [U] now (after the recorded steps)."""
        return float(np.dot(self._w, np.fromiter(self._doses, float, len(self._w))))

    def bolus(self, carbs_g: float, glucose_mg_dl: float) -> float:
        """The bolus [U] for an announced meal of ``carbs_g`` at CGM glucose ``glucose_mg_dl``
        (steps 1-4 of the module docstring; not yet recorded)."""
        if not (np.isfinite(carbs_g) and carbs_g >= 0 and np.isfinite(glucose_mg_dl)):
            raise ValueError("carbs must be >= 0 and glucose finite")
        meal = carbs_g / self.cr
        corr = 0.0
        if glucose_mg_dl > CORRECT_ABOVE_MG_DL:
            corr = max(0.0, (glucose_mg_dl - self.target) / self.cf - max(self.iob(), 0.0))
        elif glucose_mg_dl < REVERSE_BELOW_MG_DL:
            corr = (glucose_mg_dl - REVERSE_BELOW_MG_DL) / self.cf
        units = max(0.0, meal + corr)
        if self.pump is not None:
            units = self.pump.bolus_units(units, STEP_MIN)
        return units
