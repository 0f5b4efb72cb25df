"""The clinical decision side of the controller node (a patient's design file as
``system_file``): :class:`aps_controller.clinical_loop.ClinicalLoop` (robust state z,
predictor, bolus, zone QP) on the backfilled samples, the pump's delivery reports and the
meal announcements, with two-channel schedules (temp basal [U/h above basal], bolus [U] at
the first step). Policies ``oref0`` / ``oref1``: OpenAPS's oref0 decides instead
(:mod:`aps_controller.oref_policy`, through this process's Node worker) at every step; the
robust state and the insulin on board are still advanced for the diagnostics.

Parameters it reads (the node's): ``policy``, ``meals`` (``announced``: the patient announces
meals; ``unannounced``: meals are detected from the glucose rise, :mod:`aps_controller.uam`).
Plain Python: the node (:mod:`aps_controller.controller_node`) feeds it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from aps_common.params import ParamError, require_choice
from aps_common.policy import CLINICAL_BASE, OREF_POLICIES, is_clinical
from aps_common.pump_model import PumpModel
from aps_common.reasons import BOLUS_LIMITED, Reason

from .clinical_loop import ClinicalLoop
from .clinical_model import PatientDesign
from .side import Estimate, Event, Outcome


@dataclass(frozen=True)
class OrefDecision:
    """What the diagnostics read of an oref decision (as of a :class:`Decision`)."""

    inside_invariant: bool
    next_transmission_step: int


class ClinicalSide:
    """The clinical controller, or oref, for one patient (see the module docstring)."""

    input_dim = 2
    delivery_history = False

    def __init__(self, p: dict, design: Any, persisted: dict, state_file: Any = None,
                 sample_time_min: float = 5.0) -> None:
        policy = p["policy"]
        if not is_clinical(policy) and policy not in OREF_POLICIES:
            raise ParamError("policy", f"{policy!r} with a design file; expected one of "
                             f"{', '.join(CLINICAL_BASE + OREF_POLICIES)} or fixed-K "
                             "(K = 2..12)")
        if state_file is not None:
            raise ParamError("state_file", "a restarted clinical controller cannot resume yet "
                             "(its predictor state is not persisted); no controller kills with "
                             "a design file")
        des = PatientDesign.load(p["system_file"])
        meals = require_choice(p, "meals", ("announced", "unannounced"))
        pump = PumpModel.named(des.pump)
        try:
            self.loop = ClinicalLoop(des, design.C.minimal(), design.alpha,
                                     None if policy in OREF_POLICIES else policy,
                                     pump=pump, meals_announced=meals == "announced")
        except ValueError as exc:
            raise ParamError("system_file", str(exc)) from None
        self.oref = None
        if policy in OREF_POLICIES:
            from .oref_policy import OrefPolicy
            from .oref_worker import OrefWorkerError

            try:
                self.oref = OrefPolicy(des.basal_u_per_h, des.cf, des.cr, pump,
                                       smb=policy == "oref1")
            except OrefWorkerError as exc:
                raise ParamError("policy", str(exc)) from None
        self.policy, self.design, self.sample_time_min = policy, design, sample_time_min

    def start(self) -> None:
        """Nothing to build after the node's own parameters."""

    @property
    def policy_name(self) -> str:
        """The controller's (canonical) policy, else oref0/oref1."""
        ctrl = self.loop.ctrl
        return ctrl.policy if ctrl is not None else self.policy

    def describe(self) -> str:
        d = self.design
        return (f"clinical controller for {self.loop.des.patient}: policy {self.policy}, "
                f"alpha {d.alpha}, C∞ with {d.C.n_constraints} facets")

    def add_samples(self, samples: Sequence[tuple[int, float]]) -> str | None:
        for k, y in samples:
            self.loop.add_sample(k, y)
        return None

    def add_delivery(self, step: int, inputs: Sequence[float]) -> None:
        self.loop.delivered(int(step), *self.loop.pump_rates(
            float(inputs[0]), float(inputs[1]), self.sample_time_min))

    def not_delivered(self, step: int) -> None:
        self.loop.delivered(step, *self.loop.pump_rates(0.0, 0.0, self.sample_time_min))

    def has_delivery(self, step: int) -> bool:
        return step in self.loop.deliveries

    def announce(self, step: int, carbs_g: float) -> None:
        self.loop.announce(step, carbs_g)

    def _plan(self, step: int, inputs: list[float], bolus_u: float) -> None:
        """The temp basal of each step from ``step`` and the bolus of its first step: what
        the pump was given, assumed delivered if its report is lost."""
        for i, v in enumerate(inputs):
            self.loop.planned(step + i, *self.loop.pump_rates(
                v, bolus_u if i == 0 else 0.0, self.sample_time_min))

    def decide(self, step: int) -> Outcome:
        loop = self.loop
        loop.catch_up(step)
        if self.oref is not None:
            return self._decide_oref(step)
        t0 = time.perf_counter()
        limited, cut = loop.bolus_limited, loop.bolus_cut_u
        plan = loop.decide(step, loop.samples[step])
        latency = (time.perf_counter() - t0) * 1e3
        before = ()
        if loop.bolus_limited > limited:
            lim = loop.limits
            before = (Event("INPUT_CLIPPED", Reason(
                f"bolus limited: {plan.bolus_u + loop.bolus_cut_u - cut:.2f} U asked, "
                f"{plan.bolus_u:.2f} U given (at most {lim.max_bolus_u:.2f} U a bolus, "
                f"{lim.max_iob_u:.2f} U on board)", BOLUS_LIMITED)),)
        u = [float(v) for v in plan.inputs]
        self._plan(step, u, plan.bolus_u)
        inputs = [x for i, v in enumerate(u) for x in (v, plan.bolus_u if i == 0 else 0.0)]
        after = () if plan.inside_invariant else (Event(
            "STATE_OUTSIDE_INVARIANT",
            "robust state outside C∞: transmitting every step until back inside"),)
        return Outcome(Estimate(loop.z.tolist(), "clinical", loop.assumed_inputs, step + 1,
                                plan.inside_invariant),
                       inputs, 2, plan.next_transmission_step, 1, plan, latency,
                       before=before, after=after, tube=plan.tube)

    def _decide_oref(self, step: int) -> Outcome:
        """oref0 / oref1 at this sample: a one-step plan (temp basal above basal, bolus) and
        the next sample at the next step. An OrefWorkerError propagates: the node fails
        rather than leave the patient on basal unannounced."""
        loop = self.loop
        t0 = time.perf_counter()
        rate, bolus = self.oref.step(step, loop.samples[step], loop.announced.get(step))
        latency = (time.perf_counter() - t0) * 1e3
        u = rate - loop.des.basal_u_per_h
        self._plan(step, [u], bolus)
        inside = bool(loop.C.contains_point(loop.z, 1e-6))
        return Outcome(Estimate(loop.z.tolist(), "clinical", loop.assumed_inputs, step + 1,
                                inside),
                       [u, bolus], 2, step + 1, 1, OrefDecision(inside, step + 1), latency)

    def snapshot(self) -> dict:
        return {}
