"""Controller node: on each CGM transmission, an insulin schedule and the next transmission.

The node validates and authenticates what arrives (CGM measurements, the pump's delivery
reports on ``/pump/delivery``, meal announcements), keeps the lockstep and the freshness
clock, and signs and publishes what its *decision side* returns: the run profile
(:mod:`aps_common.profile`) names the side, :class:`aps_controller.paper_side.PaperSide` for
the paper's system file (the state estimate from the samples and the reports, then
:meth:`aps_controller.decision.Controller.decide`) or :class:`aps_controller.clinical_side.
ClinicalSide` for a patient's design file (``aps-design identify``: the clinical loop or oref,
two-channel schedules, meal announcements, waiting in lockstep for the plant's step, which
publishes them). Each estimate is published on ``/controller/estimate`` (diagnostics: the
monitor judges the run on it and on the truth).

Parameters: ``system_file``; ``policy`` (periodic, self-triggered, schedule, adaptive,
loss-tolerant; with a design file the clinical ones and oref0/oref1, :mod:`aps_common.policy`);
``schedule`` (int list for ``policy: schedule``, validated against α at start-up);
``adaptive_max``; ``rho`` (input weight); ``tail_steps`` (best-effort inputs planned beyond
the robust ones, default 0); ``schedule_copies`` (messages per schedule, 0: the policy's, 2
for loss-tolerant); ``estimator`` (exact, kalman, deadbeat); ``initial_state`` (the
estimator's x̂(0): ``flat``, a flat glucose history from the first sample, or comma-separated
numbers); ``sensor_error_mg_dl`` (the CGM error bound the guarantee must hold for: the
controller refuses to start when α(v_max) = 0, :mod:`aps_offline.output_feedback`);
``meals`` (a design file: ``announced`` or ``unannounced``; the harness sets it from the
scenario's ``announce``); ``steps``; ``mode``; ``auth_key_file`` (the controller's key: signs
schedules and transmission requests), ``peer_key_files`` (``cgm=PATH,pump=PATH,plant=PATH``:
verify measurements, delivery reports and the announcer's meal announcements),
``freshness_steps`` (largest |message step - own step| accepted; in realtime the own step is
the newest step of an accepted message, carried forward by the wall clock at ``rate``,
:func:`realtime_step`); ``qp_cache`` (directory of the compiled QPs, :mod:`aps_controller.
qp_cache`; empty: its default, ``none``: compile in this process every time).
"""

from __future__ import annotations

import time
from typing import Any

from aps_common import auth
from aps_common.diagnostics import Status
from aps_common.lifecycle import ManagedGraphNode
from aps_common.node_main import run_node
from aps_common.params import (
    ParamError,
    require_choice,
    require_file,
    require_float,
    require_int,
    require_key_file,
    require_peer_keys,
)
from aps_common.policy import FIXED_POLICIES, OREF_POLICIES, PAPER_POLICIES, is_clinical
from aps_common.profile import resolve, run_profile
from aps_common.reasons import Reason, prefixed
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
from aps_offline.system import ConfigError

from .observer import check_samples, implausible, range_reason
from .side import Event, Outcome, Side, controller_status

DEFAULTS = {"system_file": "", "policy": "self-triggered", "schedule": [0],
            "adaptive_max": 0, "rho": 1e-2, "tail_steps": 0, "schedule_copies": 0,
            "steps": 288, "mode": "lockstep",
            "auth_key_file": "", "estimator": "exact", "initial_state": "flat",
            "sensor_error_mg_dl": 0.0, "peer_key_files": "", "freshness_steps": 12,
            "qp_cache": "", "meals": "announced", "rate": 600.0}


class ControllerNode(ManagedGraphNode):
    """The controller of the artificial pancreas (a managed node: it starts the run only once
    ``active``, and plans only while active)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("controller", upstream=("cgm", "pump", "plant"), parameters=DEFAULTS,
                         **kwargs)

    def configure(self, p: dict) -> None:
        """Parameters, keys, the design (QPs built and warmed) and the endpoints."""
        policy = p["policy"]
        if policy not in PAPER_POLICIES and not is_clinical(policy) and \
                policy not in OREF_POLICIES:
            require_choice(p, "policy", PAPER_POLICIES + FIXED_POLICIES + OREF_POLICIES)
        try:
            profile = run_profile(require_file(p, "system_file"))
            design = load_design(p["system_file"])
        except ConfigError as exc:
            raise ParamError("system_file", str(exc)) from None
        #: Whom step t waits for in lockstep (the profile's: clinical, also the plant).
        self.needs = profile.lockstep_needs()["controller"]
        self.steps = require_int(p, "steps", 1)
        self.mode = require_choice(p, "mode", ("lockstep", "realtime"))
        self.sample_time_min = design.system.sample_time_min
        self.side: Side = resolve(profile.controller)(
            p, design, self.persisted, state_file=self.state_file,
            sample_time_min=self.sample_time_min)
        self._init_auth(p)
        self.side.start()
        # Restored after a restart: schedules must keep increasing sequence numbers.
        self.sequence = int(self.persisted.get("sequence", 0))
        self.expected_step = int(self.persisted.get("expected_step", 0))
        self.t = self.resume_step or 0
        self.pending: dict[int, CgmMeasurement] = {}
        self.last_decision: Any = None  # only the last: no growth per step
        self.latency_ms: list[float] = []  # decision latencies since the last diagnostics
        self.output(SCHEDULE, InsulinSchedule)
        self.output(TRANSMISSION_REQUEST, TransmissionRequest)
        self.output(SAFETY_EVENTS, SafetyEvent)
        self.output(ESTIMATE, StateEstimate)
        self.enable_diagnostics(self._status, self.mode)
        self.input(CGM_MEASUREMENT, CgmMeasurement, self._on_measurement)
        self.input(PUMP_DELIVERY, PumpDelivery, self._on_delivery,
                   keep_history=self.side.delivery_history)
        self.input(MEAL_ANNOUNCEMENT, MealAnnouncement, self._on_announcement)
        self.get_logger().info(self.side.describe())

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

    def _status(self) -> list[Status]:
        out = controller_status(self.side.policy_name, self.last_decision, self.latency_ms)
        self.latency_ms = []
        return out

    def _emit(self, step: int, events: tuple[Event, ...]) -> None:
        for e in events:
            self.event(step, getattr(SafetyEvent, e.kind), e.reason)

    def persist_extra(self) -> dict:
        return {"sequence": self.sequence,
                "last_measurement_seq": self.measurement_auth.last_sequence,
                "last_delivery_seq": self.delivery_auth.last_sequence,
                "last_announcement_seq": self.announcement_auth.last_sequence,
                "expected_step": self.expected_step, **self.side.snapshot()}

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

    def _on_announcement(self, msg: MealAnnouncement) -> bool:
        """A meal announcement; False (not the announcer's: it must not advance the barrier,
        nor reach the bolus) when unauthenticated, replayed, stale or malformed."""
        try:
            reason = self.announcement_auth.check(
                lambda: auth.announcement_content(msg), bytes(msg.auth_tag), msg.sequence,
                msg.step, self._now(msg.step), commit=False)
        except (OverflowError, ValueError, TypeError) as exc:
            reason = Reason(f"malformed announcement: {exc}", "malformed")
        if reason is None:
            try:
                self.side.announce(int(msg.step), float(msg.carbs_g))
            except ValueError as exc:
                reason = Reason(f"malformed announcement: {exc}", "malformed")
        if reason is not None:
            self.reject(msg.step, prefixed("meal announcement rejected", reason),
                        MEAL_ANNOUNCEMENT,
                        f"rejected meal announcement seq {msg.sequence}: {reason}")
            return False
        self.announcement_auth.commit(msg.sequence)
        self._accepted(msg.step)
        return True

    def _on_delivery(self, msg: PumpDelivery) -> bool:
        """A delivery report; False (not the pump's) when unauthenticated or replayed."""
        try:
            reason = self.delivery_auth.check(auth.delivery_content(msg), bytes(msg.auth_tag),
                                              msg.sequence, msg.step, self._now(msg.step))
        except (OverflowError, ValueError, TypeError) as exc:
            reason = Reason(f"malformed delivery report: {exc}", "malformed")
        if reason is None and len(msg.input) != self.side.input_dim:
            reason = Reason(f"malformed delivery report: {len(msg.input)} inputs", "malformed")
        if reason is not None:
            self.reject(msg.step, prefixed("delivery report rejected", reason), PUMP_DELIVERY,
                        f"rejected delivery report of step {msg.step}: {reason}")
            return False
        self.side.add_delivery(msg.step, list(msg.input))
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
                reason = Reason(f"malformed measurement: {exc}", "malformed")
        if reason is not None:
            self.reject(msg.step, prefixed("measurement rejected", reason), CGM_MEASUREMENT,
                        f"rejected measurement at step {msg.step}: {reason}")
            return False
        # The newest reading outside what a CGM reports: no decision on it. Readings of an
        # authentic transmission still feed the estimate: it is what the sensor read, and one
        # missing sample would be an error the exact estimator never forgets (its error
        # dynamics are unstable).
        if msg.step in set(implausible(samples)):
            reason = range_reason(samples[-1][1])
        reason = reason or self.side.add_samples(samples)
        if reason is not None:
            self.reject(msg.step, prefixed("measurement rejected", reason), CGM_MEASUREMENT,
                        f"rejected measurement at step {msg.step}: {reason}")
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
            self.reject(msg.step, Reason("controller not active: no schedule planned",
                                         "node_not_active"), CGM_MEASUREMENT)
            return
        out: Outcome = self.side.decide(msg.step)
        self.latency_ms.append(out.latency_ms)
        self.expected_step = out.next_step
        self.last_decision = out.decision
        self._emit(msg.step, out.before)
        e = out.estimate
        self.publish(ESTIMATE, StateEstimate(
            stamp=step_time(msg.step, self.sample_time_min), step=msg.step, state=e.state,
            estimator=e.estimator, assumed_inputs=e.assumed_inputs,
            samples_used=e.samples_used, inside_invariant=e.inside_invariant))
        self._emit(msg.step, out.after)
        self._send(msg, out.inputs, out.input_dim, out.next_step, out.copies, out.tube)

    def _send(self, msg: CgmMeasurement, inputs: list[float], input_dim: int,
              next_step: int, copies: int,
              tube: tuple[tuple[float, float], ...] = ()) -> None:
        """The schedule (``copies`` messages) to the pump and the request to the CGM, with
        the guard's tube (signed with the rest of the request)."""
        policy = self.side.policy_name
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
            acknowledged_sequence=msg.sequence,
            tube_lower_mg_dl=[float(lo) for lo, _ in tube],
            tube_upper_mg_dl=[float(hi) for _, hi in tube])
        if self.key is not None:
            req.auth_tag = list(auth.sign(self.key, auth.request_content(req)))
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
                self.side.not_delivered(t - 1)
            self.barrier.forget_before(t - 2)
            self.release_delayed(t)
            msg = self.pending.pop(t, None)
            for old in [k for k in self.pending if k < t]:
                # A measurement that arrives steps late: its plan would start in the past.
                self.reject(old, Reason(f"measurement of step {old} arrived at step {t}: "
                                        "stale", "late"), CGM_MEASUREMENT)
                del self.pending[old]
            if msg is not None:
                self._handle(msg)
            elif t >= self.expected_step:
                self.event(t, SafetyEvent.MISSED_TRANSMISSION,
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
                return not self.side.has_delivery(step)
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


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run aps_controller controller``)."""
    return run_node(ControllerNode, "controller", args)


if __name__ == "__main__":
    raise SystemExit(main())
