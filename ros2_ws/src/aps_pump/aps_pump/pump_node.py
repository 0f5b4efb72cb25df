"""Pump node: one input per step from the buffered schedule on ``/pump/delivery``.

Parameters: ``system_file`` (for U), ``steps``, ``mode`` (``lockstep``: deliver u(t) once the
controller has finished step t; ``realtime``: deliver half a step after the plant's sample),
``rate`` (realtime speed factor), ``auth_key_file`` (the pump's key: signs delivery reports;
empty: an unauthenticated run), ``peer_key_files`` (``controller=PATH``: verifies schedules), ``infusion_limits`` (what the
hardware can infuse, model units, ``lo,...,hi,...``; empty: all of U — a patient's pump).

With a patient's design file (``aps-design identify``) as ``system_file`` the pump is that
design's simglucose pump (:class:`aps_common.pump_model.PumpModel`, default Insulet) and each
step's input has two channels: temp-basal deviation [U/h above the design's basal] (within U)
and bolus [U] (0 .. the pump's largest 5-min bolus); it delivers both quantized by the pump's
increments, each bolus held to the patient's limits on what the pump itself delivered
(:mod:`aps_pump.bolus_guard`; a cut bolus is an ``INPUT_CLIPPED`` event), and reports what it
delivered. ``freshness_steps``: largest |schedule step - own step| accepted (default 12).

A managed (lifecycle) node (:mod:`aps_common.lifecycle`): all of the above is read, validated
and created at its ``configure`` transition. Until the supervisor has activated
it, and again once deactivated, it refuses every schedule (a ``REJECTED_MESSAGE`` event) and
infuses basal only, so a pump that is not active never delivers a scheduled bolus.
Diagnostics on ``/diagnostics``: buffer depth, fallback state (WARN on fallback).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from aps_common import auth
from aps_common.diagnostics import OK, WARN, Status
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
from aps_common.profile import run_profile
from aps_common.reasons import Reason, prefixed
from aps_common.stamp import step_time
from aps_common.topics import CGM_MEASUREMENT, PLANT_STATE, PUMP_DELIVERY, SAFETY_EVENTS, SCHEDULE
from aps_msgs.msg import InsulinSchedule, PlantState, PumpDelivery, SafetyEvent
from aps_offline.system import ConfigError, load_system
from rclpy.clock import Clock, ClockType

from .buffer import Delivery, PumpLogic, ScheduleData
from .patient_pump import patient_pump

DEFAULTS = {"system_file": "", "steps": 288, "mode": "lockstep", "rate": 600.0,
            "auth_key_file": "", "peer_key_files": "", "infusion_limits": "",
            "freshness_steps": 12}


def schedule_data(msg: InsulinSchedule) -> ScheduleData:
    """The plain content of a schedule message."""
    return ScheduleData(msg.step, msg.start_step, msg.input_dim, tuple(msg.inputs),
                        msg.next_transmission_step, msg.sequence, msg.policy,
                        bytes(msg.auth_tag))


def parse_limits(value: object, m: int) -> tuple[np.ndarray, np.ndarray] | None:
    """``infusion_limits``: "" (all of U) or "lo_1..lo_m,hi_1..hi_m" in model units."""
    if not isinstance(value, str):
        raise ParamError("infusion_limits", "must be a string 'lo,...,hi,...'")
    if not value.strip():
        return None
    try:
        v = np.array([float(x) for x in value.split(",")])
    except ValueError:
        raise ParamError("infusion_limits", f"{value!r} is not comma-separated numbers") from None
    if v.size != 2 * m or not np.all(np.isfinite(v)) or np.any(v[:m] > v[m:]):
        raise ParamError("infusion_limits", f"needs {m} lower then {m} upper bounds, lower "
                         f"<= upper, got {value!r}")
    return v[:m], v[m:]


class PumpNode(ManagedGraphNode):
    """The insulin pump (a managed node: it accepts schedules only while ``active``)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("pump", upstream=("controller", "cgm"), parameters=DEFAULTS, **kwargs)

    def configure(self, p: dict) -> None:
        """Parameters, keys, the system or design, the buffer and the endpoints."""
        try:
            system = load_system(require_file(p, "system_file"))
        except ConfigError as exc:
            raise ParamError("system_file", str(exc)) from None
        self.steps = require_int(p, "steps", 1)
        self.mode = require_choice(p, "mode", ("lockstep", "realtime"))
        self.rate = require_float(p, "rate", positive=True)
        self.key = require_key_file(p, "auth_key_file")
        peers = require_peer_keys(p, "peer_key_files", ("controller",), self.key is not None)
        limits = parse_limits(p["infusion_limits"], system.m)
        try:
            profile = run_profile(p["system_file"])
        except ConfigError as exc:
            raise ParamError("system_file", str(exc)) from None
        #: A patient's pump (its model and the design's basal [U/min]): None on the model.
        self.patient_pump = patient_pump(profile.patient, limits, system.sample_time_min)
        try:
            self.logic = PumpLogic(profile.input_set(system), profile.input_dim(system),
                                   peers["controller"], limits=limits,
                                   window=require_int(p, "freshness_steps", 1))
        except ValueError as exc:
            raise ParamError("system_file", str(exc)) from None
        self.sample_time_min = system.sample_time_min
        # After a restart the buffer is gone (basal until the next schedule), but the last
        # accepted sequence is kept so that no old schedule can be replayed into the pump.
        self.logic.last_sequence = int(self.persisted.get("last_sequence", -1))
        self.report_sequence = int(self.persisted.get("report_sequence", 0))
        self.t = self.resume_step or 0
        self.logic.next_step = self.t
        self.logic.suspend()  # inactive until the supervisor activates it
        self.output(PUMP_DELIVERY, PumpDelivery)
        self.output(SAFETY_EVENTS, SafetyEvent)
        self.input(SCHEDULE, InsulinSchedule, self._on_schedule)
        if self.mode == "realtime":
            self.input(PLANT_STATE, PlantState, self._on_state, counted=False)
        self.last_delivery: Delivery | None = None
        self.fallback_steps = 0
        self.enable_diagnostics(lambda: pump_status(self.logic, self.last_delivery,
                                                    self.fallback_steps), self.mode)

    def on_active(self) -> None:
        self.logic.resume()

    def on_inactive(self) -> None:
        self.logic.suspend()

    def persist_extra(self) -> dict:
        return {"last_sequence": self.logic.last_sequence,
                "report_sequence": self.report_sequence}

    def _on_schedule(self, msg: InsulinSchedule) -> bool:
        """Offer a schedule to the buffer; False when it is not the controller's message of
        now (unauthenticated, unreadable, or replayed), so that it does not advance the
        barrier."""
        try:
            data = schedule_data(msg)
            # A replayed schedule is authentic but not the controller's message of now: only
            # a fresh one whose tag verifies counts for the barrier (one hashing at most).
            reason = self.logic.offer(data)
            authentic = self.logic.authenticated
        except (ValueError, TypeError) as exc:  # never crash on a malformed message
            authentic, reason = False, Reason(f"malformed schedule: {exc}", "malformed")
        if reason is not None:
            self.reject(msg.step, prefixed("schedule rejected", reason), SCHEDULE,
                        f"rejected schedule seq {msg.sequence}: {reason}")
        return authentic

    def _deliver(self, t: int) -> None:
        d = self.logic.deliver(t)
        self.last_delivery = d
        self.fallback_steps += int(d.fallback)
        u = d.u.tolist()
        if self.patient_pump is not None:
            u, clipped = self.patient_pump.deliver(u)
            if clipped is not None:
                self.event(t, SafetyEvent.INPUT_CLIPPED, clipped)
        self.report_sequence += 1
        msg = PumpDelivery(
            stamp=step_time(t, self.sample_time_min), step=t, input=u,
            source=PumpDelivery.SOURCE_FALLBACK if d.fallback else PumpDelivery.SOURCE_SCHEDULE,
            schedule_sequence=d.schedule_sequence, sequence=self.report_sequence)
        if self.key is not None:
            msg.auth_tag = list(auth.sign(self.key, auth.delivery_content(msg)))
        self.publish(PUMP_DELIVERY, msg)
        if d.fallback:
            self.event(t, SafetyEvent.FALLBACK_BASAL, "schedule buffer empty: basal delivered")
        self.publish_sync(t)

    def progress(self) -> None:
        if self.mode != "lockstep":
            return
        while self.t < self.steps and self._can_deliver(self.t):
            self.barrier.forget_before(self.t - 1)
            self.release_delayed(self.t)
            self._deliver(self.t)
            self.t += 1

    def _can_deliver(self, t: int) -> bool:
        """u(t) is due once the controller has finished step t, or, sooner, once the CGM has
        finished step t without transmitting: schedules only answer transmissions, so none
        can be on its way (the controller's answer to step t-1 was awaited at t-1)."""
        if self.barrier.ready(t, ("controller",)):
            return True
        now = self.barrier.announced.get(("cgm", t))
        before = self.barrier.announced.get(("cgm", t - 1), {}) if t > 0 else {}
        if now is None or (t > 0 and ("cgm", t - 1) not in self.barrier.announced):
            return False
        return now.get(CGM_MEASUREMENT, 0) == before.get(CGM_MEASUREMENT, 0)

    def _on_state(self, msg: PlantState) -> None:
        # Realtime: deliver half a step after the sample, leaving the controller time to act.
        step = msg.step
        if step >= self.steps:
            return
        half = self.sample_time_min * 60.0 / self.rate / 2

        def fire() -> None:
            timer.cancel()
            self._deliver(step)

        timer = self.create_timer(half, fire, clock=Clock(clock_type=ClockType.STEADY_TIME))


def pump_status(logic: PumpLogic, last: Delivery | None, fallback_steps: int) -> list[Status]:
    """The pump's diagnostics: schedule buffer depth (steps of inputs held) and the
    fallback state; WARN while the last delivery was the basal fallback (safe, but not the
    controller's plan)."""
    on_fallback = last is not None and last.fallback
    return [Status("pump: delivery", WARN if on_fallback else OK,
                   "basal fallback: schedule buffer empty" if on_fallback
                   else "delivering the schedule",
                   {"buffer_depth_steps": len(logic.buffer), "fallback": on_fallback,
                    "fallback_steps": fallback_steps,
                    "last_step": -1 if last is None else last.step,
                    "last_schedule_sequence": logic.last_accepted_sequence})]


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run aps_pump pump`` or ``python -m aps_pump.pump_node``)."""
    return run_node(PumpNode, "pump", args)


if __name__ == "__main__":
    raise SystemExit(main())
