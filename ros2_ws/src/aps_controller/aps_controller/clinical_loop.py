"""The clinical controller's side of the loop: what it does with each CGM sample, each delivery
report and each meal announcement. One object, used by the graph's controller node
(:mod:`aps_controller.controller_node`) and by the in-process study (``aps-study``), so both run
the same logic.

1. **Advance** over every finished step k: the delivered temp-basal deviation u_k [U/h above
   basal] and bolus rate b_k [U/min], with the CGM sample y(k+1) [mg/dL], update the robust
   state z (:class:`~aps_controller.clinical_model.RobustState`, the paper's guarantee), the
   predictor x̂ (insulin and announced carbohydrate on board) and the bolus calculator's insulin
   on board. Samples come in transmissions (backfilled), so a transmission first advances over
   every step up to its newest sample (:meth:`ClinicalLoop.catch_up`, from what was received:
   a lost delivery report is the plan the pump was given, a sample never sent the last one
   held; the in-process study feeds the same inbox, where nothing is lost).
2. **Due**: a transmission is due at the step the last decision asked for, or at a step with an
   announced meal (the patient's announcement wakes the loop; the carbohydrate itself never
   passes through the CGM).
3. **Bolus**: an announced meal gets a bolus from the patient's CR and CF, minus insulin on
   board, times the patient's run-to-run dose factor (learnt from the filtered glucose's
   nadir after earlier meal boluses), within the pump's bolus limits and increments
   (:mod:`aps_controller.bolus`); its correction uses the lower of the CGM now and the
   predictor's glucose in 30 min (so a falling glucose gets less insulin). Without an
   announcement and with no meal bolus within the insulin's duration of action (a late rise
   then is that meal's), a rise that looks like an unannounced meal gets a correction bolus,
   by the patient's mode (``meals_announced``):

   * a patient who announces meals (hybrid closed loop, the default): when the filtered
     glucose is above 180 mg/dL, up by 30 mg/dL in 30 min, and no such correction was given
     for 3 h, 30 % of the calculator's correction (IOB-aware, dose factor included; it does not
     teach the dose factor);
   * a patient who does not (fully closed loop): :mod:`aps_controller.uam` (a rise over 30
     and 15 min, projected 1.5 h on and capped, minus the insulin on board; a fraction of the
     insulin that brings it to the target, within a per-patient bound on insulin on board;
     dose factor included), at every decision; a correction of at least ``learn_min_u``
     teaches the dose factor as a meal bolus does.
4. **Plan**: :meth:`aps_controller.clinical_decision.ClinicalController.decide` plans the temp-basal
   deviations over its long horizon, robust for the first τ steps, knowing the bolus and the
   announced carbohydrate of this step; it sets the next transmission.
   Every bolus, whatever asked for it, is then held to the patient's limits independent of
   the announcer (:class:`aps_common.insulin.BolusLimits`: at most a fraction of TDI per
   bolus, and never above an insulin-on-board ceiling), rounded down to the pump's
   increments; a bolus cut so is counted (``bolus_limited``).
5. The plan and the bolus go to the pump, which reports what it delivered (quantized): that,
   not the plan, is what step 1 advances with. The pump holds its own boluses to the same
   limits on what it delivered (:mod:`aps_pump.bolus_guard`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from aps_common.insulin import TOL_U, BolusLimits

from .bolus import DIA_MIN, BolusCalculator
from .clinical_decision import ClinicalController, ClinicalSettings
from .clinical_model import PatientDesign, Predictor, RobustState
from .uam import UamCorrection, UamSettings, insulin_drop_per_u

#: Unannounced-meal correction of a patient who announces meals (step 3): glucose above
#: [mg/dL], rise [mg/dL] over steps, no such correction within UAM_GAP_STEPS nor a meal bolus
#: within UAM_MEAL_GAP_STEPS (DIA, for both modes), and the fraction of the calculator's
#: correction given.
UAM_ABOVE_MG_DL = 180.0
UAM_RISE_MG_DL = 30.0
UAM_RISE_STEPS = 6
UAM_GAP_STEPS = 36
UAM_MEAL_GAP_STEPS = math.ceil(DIA_MIN / 5.0)
UAM_FRACTION = 0.3

def load_clinical(path: str | Path):
    """(PatientDesign, C∞, α) of a design file: C∞ and α recomputed with aps-offline, α capped
    by the file's ``design.alpha_cap`` (:func:`aps_offline.design.load_design`)."""
    from aps_offline.design import load_design

    des = PatientDesign.load(path)
    d = load_design(path)
    return des, d.C.minimal(), d.alpha


@dataclass(frozen=True)
class ClinicalPlan:
    """A decision at ``step``: temp-basal deviations [U/h] from ``step`` on, the bolus [U] to
    give at ``step``, the next transmission, and the controller's status."""

    step: int
    inputs: np.ndarray
    bolus_u: float
    next_transmission_step: int
    inside_invariant: bool
    status: str
    solve_time_s: float
    #: ``+guard`` policies: the CGM interval [mg/dL] of each step step+1 .. next-1 of the
    #: sleep (:mod:`aps_cgm.guard`); empty otherwise.
    tube: tuple[tuple[float, float], ...] = ()


class ClinicalLoop:
    """Steps 1-5 of the module docstring for one patient."""

    def __init__(self, des: PatientDesign, C, alpha: int, policy: str | None,
                 cgm0: float | None = None, settings: ClinicalSettings | None = None,
                 pump=None, meals_announced: bool = True,
                 uam: UamSettings | None = None) -> None:
        """``policy`` None: no controller (steps 1 and 3 only: the states a reference
        controller's run is judged on). ``cgm0``: the first sample (else :meth:`start`
        with it before anything else). ``meals_announced``: the patient's mode of step 3;
        ``uam``: tuning of the unannounced-meal correction of a patient who does not."""
        self.des, self.C = des, C
        self.ctrl = (ClinicalController(des, C, alpha, policy, settings)
                     if policy is not None else None)
        self.pump = pump
        self.calc = BolusCalculator(des.cr, des.cf, pump)
        self.limits = BolusLimits.for_patient(des.tdi_u_per_day)
        #: Boluses cut by the limits, and the insulin [U] they took off.
        self.bolus_limited = 0
        self.bolus_cut_u = 0.0
        # The unannounced-meal correction doses by the larger of the CF and the identified
        # model's drop per unit (see aps_controller.uam).
        cf = max(des.cf, insulin_drop_per_u(des.K, des.p1, des.p2))
        self.uam = UamCorrection(des.cr, cf, pump, uam or UamSettings(), des.tdi_u_per_day)
        self.meals_announced = bool(meals_announced)
        self.zst: RobustState | None = None
        self.pred: Predictor | None = None
        if cgm0 is not None:
            self.start(cgm0)
        self.basal = des.basal_u_per_h / 60.0  # U/min
        #: Announced carbohydrate [g] by step (the patient's count, not the true amount).
        self.announced: dict[int, float] = {}
        self.next_transmission_step = 0
        #: The step whose CGM sample the states have taken last.
        self.step = 0
        #: Filtered glucose of the last steps the unannounced-meal rise is measured over;
        #: the steps of the last (announcing patient's) unannounced-meal correction and of
        #: the last meal bolus.
        self._recent: deque[float] = deque(
            maxlen=max(UAM_RISE_STEPS, self.uam.cfg.rise_steps) + 1)
        self._last_uam_step = self._last_meal_step = -10 ** 9
        #: What the loop received, by step, for :meth:`catch_up`: CGM samples [mg/dL], the
        #: pump's reported and planned rates (basal channel, bolus channel) [U/min].
        self.samples: dict[int, float] = {}
        self.deliveries: dict[int, tuple[float, float]] = {}
        self._planned: dict[int, tuple[float, float]] = {}
        #: Steps advanced with an assumed input (report lost) or a held sample (none sent).
        self.assumed_inputs = 0
        self.held_samples = 0

    def start(self, cgm0: float) -> None:
        """The states from the first CGM sample (step 0): steady state on basal assumed."""
        self.zst = RobustState(self.des, cgm0)
        self.pred = Predictor(self.des, cgm0)

    @property
    def z(self) -> np.ndarray:
        """The robust state (e, r) [mg/dL]."""
        return self.zst.z

    def announce(self, step: int, carbs_g: float) -> None:
        """A meal announced for ``step`` (several in one step add up)."""
        if not (np.isfinite(carbs_g) and carbs_g >= 0):
            raise ValueError(f"announced carbohydrate must be >= 0 g, got {carbs_g}")
        self.announced[int(step)] = self.announced.get(int(step), 0.0) + float(carbs_g)

    def due(self, step: int) -> bool:
        """Step 2: is a decision due at ``step``?"""
        return step >= self.next_transmission_step or step in self.announced

    def advance(self, rate_basal_u_per_min: float, rate_bolus_u_per_min: float,
                cgm_next: float) -> float:
        """Step 1 for the step just finished (``self.step``): what the pump delivered in it
        (absolute basal rate and bolus rate, U/min) and the CGM sample of the next step.
        Returns the realized disturbance w of the robust system [mg/dL]."""
        k = self.step
        rate = rate_basal_u_per_min + rate_bolus_u_per_min
        w = self.zst.update((rate_basal_u_per_min - self.basal) * 60.0, cgm_next)
        self.pred.update((rate - self.basal) * 60.0, self.announced.get(k, 0.0), cgm_next)
        g = self.pred.glucose()
        self.calc.record((rate - self.basal) * 5.0, g)
        self._recent.append(g)
        self.step = k + 1
        return w

    def pump_rates(self, temp_u_per_h: float, bolus_u: float,
                   minutes: float = 5.0) -> tuple[float, float]:
        """The rates [U/min] (basal channel, bolus channel) of a temp basal [U/h above basal]
        and a bolus [U] given over ``minutes``."""
        return self.basal + temp_u_per_h / 60.0, bolus_u / minutes

    def add_sample(self, step: int, mg_dl: float) -> None:
        """A CGM sample (a resent one keeps the first; one the states have passed is dropped)."""
        if step >= self.step:
            self.samples.setdefault(step, mg_dl)

    def delivered(self, step: int, rate_basal_u_per_min: float,
                  rate_bolus_u_per_min: float) -> None:
        """What the pump reported it delivered at ``step``."""
        self.deliveries[step] = (rate_basal_u_per_min, rate_bolus_u_per_min)

    def planned(self, step: int, rate_basal_u_per_min: float,
                rate_bolus_u_per_min: float) -> None:
        """What the pump was given for ``step``: assumed delivered if its report is lost."""
        self._planned[step] = (rate_basal_u_per_min, rate_bolus_u_per_min)

    def catch_up(self, t: int) -> list[float]:
        """Step 1 over every step before ``t`` from what was received (the states start from
        sample 0 if they have not): a lost delivery report is the plan the pump was given
        (counted in ``assumed_inputs``), a sample never sent (backfill overflow) the last one
        held (``held_samples``). Returns the realized disturbances w of those steps."""
        if self.zst is None:
            self.start(self.samples[0])
        out = []
        while self.step < t:
            k = self.step
            d = self.deliveries.pop(k, None)
            if d is None:
                d = self._planned.get(k, (self.basal, 0.0))
                self.assumed_inputs += 1
            y = self.samples.get(k + 1)
            if y is None:
                y = self.samples[max(s for s in self.samples if s <= k)]
                self.held_samples += 1
            out.append(self.advance(d[0], d[1], y))
            self._planned.pop(k, None)
        for old in [s for s in self.samples if s < t]:
            del self.samples[old]
        self.forget_before(t)
        return out

    def decide(self, step: int, cgm: float) -> ClinicalPlan:
        """Steps 3-4 at ``step`` with glucose ``cgm`` (the states must have advanced to it)."""
        if self.ctrl is None:
            raise ValueError("this loop has no controller (policy None)")
        if step != self.step:
            raise ValueError(f"decision at step {step} but the states are at step {self.step}")
        carbs = self.announced.get(step, 0.0)
        bolus = 0.0
        if step in self.announced:
            # Dose for the lower of the glucose now and the one predicted in 30 min (insulin
            # and carbohydrate on board, the trend): a falling glucose gets less insulin,
            # a rising one no more than now.
            g30 = float(self.ctrl.predicted(self.pred.x, np.zeros(6))[-1])
            bolus = self.calc.bolus(carbs, min(cgm, g30))
        elif self.meals_announced:
            if self.unannounced_meal(step):
                # A fraction of the correction only: the rise may be near the meal's peak, and
                # a larger one (50 %) took children below 54 mg/dL in unannounced runs.
                bolus = UAM_FRACTION * self.calc.bolus(0.0, self.pred.glucose())
                if bolus > 0.0:
                    self._last_uam_step = step
        elif step - self._last_meal_step >= UAM_MEAL_GAP_STEPS:
            bolus = self.limit_bolus(
                self.uam.bolus(step, self._recent, self.calc.iob(), self.calc.factor))
            if bolus >= self.uam.cfg.learn_min_u:
                # Its nadir teaches the dose factor as a meal bolus's does (a smaller one
                # leaves the open window to the larger correction before it).
                self.calc.meal_bolus_given(bolus)
        bolus = self.limit_bolus(bolus)  # (a no-op on one already limited)
        if step in self.announced:
            self.calc.meal_bolus_given(bolus)
            if bolus > 0.0:
                self._last_meal_step = step
        d = self.ctrl.decide(step, self.zst.z, self.pred.x, (12.0 * bolus, carbs))
        self.next_transmission_step = d.next_transmission_step
        u = np.asarray(d.inputs[:, 0], dtype=float)
        tube = self.tube(u, d.horizon) if self.ctrl.guard else ()
        return ClinicalPlan(step, u, float(bolus), d.next_transmission_step,
                            d.inside_invariant, d.status, d.solve_time_s, tube)

    def tube(self, u: np.ndarray, horizon: int) -> tuple[tuple[float, float], ...]:
        """The guard's CGM intervals of the steps 1 .. horizon-1 after now: the insulin
        effect e advanced with the plan as the pump delivers it (its increments), each
        step's interval from :meth:`ClinicalController.cgm_interval`."""
        e, out = self.zst.e, []
        for k in range(horizon - 1):
            uk = float(u[k]) if k < len(u) else 0.0
            if self.pump is not None:
                uk = (self.pump.basal(self.basal + uk / 60.0) - self.basal) * 60.0
            e = self.des.pe * e + self.des.ke * uk
            out.append(self.ctrl.cgm_interval(e))
        return tuple(out)

    def wake(self, step: int) -> None:
        """The CGM transmitted at ``step`` before the planned step (its guard): due now."""
        self.next_transmission_step = min(self.next_transmission_step, int(step))

    def limit_bolus(self, units: float) -> float:
        """Step 4's limits on a bolus of ``units`` [U] (what is left, pump-deliverable)."""
        allowed = self.limits.allowed(units, self.calc.iob())
        if allowed >= units - TOL_U:
            return units
        if self.calc.pump is not None:
            allowed = self.calc.pump.bolus_units_at_most(allowed)
        self.bolus_limited += 1
        self.bolus_cut_u += units - allowed
        return allowed

    def unannounced_meal(self, step: int) -> bool:
        """Step 3 without an announcement, for a patient who announces meals: does the
        filtered glucose look like an unannounced meal at ``step`` (above UAM_ABOVE_MG_DL,
        risen by more than UAM_RISE_MG_DL over the last UAM_RISE_STEPS steps, no such
        correction within UAM_GAP_STEPS, no meal bolus within UAM_MEAL_GAP_STEPS)?"""
        if (step - self._last_uam_step < UAM_GAP_STEPS
                or step - self._last_meal_step < UAM_MEAL_GAP_STEPS
                or len(self._recent) <= UAM_RISE_STEPS):
            return False
        return (self._recent[-1] > UAM_ABOVE_MG_DL
                and self._recent[-1] - self._recent[-1 - UAM_RISE_STEPS] > UAM_RISE_MG_DL)

    def forget_before(self, step: int) -> None:
        """Drop announcements of steps before ``step`` (bounded memory on long runs)."""
        for k in [k for k in self.announced if k < step]:
            del self.announced[k]
