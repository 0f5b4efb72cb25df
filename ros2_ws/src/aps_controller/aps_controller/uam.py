"""Correction bolus for an unannounced meal, seen in the rise of the filtered glucose.

Asked at a decision at step t that has no announced meal (the caller asks only when no meal
bolus was given within the insulin's duration of action: a late rise then is that meal's),
with the filtered glucose ``G_0 .. G_n`` of the last n + 1 steps (``G_n`` now,
n = ``rise_steps``) [mg/dL] and the insulin on board ``IOB`` [U] (:mod:`aps_controller.bolus`:
boluses and temp-basal deviations, signed):

1. **Rise**: ``r = (G_n - G_0) / n`` and the recent rise ``r' = (G_n - G_{n-m}) / m``
   (m = ``recent_steps``) [mg/dL per step]. A meal is suspected when ``G_n >= above_mg_dl``,
   ``r >= rise_mg_dl_per_step`` and ``r' >= rise_mg_dl_per_step`` (a rise that has stopped
   is near the meal's peak: insulin given there meets no carbohydrate), and the last
   correction was at least ``gap_steps`` ago; otherwise no bolus.
2. **Projected glucose** ``P = min(G_n + min(r, r') · project_steps / 2, cap_mg_dl)
   - CF · max(IOB, 0)``: the rise goes on, slowing linearly to zero over ``project_steps``
   steps (the carbohydrate still to come), capped at ``cap_mg_dl`` (above it the UVa/Padova
   kidney excretes glucose, and insulin dosed for it took children below 54 mg/dL hours
   later); the insulin on board still lowers glucose by CF per unit (what stops stacking:
   a correction already given counts against the next).
3. **Insulin required** ``R = (P - target_mg_dl) / CF`` [U].
4. **Bolus** ``B = f · fraction · R`` (f: the bolus calculator's dose factor), at most
   ``max_iob_u - IOB`` (insulin on board at or above ``max_iob_u`` blocks it); 0 when
   B <= 0; then the largest amount not above it the pump can deliver in one 5-min step (its
   increments, rounded down, and ``max_bolus``).

CF here is the larger of the patient's CF and the identified insulin channel's largest drop
per unit (:func:`insulin_drop_per_u`): for the children the model's drop is 1.5-3.7 times the
CF of simglucose's table, and a correction by that CF overdosed them. ``max_iob_u`` is the
smaller of the insulin of ``max_iob_carbs_g`` grams at the patient's CR (an ordinary large
meal's bolus: the corrections of one unannounced meal never put more insulin on board than that
meal's bolus would have) and ``max_iob_tdi`` of the patient's total daily insulin (without it,
CGM drift read as a rise at 150-190 mg/dL put 8 U on board of adult#009, whose CR and CF
overdose it, and it went below 54 mg/dL under the periodic and adaptive policies). Pure Python; :class:`aps_controller.clinical_loop.ClinicalLoop` calls
:meth:`UamCorrection.bolus`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

STEP_MIN = 5.0


@dataclass(frozen=True)
class UamSettings:
    """Tuning of :class:`UamCorrection` (step numbers of the module docstring)."""

    rise_steps: int = 6  # step 1: the rise over 30 min
    recent_steps: int = 3  # step 1: the recent rise over 15 min
    above_mg_dl: float = 140.0  # step 1
    rise_mg_dl_per_step: float = 1.5  # step 1 (0.3 mg/dL/min)
    gap_steps: int = 3  # step 1
    project_steps: int = 18  # step 2 (1.5 h)
    cap_mg_dl: float = 250.0  # step 2
    target_mg_dl: float = 120.0  # step 3
    fraction: float = 1.0  # step 4
    max_iob_carbs_g: float = 60.0  # step 4
    max_iob_tdi: float = 0.09  # step 4
    #: The smallest correction [U] whose nadir teaches the dose factor (bolus step 6).
    learn_min_u: float = 1.0


def insulin_drop_per_u(k: float, p1: float, p2: float) -> float:
    """The largest glucose drop [mg/dL] of the identified insulin channel
    ``K z^-3 / ((1 - p1 z^-1)(1 - p2 z^-1)^2)`` (input U/h above basal) after 1 U
    (12 U/h for one 5-min step); 0 for a channel that does not lower glucose."""
    a1, a2, a3 = p1 + 2 * p2, -(2 * p1 * p2 + p2 * p2), p1 * p2 * p2
    y = [0.0, 0.0, 0.0]
    low = 0.0
    for t in range(3, 1000):
        y.append(a1 * y[-1] + a2 * y[-2] + a3 * y[-3] + (12.0 * k if t == 3 else 0.0))
        low = min(low, y[-1])
    return -low


class UamCorrection:
    """Steps 1-4 of the module docstring for one patient."""

    def __init__(self, cr_g_per_u: float, cf_mg_dl_per_u: float, pump=None,
                 settings: UamSettings | None = None, tdi_u_per_day: float = math.inf) -> None:
        if not (cr_g_per_u > 0 and cf_mg_dl_per_u > 0):
            raise ValueError("CR and CF must be > 0")
        self.cfg = settings or UamSettings()
        if not 1 <= self.cfg.recent_steps <= self.cfg.rise_steps:
            raise ValueError("need 1 <= recent_steps <= rise_steps")
        self.cr, self.cf, self.pump = float(cr_g_per_u), float(cf_mg_dl_per_u), pump
        self.max_iob_u = min(self.cfg.max_iob_carbs_g / self.cr,
                             self.cfg.max_iob_tdi * float(tdi_u_per_day))
        self._last_step = -10 ** 9

    def rises(self, recent: Sequence[float]) -> tuple[float, float] | None:
        """Step 1's (r, r') [mg/dL per step] from ``recent`` (filtered glucose, oldest first),
        or None with too short a history."""
        n, m = self.cfg.rise_steps, self.cfg.recent_steps
        if len(recent) <= n:
            return None
        g = float(recent[-1])
        return (g - float(recent[-1 - n])) / n, (g - float(recent[-1 - m])) / m

    def required(self, glucose: float, rise: float, iob: float) -> float:
        """Steps 2-3: the insulin [U] that brings the projected glucose to the target (may be
        negative)."""
        c = self.cfg
        projected = (min(glucose + max(rise, 0.0) * c.project_steps / 2.0, c.cap_mg_dl)
                     - self.cf * max(iob, 0.0))
        return (projected - c.target_mg_dl) / self.cf

    def bolus(self, step: int, recent: Sequence[float], iob: float,
              factor: float = 1.0) -> float:
        """The correction [U] at ``step`` (steps 1-4), recorded as given when > 0."""
        c = self.cfg
        rs = self.rises(recent)
        if rs is None or step - self._last_step < c.gap_steps:
            return 0.0
        g = float(recent[-1])
        if not (math.isfinite(g) and g >= c.above_mg_dl and min(rs) >= c.rise_mg_dl_per_step):
            return 0.0
        units = factor * c.fraction * self.required(g, min(rs), iob)
        units = min(units, self.max_iob_u - iob)
        if not units > 0.0:
            return 0.0
        if self.pump is not None:  # rounded down: never above the bound
            units = self.pump.bolus_units_at_most(units, STEP_MIN)
        if units > 0.0:
            self._last_step = step
        return float(units)
