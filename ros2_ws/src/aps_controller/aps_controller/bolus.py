"""Meal bolus from an announced meal, insulin-on-board aware (a standard bolus calculator).

At an announcement of ``carbs`` grams at step t with glucose G [mg/dL] (the caller's: the
clinical loop passes the lower of the CGM and the glucose predicted in 30 min):

1. **Meal insulin** ``M = carbs / CR`` [U] (CR: the patient's carbohydrate ratio, g/U).
2. **Insulin on board** ``IOB`` [U]: every earlier bolus and every temp-basal deviation from
   basal (U above basal per step, signed) weighted by the fraction still to act,
   ``IOB = Σ_s dose_s · f((t - s) · 5 min)``, with the exponential insulin-action curve of
   OpenAPS/Loop (duration of action DIA = 6 h, peak 75 min; :mod:`aps_common.insulin`, which
   the pump's own guard uses too).
3. **Correction** [U] (CF: correction factor, mg/dL per U), with simglucose's BBController
   thresholds: above 150 mg/dL ``K = max(0, (G - 140) / CF - max(IOB, 0))`` (the positive IOB
   reduces it); below 100 mg/dL a reverse correction ``K = (G - 100) / CF < 0`` (less meal
   insulin when low); otherwise 0.
4. **Bolus** ``B = f · max(0, M + K)``, then what the pump can deliver in one 5-min step
   (:meth:`aps_common.pump_model.PumpModel.bolus_units`: its increments and ``max_bolus``);
   ``f`` is the patient's dose factor of step 6 (1 until a bolused meal has gone low).
5. The bolus goes to the pump with the step's basal/temp-basal plan; it is recorded in the IOB.
6. **Run-to-run dose factor** (the CR/CF a clinician gave may overdose this patient): after a
   meal bolus ``B`` (>= 1 U, given with ``I`` U on board; the clinical loop passes an
   unannounced meal's correction of >= 1 U here too) the filtered glucose from 1 h to
   the end of insulin action (DIA) is watched, until then or the next meal bolus; a nadir
   ``N`` below 80 mg/dL says the insulin had ``X = (90 - N) / CF`` U too much (90: the
   controller's zone), and ``f ← max(f_min, f · (1 - min(1, X / (B + I))))`` (the whole
   estimated excess, as a fraction of that insulin; f_min = 0.4). f only decreases: a bolus cannot be taken back, while a meal left
   high is the controller's to correct with temp basal (so never more than the prescribed
   dose, and at least 40 % of it).

Pure Python; the controller node and the in-process study call :class:`BolusCalculator`.
"""

from __future__ import annotations

import math

import numpy as np
from aps_common.insulin import (
    DIA_MIN,
    PEAK_MIN,
    STEP_MIN,
    InsulinOnBoard,
    iob_fraction,  # noqa: F401 - re-exported (its callers, tests)
)

#: Correction target and threshold, reverse-correction level [mg/dL].
TARGET_MG_DL = 140.0
CORRECT_ABOVE_MG_DL = 150.0
REVERSE_BELOW_MG_DL = 100.0
#: Run-to-run dose factor (step 6): a nadir below LOW counts, X is measured from NADIR
#: [mg/dL], window [steps after the bolus: 1 h to
#: DIA], lower bound of f, and the smallest bolus [U] whose nadir is attributed to it.
LOW_MG_DL = 80.0
NADIR_MG_DL = 90.0
NADIR_WINDOW_STEPS = (12, math.ceil(DIA_MIN / STEP_MIN))
FACTOR_MIN = 0.4
R2R_MIN_BOLUS_U = 1.0


class BolusCalculator:
    """IOB bookkeeping and the bolus of one patient (see the module docstring)."""

    def __init__(self, cr_g_per_u: float, cf_mg_dl_per_u: float, pump=None,
                 target_mg_dl: float = TARGET_MG_DL, dia_min: float = DIA_MIN,
                 peak_min: float = PEAK_MIN) -> None:
        if not (cr_g_per_u > 0 and cf_mg_dl_per_u > 0):
            raise ValueError("CR and CF must be > 0")
        self.cr, self.cf, self.target, self.pump = (float(cr_g_per_u), float(cf_mg_dl_per_u),
                                                    float(target_mg_dl), pump)
        self._iob = InsulinOnBoard(dia_min, peak_min)
        #: Dose factor f of step 6 and the open meal window: [bolus + IOB U, steps since,
        #: nadir].
        self.factor = 1.0
        self._window: list[float] | None = None

    def record(self, units_above_basal: float, glucose_mg_dl: float | None = None) -> None:
        """Record the insulin [U] delivered above basal in the step just finished (signed:
        a suspension records minus one step of basal) and, if given, the glucose after it
        (the nadir of step 6)."""
        self._iob.record(units_above_basal)
        w = self._window
        if w is None or glucose_mg_dl is None or not np.isfinite(glucose_mg_dl):
            return
        w[1] += 1
        if w[1] >= NADIR_WINDOW_STEPS[0]:
            w[2] = min(w[2], float(glucose_mg_dl))
        if w[1] >= NADIR_WINDOW_STEPS[1]:
            self._close()

    def meal_bolus_given(self, units: float) -> None:
        """A meal bolus of ``units`` [U] went to the pump: close the previous meal's window
        (step 6), open this one's."""
        self._close()
        if units >= R2R_MIN_BOLUS_U:
            # The low is the work of all insulin on board, not of this bolus alone (a snack
            # bolus after a meal's would otherwise take the whole blame).
            self._window = [float(units) + max(self.iob(), 0.0), 0.0, math.inf]

    def _close(self) -> None:
        """Step 6 for the open window (at its end or at the next meal bolus)."""
        w, self._window = self._window, None
        if w is None or not w[2] < LOW_MG_DL:
            return
        excess = (NADIR_MG_DL - w[2]) / self.cf
        self.factor = max(FACTOR_MIN, self.factor * (1.0 - min(1.0, excess / w[0])))

    def iob(self) -> float:
        """Insulin on board [U] now (after the recorded steps)."""
        return self._iob.iob()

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
        units = self.factor * max(0.0, meal + corr)
        if self.pump is not None:
            units = self.pump.bolus_units(units, STEP_MIN)
        return units
