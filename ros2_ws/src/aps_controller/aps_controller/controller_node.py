"""Controller node: on each CGM transmission, an insulin schedule and the next transmission.

The CGM sends glucose samples only; the state comes from the controller's estimator
(:mod:`aps_controller.observer`, :mod:`aps_controller.estimator`), fed by those samples and the
pump's delivery reports (``/pump/delivery``). Each estimate is published on
``/controller/estimate`` (diagnostics: the monitor judges the run on it and on the truth).

Parameters: ``system_file``; ``policy`` (periodic, self-triggered, schedule, adaptive,
loss-tolerant; with a design file also fixed-K, :mod:`aps_common.policy`); ``schedule`` (int list for ``policy: schedule``, validated against α at
start-up); ``adaptive_max``; ``rho`` (input weight); ``tail_steps`` (best-effort inputs
planned beyond the robust ones, default 0); ``schedule_copies`` (messages per
schedule, 0: the policy's, 2 for loss-tolerant); ``estimator`` (exact, kalman, deadbeat);
``initial_state`` (the estimator's x̂(0): ``flat``, a flat glucose history from the first
sample, or comma-separated numbers); ``sensor_error_mg_dl`` (the CGM error bound the
guarantee must hold for: the controller refuses to start when α(v_max) = 0,
:mod:`aps_offline.output_feedback`); ``steps``; ``mode``;
``auth_key_file`` (the controller's key: signs schedules and transmission requests),
``peer_key_files`` (``cgm=PATH,pump=PATH,plant=PATH``: verify measurements, delivery reports
and the announcer's meal announcements), ``freshness_steps`` (largest |message step - own
step| accepted; in realtime the own step is the newest step of an accepted message, carried
forward by the wall clock at ``rate``, :func:`realtime_step`); ``qp_cache`` (directory
of the compiled QPs, :mod:`aps_controller.qp_cache`; empty: its default, ``none``: compile
in this process every time).
The decision itself is :meth:`aps_controller.decision.Controller.decide`.

With a patient's design file (``aps-design identify``) as ``system_file``, the controller is
the clinical one (:mod:`aps_controller.clinical_loop`; policies periodic, self-triggered,
adaptive): it keeps the robust state z and the predictor from the backfilled samples and the
delivery reports, takes meal announcements from ``/meal/announcement`` (waiting in lockstep for
the plant's step, which publishes them), and sends two-channel schedules (temp basal [U/h
above basal], bolus [U] at the first step) to the pump. ``meals``: ``announced`` (the patient
announces meals; default) or ``unannounced`` (meals are detected from the glucose rise and
corrected, :mod:`aps_controller.uam`); the harness sets it from the scenario's ``announce``.
Policies ``oref0`` / ``oref1`` (a design file only): OpenAPS's oref0 decides instead
(:mod:`aps_controller.oref_policy`, through this process's Node worker), at every step (the
CGM is asked for every sample, as an OpenAPS rig reads every one); the robust state and the
IOB are still advanced for the diagnostics.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from aps_common import auth
from aps_common.diagnostics import ERROR, OK, Status
from aps_common.lifecycle import ManagedGraphNode
from aps_common.node_main import run_node
from aps_common.params import (
    ParamError,
    declare,
    require_choice,
    require_file,
    require_float,
    require_int,
    require_key_file,
    require_peer_keys,
)
from aps_common.policy import CLINICAL_BASE, FIXED_POLICIES, OREF_POLICIES, is_clinical
from aps_common.profile import run_profile
from aps_common.stamp import step_time
from aps_common.topics import (
    CGM_MEASUREMENT,
    ESTIMATE,
    MEAL_ANNOUNCEMENT,
    PUMP_DELIVERY,
    SAFETY_EVENTS,
    SCHEDULE,
    TRANSMISSION_REQUEST,
)
from aps_msgs.msg import (
    CgmMeasurement,
    InsulinSchedule,
    MealAnnouncement,
    PumpDelivery,
    SafetyEvent,
    StateEstimate,
    TransmissionRequest,
)
from aps_offline.design import load_design
from aps_offline.schedule import ScheduleError
from aps_offline.system import ConfigError

from .clinical_loop import ClinicalLoop
from .decision import POLICIES, Controller, Decision
from .estimator import KINDS as ESTIMATORS
from .estimator import StateEstimator
from .observer import Observer, check_samples, implausible, range_reason
from .qp_cache import cache_dir as qp_cache_dir

DEFAULTS = {"system_file": "", "policy": "self-triggered", "schedule": [0],
            "adaptive_max": 0, "rho": 1e-2, "tail_steps": 0, "schedule_copies": 0,
            "steps": 288, "mode": "lockstep",
            "auth_key_file": "", "estimator": "exact", "initial_state": "flat",
            "sensor_error_mg_dl": 0.0, "peer_key_files": "", "freshness_steps": 12,
            "qp_cache": "", "meals": "announced", "rate": 600.0}


def parse_initial_state(value: object, n: int) -> list[float]:
    """The ``initial_state`` parameter: ``flat`` (empty list) or n comma-separated numbers."""
    if not isinstance(value, str):
        raise ParamError("initial_state", "must be 'flat' or comma-separated numbers")
    if value.strip() == "flat":
        return []
    try:
        x0 = [float(v) for v in value.split(",")]
    except ValueError:
        raise ParamError("initial_state", f"{value!r} is not 'flat' or numbers") from None
    if len(x0) != n or not all(math.isfinite(v) for v in x0):
        raise ParamError("initial_state", f"needs {n} finite numbers, got {value!r}")
    return x0


class ControllerNode(ManagedGraphNode):
    """The controller of the artificial pancreas (a managed node: it starts the run only once
    ``active``, and plans only while active)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("controller", upstream=("cgm", "pump", "plant"), **kwargs)
        p = declare(self, DEFAULTS)
        policy = p["policy"]
        if policy not in POLICIES and not is_clinical(policy) and policy not in OREF_POLICIES:
            require_choice(p, "policy", POLICIES + FIXED_POLICIES + OREF_POLICIES)  # its error
        self._policy_param = policy
        try:
            profile = run_profile(require_file(p, "system_file"))
            design = load_design(p["system_file"])
        except ConfigError as exc:
            raise ParamError("system_file", str(exc)) from None
        #: Whom step t waits for in lockstep (the profile's: clinical, also the plant).
        self.needs = profile.lockstep_needs()["controller"]
        self.clinical: ClinicalLoop | None = None
        if profile.patient is not None:
            self._init_clinical(p, policy, design)
            return
        self.steps = require_int(p, "steps", 1)
        self.mode = require_choice(p, "mode", ("lockstep", "realtime"))
        v_max = require_float(p, "sensor_error_mg_dl", minimum=0.0)
        if v_max > 0:
            from aps_offline.output_feedback import safe_time_with_error

            r = safe_time_with_error(design.system, design.C, v_max)
            if r.alpha < 1:
                box = ", ".join(f"{x:.3g}" for x in r.error_box)
                raise ParamError("sensor_error_mg_dl", (
                    f"alpha({v_max:g} mg/dL) = 0: with this CGM error the {r.estimator} "
                    f"estimator's error box [{box}] mg/dL does not fit C∞, so no open-loop "
                    "plan is safe (docs/graph.md, 'Output feedback')"))
        cache = p["qp_cache"]
        if not isinstance(cache, str):
            raise ParamError("qp_cache", "must be a directory path, '' or 'none'")
        try:
            self.ctrl = Controller(design.system, design.C, design.alpha, policy,
                                   schedule=list(p["schedule"]) if policy == "schedule" else None,
                                   horizon_steps=self.steps,
                                   adaptive_max=require_int(p, "adaptive_max", 0) or None,
                                   rho=require_float(p, "rho", minimum=0.0),
                                   tail_steps=require_int(p, "tail_steps", 0),
                                   schedule_copies=require_int(p, "schedule_copies", 0) or None,
                                   qp_cache_dir=None if cache == "none" else (
                                       Path(cache) if cache else qp_cache_dir()))
        except (ScheduleError, ValueError) as exc:
            name = "schedule" if isinstance(exc, ScheduleError) else "policy"
            raise ParamError(name, str(exc)) from None
        self._init_auth(p)
        kind = require_choice(p, "estimator", ESTIMATORS)
        x0 = parse_initial_state(p["initial_state"], design.system.n)
        try:
            est = StateEstimator(design.system, kind, np.asarray(x0) if x0 else None)
        except ValueError as exc:
            raise ParamError("estimator", str(exc)) from None
        self.observer = Observer(design.system, est)
        self.observer.restore(self.persisted.get("observer", {}))
        self.sample_time_min = design.system.sample_time_min
        # Restored after a restart: schedules must keep increasing sequence numbers.
        self.sequence = int(self.persisted.get("sequence", 0))
        self.expected_step = int(self.persisted.get("expected_step", 0))
        self.t = self.resume_step or 0
        self.pending: dict[int, CgmMeasurement] = {}
        self.last_decision: Decision | None = None  # only the last: no growth per step
        self.latency_ms: list[float] = []  # decision latencies since the last diagnostics
        # Build and warm the QPs before the run so the first decision is as fast as the rest.
        x0 = np.zeros(design.system.n)
        self.ctrl.decide(0, x0)  # the problem this policy solves inside C∞
        self.ctrl.planner.plan(x0, self.ctrl.alpha + self.ctrl.tail_steps, hard_steps=0)
        self.output(SCHEDULE, InsulinSchedule)
        self.output(TRANSMISSION_REQUEST, TransmissionRequest)
        self.output(SAFETY_EVENTS, SafetyEvent)
        self.output(ESTIMATE, StateEstimate)
        self.enable_diagnostics(self._status, self.mode)
        self.input(CGM_MEASUREMENT, CgmMeasurement, self._on_measurement)
        # Reports from before a restart are still wanted: the estimate resumes where its
        # saved state left off, which may be steps before this process started.
        self.input(PUMP_DELIVERY, PumpDelivery, self._on_delivery, keep_history=True)
        self.input(MEAL_ANNOUNCEMENT, MealAnnouncement, self._on_announcement)  # ignored here
        capped = (" (alpha_capped: X_j = C∞ still held at the cap, so this is a lower bound "
                  "on the safe time and is used as such)") if design.alpha_capped else ""
        self.get_logger().info(f"policy {policy}, alpha {design.alpha}{capped}, "
                               f"C∞ with {design.C.n_constraints} facets")

    def _init_clinical(self, p: dict, policy: str, design) -> None:
        """The clinical controller (see the module docstring)."""
        from aps_common.pump_model import PumpModel

        from .clinical_model import PatientDesign

        if not is_clinical(policy) and policy not in OREF_POLICIES:
            raise ParamError("policy", f"{policy!r} with a design file; expected one of "
                             f"{', '.join(CLINICAL_BASE + OREF_POLICIES)} or fixed-K "
                             "(K = 2..12)")
        if self.state_file is not None:
            raise ParamError("state_file", "a restarted clinical controller cannot resume yet "
                             "(its predictor state is not persisted); no controller kills with "
                             "a design file")
        self.steps = require_int(p, "steps", 1)
        self.mode = require_choice(p, "mode", ("lockstep", "realtime"))
        des = PatientDesign.load(p["system_file"])
        meals = require_choice(p, "meals", ("announced", "unannounced"))
        pump = PumpModel.named(des.pump)
        try:
            self.clinical = ClinicalLoop(des, design.C.minimal(), design.alpha,
                                         None if policy in OREF_POLICIES else policy,
                                         pump=pump, meals_announced=meals == "announced")
        except ValueError as exc:
            raise ParamError("system_file", str(exc)) from None
        self.ctrl = self.clinical.ctrl  # its policy and robust system, as in the paper's mode
        self.oref = None
        if policy in OREF_POLICIES:
            from .oref_policy import OrefPolicy
            from .oref_worker import OrefWorkerError

            try:
                self.oref = OrefPolicy(des.basal_u_per_h, des.cf, des.cr, pump,
                                       smb=policy == "oref1")
            except OrefWorkerError as exc:
                raise ParamError("policy", str(exc)) from None
        self._init_auth(p)
        self.sample_time_min = design.system.sample_time_min
        self.sequence = 0
        self.expected_step = 0
        self.t = 0
        self.pending: dict[int, CgmMeasurement] = {}
        self.last_decision = None
        self.samples: dict[int, float] = {}
        self.deliveries: dict[int, tuple[float, float]] = {}
        self.planned: dict[int, tuple[float, float]] = {}
        #: Steps advanced with an assumed input (report lost) or a held sample (none sent).
        self.assumed_inputs = 0
        self.held_samples = 0
        self.output(SCHEDULE, InsulinSchedule)
        self.output(TRANSMISSION_REQUEST, TransmissionRequest)
        self.output(SAFETY_EVENTS, SafetyEvent)
        self.output(ESTIMATE, StateEstimate)
        self.input(CGM_MEASUREMENT, CgmMeasurement, self._on_measurement)
        self.input(PUMP_DELIVERY, PumpDelivery, self._on_delivery)
        self.input(MEAL_ANNOUNCEMENT, MealAnnouncement, self._on_announcement)
        self.latency_ms: list[float] = []  # decision latencies since the last diagnostics
        self.enable_diagnostics(self._status, self.mode)
        self.get_logger().info(f"clinical controller for {des.patient}: policy {policy}, "
                               f"alpha {design.alpha}, C∞ with {design.C.n_constraints} facets")

    def _init_auth(self, p: dict) -> None:
        """Own key, the peers' verifiers and the realtime clock of the freshness checks."""
        self.key = require_key_file(p, "auth_key_file")
        peers = require_peer_keys(p, "peer_key_files", ("cgm", "pump", "plant"),
                                  self.key is not None)
        window = require_int(p, "freshness_steps", 1)
        seq = self.persisted.get
        self.measurement_auth = auth.Verifier(peers["cgm"], window,
                                              int(seq("last_measurement_seq", -1)))
        self.delivery_auth = auth.Verifier(peers["pump"], window,
                                           int(seq("last_delivery_seq", -1)))
        self.announcement_auth = auth.Verifier(peers["plant"], window,
                                               int(seq("last_announcement_seq", -1)))
        self.rate = require_float(p, "rate", positive=True)
        #: Realtime: (step, monotonic time) of the newest accepted message (realtime_step).
        self._rt_anchor: tuple[int, float] | None = None

    def _on_announcement(self, msg: MealAnnouncement) -> bool:
        """A meal announcement; False (not the announcer's: it must not advance the barrier,
        nor reach the bolus) when unauthenticated, replayed, stale or malformed."""
        try:
            reason = self.announcement_auth.check(
                lambda: auth.announcement_content(msg), bytes(msg.auth_tag), msg.sequence,
                msg.step, self._now(msg.step), commit=False)
        except (OverflowError, ValueError, TypeError) as exc:
            reason = f"malformed announcement: {exc}"
        if reason is None and self.clinical is not None:
            try:
                self.clinical.announce(int(msg.step), float(msg.carbs_g))
            except ValueError as exc:
                reason = f"malformed announcement: {exc}"
        if reason is not None:
            self.get_logger().warning(f"rejected meal announcement seq {msg.sequence}: "
                                      f"{reason}")
            self._event(msg.step, SafetyEvent.REJECTED_MESSAGE,
                        f"meal announcement rejected: {reason}")
            return False
        self.announcement_auth.commit(msg.sequence)
        self._accepted(msg.step)
        return True  # the paper's controller has no meal input: nothing more to do

    def _advance_clinical(self, t: int) -> None:
        """Advance the clinical states to step t (step 1 of :mod:`.clinical_loop`)."""
        loop = self.clinical
        if loop.zst is None:
            loop.start(self.samples[0])
        basal = loop.basal
        while loop.step < t:
            k = loop.step
            d = self.deliveries.pop(k, None)
            if d is None:  # report lost: the plan is what the pump was given
                d = self.planned.get(k, (0.0, 0.0))
                self.assumed_inputs += 1
            y = self.samples.get(k + 1)
            if y is None:  # never sent (backfill overflow): hold the last one
                y = self.samples[max(s for s in self.samples if s <= k)]
                self.held_samples += 1
            loop.advance(basal + d[0] / 60.0, d[1] / self.sample_time_min, y)
            self.planned.pop(k, None)
        for old in [s for s in self.samples if s < t]:
            del self.samples[old]
        loop.forget_before(t)

    def _handle_clinical(self, msg: CgmMeasurement) -> None:
        loop = self.clinical
        self._advance_clinical(msg.step)
        if self.oref is not None:
            self._handle_oref(msg)
            return
        t0 = time.perf_counter()
        limited, cut = loop.bolus_limited, loop.bolus_cut_u
        plan = loop.decide(msg.step, self.samples[msg.step])
        self.latency_ms.append((time.perf_counter() - t0) * 1e3)
        if loop.bolus_limited > limited:
            lim = loop.limits
            self._event(msg.step, SafetyEvent.INPUT_CLIPPED,
                        f"bolus limited: {plan.bolus_u + loop.bolus_cut_u - cut:.2f} U asked, "
                        f"{plan.bolus_u:.2f} U given (at most {lim.max_bolus_u:.2f} U a bolus, "
                        f"{lim.max_iob_u:.2f} U on board)")
        self.expected_step = plan.next_transmission_step
        self.last_decision = plan
        u = [float(v) for v in plan.inputs]
        for i, v in enumerate(u):
            self.planned[msg.step + i] = (v, plan.bolus_u if i == 0 else 0.0)
        inputs = [x for i, v in enumerate(u) for x in (v, plan.bolus_u if i == 0 else 0.0)]
        self.publish(ESTIMATE, StateEstimate(
            stamp=step_time(msg.step, self.sample_time_min), step=msg.step,
            state=loop.z.tolist(), estimator="clinical", assumed_inputs=self.assumed_inputs,
            samples_used=msg.step + 1, inside_invariant=plan.inside_invariant))
        if not plan.inside_invariant:
            self._event(msg.step, SafetyEvent.STATE_OUTSIDE_INVARIANT,
                        "robust state outside C∞: transmitting every step until back inside")
        self._send(msg, inputs, 2, plan.next_transmission_step, 1)

    @property
    def policy_name(self) -> str:
        """The policy schedules carry: the controller's (canonical) one, else oref0/oref1."""
        return self.ctrl.policy if self.ctrl is not None else self._policy_param

    def _handle_oref(self, msg: CgmMeasurement) -> None:
        """oref0 / oref1 at this sample: a one-step plan (temp basal above basal, bolus) and
        the next sample at the next step. An OrefWorkerError propagates: the node fails
        rather than leave the patient on basal unannounced."""
        loop = self.clinical
        t0 = time.perf_counter()
        rate, bolus = self.oref.step(msg.step, self.samples[msg.step],
                                     loop.announced.get(msg.step))
        self.latency_ms.append((time.perf_counter() - t0) * 1e3)
        u = rate - loop.des.basal_u_per_h
        self.planned[msg.step] = (u, bolus)
        inside = bool(loop.C.contains_point(loop.z, 1e-6))
        self.expected_step = msg.step + 1
        self.last_decision = OrefDecision(inside, msg.step + 1)
        self.publish(ESTIMATE, StateEstimate(
            stamp=step_time(msg.step, self.sample_time_min), step=msg.step,
            state=loop.z.tolist(), estimator="clinical", assumed_inputs=self.assumed_inputs,
            samples_used=msg.step + 1, inside_invariant=inside))
        self._send(msg, [u, bolus], 2, msg.step + 1, 1)

    def _status(self) -> list[Status]:
        out = controller_status(self.policy_name, self.last_decision, self.latency_ms)
        self.latency_ms = []
        return out

    def _event(self, step: int, kind: int, reason: str) -> None:
        self.publish(SAFETY_EVENTS, SafetyEvent(
            stamp=step_time(step, self.sample_time_min), step=step, source_node="controller",
            kind=kind, reason=reason))

    def persist_extra(self) -> dict:
        return {"sequence": self.sequence,
                "last_measurement_seq": self.measurement_auth.last_sequence,
                "last_delivery_seq": self.delivery_auth.last_sequence,
                "last_announcement_seq": self.announcement_auth.last_sequence,
                "expected_step": self.expected_step, "observer": self.observer.snapshot()}

    def _now(self, step: int) -> int:
        """The step freshness is judged against: the controller's own in lockstep; in
        realtime :func:`realtime_step` (before any message was accepted: the message's)."""
        if self.mode == "lockstep":
            return self.t
        if self._rt_anchor is None:
            return step
        return realtime_step(*self._rt_anchor, time.monotonic(), self.rate,
                             self.sample_time_min)

    def _accepted(self, step: int) -> None:
        """A message of ``step`` was accepted: the realtime clock's new anchor if newer."""
        if self.mode == "realtime" and (self._rt_anchor is None
                                        or step >= self._now(step)):
            self._rt_anchor = (int(step), time.monotonic())

    def _on_delivery(self, msg: PumpDelivery) -> bool:
        """A delivery report; False (not the pump's) when unauthenticated or replayed."""
        try:
            reason = self.delivery_auth.check(auth.delivery_content(msg), bytes(msg.auth_tag), msg.sequence,
                                              msg.step, self._now(msg.step))
        except (OverflowError, ValueError, TypeError) as exc:
            reason = f"malformed delivery report: {exc}"
        dim = 2 if self.clinical is not None else self.ctrl.system.m
        if reason is None and len(msg.input) != dim:
            reason = f"malformed delivery report: {len(msg.input)} inputs"
        if reason is not None:
            self.get_logger().warning(f"rejected delivery report of step {msg.step}: {reason}")
            self._event(msg.step, SafetyEvent.REJECTED_MESSAGE,
                        f"delivery report rejected: {reason}")
            return False
        if self.clinical is not None:
            self.deliveries[int(msg.step)] = (float(msg.input[0]), float(msg.input[1]))
        else:
            self.observer.add_delivery(msg.step, list(msg.input))
        self._accepted(msg.step + 1)  # delivered at its step: the plant is at the next
        return True

    def _on_measurement(self, msg: CgmMeasurement) -> bool:
        """Validate on arrival. Returns False (not the CGM's: it must not advance the
        barrier) for unreadable, unauthenticated or replayed messages: no samples,
        non-finite values, steps out of order, a bad tag, a stale or repeated sequence
        number, a step outside the freshness window. Authentic ones with implausible content
        (the newest glucose outside the sensor range, a resent sample that changed) are
        rejected too, but still count as the CGM's transmission."""
        samples = [(int(s.step), float(s.glucose_mg_dl)) for s in msg.samples]
        reason = check_samples(samples, msg.step)
        if reason is None:
            try:
                reason = self.measurement_auth.check(
                    auth.measurement_content(msg), bytes(msg.auth_tag), msg.sequence, msg.step,
                    self._now(msg.step))
            except (OverflowError, ValueError, TypeError) as exc:
                reason = f"malformed measurement: {exc}"
        if reason is not None:
            self.get_logger().warning(f"rejected measurement at step {msg.step}: {reason}")
            self._event(msg.step, SafetyEvent.REJECTED_MESSAGE, f"measurement rejected: {reason}")
            return False
        # The newest reading outside what a CGM reports: no decision on it. Readings of an
        # authentic transmission still feed the estimate: it is what the sensor read, and one
        # missing sample would be an error the exact estimator never forgets (its error
        # dynamics are unstable).
        if msg.step in set(implausible(samples)):
            reason = range_reason(samples[-1][1])
        if self.clinical is not None:
            merge = None
            for k, y in samples:
                if k >= self.clinical.step:
                    self.samples.setdefault(k, y)
        else:
            merge = self.observer.add_samples(samples)
        reason = reason or merge
        if reason is not None:
            self.get_logger().warning(f"rejected measurement at step {msg.step}: {reason}")
            self._event(msg.step, SafetyEvent.REJECTED_MESSAGE, f"measurement rejected: {reason}")
            return True
        self._accepted(msg.step)
        if self.mode == "realtime":
            self._handle(msg)
        else:
            self.pending[msg.step] = msg
        return True

    def _handle(self, msg: CgmMeasurement) -> None:
        if not self.active:
            # Deactivated mid-run: no plan and no request (the CGM retransmits, the pump
            # runs out of plan and infuses basal); the samples still feed the estimate.
            self._event(msg.step, SafetyEvent.REJECTED_MESSAGE,
                        "controller not active: no schedule planned")
            return
        if self.clinical is not None:
            self._handle_clinical(msg)
            return
        x = self.observer.estimate(msg.step)
        t0 = time.perf_counter()
        d = self.ctrl.decide(msg.step, x)
        self.latency_ms.append((time.perf_counter() - t0) * 1e3)
        self.observer.add_plan(msg.step, d.inputs)
        self.expected_step = d.next_transmission_step
        self.last_decision = d
        est = self.observer.estimator
        self.publish(ESTIMATE, StateEstimate(
            stamp=step_time(msg.step, self.sample_time_min), step=msg.step, state=x.tolist(),
            estimator=est.kind, assumed_inputs=est.assumed_inputs,
            samples_used=est.samples_used, inside_invariant=d.inside_invariant))
        if not d.inside_invariant:
            self._event(msg.step, SafetyEvent.STATE_OUTSIDE_INVARIANT,
                        "estimated state outside C∞: transmitting every step until back inside")
        self._send(msg, d.inputs.reshape(-1).tolist(), self.ctrl.system.m,
                   d.next_transmission_step, d.copies)

    def _send(self, msg: CgmMeasurement, inputs: list[float], input_dim: int,
              next_step: int, copies: int) -> None:
        """The schedule (``copies`` messages) to the pump and the request to the CGM."""
        policy = self.policy_name
        for _ in range(copies):  # copies: one plan, each with its own sequence and tag
            self.sequence += 1
            sched = InsulinSchedule(
                stamp=step_time(msg.step, self.sample_time_min), step=msg.step,
                start_step=msg.step, input_dim=input_dim, inputs=inputs,
                next_transmission_step=next_step, sequence=self.sequence, policy=policy)
            if self.key is not None:
                sched.auth_tag = list(auth.sign(self.key, auth.schedule_bytes(
                    msg.step, msg.step, input_dim, inputs, next_step, self.sequence, policy)))
            self.publish(SCHEDULE, sched)
        req = TransmissionRequest(
            stamp=step_time(msg.step, self.sample_time_min), step=msg.step,
            next_transmission_step=next_step, sequence=self.sequence,
            acknowledged_sequence=msg.sequence)
        if self.key is not None:
            req.auth_tag = list(auth.sign(self.key, auth.request_bytes(
                req.step, req.next_transmission_step, req.sequence, req.acknowledged_sequence)))
        self.publish(TRANSMISSION_REQUEST, req)

    def progress(self) -> None:
        if self.mode != "lockstep":
            return
        # Step t needs the CGM's step t and the pump's step t-1 (the input delivered then);
        # clinical: and the plant's step t (its meal announcements). The profile's needs.
        while self.t < self.steps and all(
                self.t + off < 0 or self.barrier.ready(self.t + off, (up,))
                for up, off in self.needs):
            t = self.t
            if t > 0 and self._pump_silent(t - 1):
                if self.clinical is not None:
                    self.deliveries[t - 1] = (0.0, 0.0)  # nothing but basal
                else:
                    self.observer.mark_not_delivered(t - 1)
            self.barrier.forget_before(t - 2)
            self.release_delayed(t)
            msg = self.pending.pop(t, None)
            for old in [k for k in self.pending if k < t]:
                # A measurement that arrives steps late: its plan would start in the past.
                self._event(old, SafetyEvent.REJECTED_MESSAGE,
                            f"measurement of step {old} arrived at step {t}: stale")
                del self.pending[old]
            if msg is not None:
                self._handle(msg)
            elif t >= self.expected_step:
                self._event(t, SafetyEvent.MISSED_TRANSMISSION,
                            f"expected a CGM transmission at step {t}; none arrived")
            self.publish_sync(t)
            self.t += 1


    def _pump_silent(self, step: int) -> bool:
        """The pump (or its stand-in while it was down) finished ``step`` without publishing
        a delivery report: nothing was delivered but the basal infusion."""
        now = self.barrier.announced.get(("pump", step), {}).get(PUMP_DELIVERY)
        if now is None:
            return False
        if step == 0:
            before = 0
        else:
            prev = self.barrier.announced.get(("pump", step - 1))
            if prev is None:  # not known (restarted): only a report's absence tells
                return step not in self.observer.delivered
            before = prev.get(PUMP_DELIVERY, 0)
        return now == before


def realtime_step(anchor_step: int, anchor_s: float, now_s: float, rate: float,
                  sample_time_min: float) -> int:
    """The step of a realtime run now: the newest step of an accepted (authentic) message,
    plus the whole steps elapsed since it arrived at ``rate`` (simulated / wall time). Only
    authentic messages move the anchor, so a forgery cannot shift the freshness window; the
    wall clock carries it over silences (a CGM asleep, a pump down), where the anchor alone
    would leave every later genuine message outside the window."""
    return anchor_step + int(max(now_s - anchor_s, 0.0) * rate / (sample_time_min * 60.0))


@dataclass(frozen=True)
class OrefDecision:
    """What the diagnostics read of an oref decision (as of a :class:`Decision`)."""

    inside_invariant: bool
    next_transmission_step: int


def controller_status(policy: str, last: Decision | None,
                      latency_ms: list[float]) -> list[Status]:
    """The controller's diagnostics: policy, the last decision's inside-C∞ flag (ERROR when
    the estimate is outside: the guarantee does not hold there) and the decision latency
    [ms] of the decisions since the previous report."""
    inside = last is None or bool(last.inside_invariant)
    values: dict = {"policy": policy, "inside_invariant": inside,
                    "decisions": len(latency_ms)}
    if latency_ms:
        values.update(latency_ms_last=latency_ms[-1], latency_ms_max=max(latency_ms))
    if last is not None:
        values["next_transmission_step"] = last.next_transmission_step
    return [Status("controller: decision", OK if inside else ERROR,
                   "state inside C∞" if inside else "estimated state outside C∞", values)]


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run aps_controller controller``)."""
    return run_node(ControllerNode, "controller", args)


if __name__ == "__main__":
    raise SystemExit(main())
