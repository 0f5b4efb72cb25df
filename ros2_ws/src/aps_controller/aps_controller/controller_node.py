"""Controller node: on each CGM transmission, an insulin schedule and the next transmission.

Parameters: ``system_file``; ``policy`` (periodic, self-triggered, schedule, adaptive,
loss-tolerant); ``schedule`` (int list for ``policy: schedule``, validated against α at
start-up); ``adaptive_max``; ``rho`` (input weight); ``tail_steps`` (best-effort inputs
planned beyond the robust ones, default 0); ``schedule_copies`` (messages per
schedule, 0: the policy's, 2 for loss-tolerant); ``steps``; ``mode``; ``auth_key_file``.
The decision itself is :meth:`aps_controller.decision.Controller.decide`.
"""

from __future__ import annotations

import math

import numpy as np
from aps_common import auth
from aps_common.graph_node import GraphNode
from aps_common.node_main import run_node
from aps_common.params import (
    ParamError,
    declare,
    require_choice,
    require_file,
    require_float,
    require_int,
    require_key_file,
)
from aps_common.stamp import step_time
from aps_common.topics import CGM_MEASUREMENT, SAFETY_EVENTS, SCHEDULE, TRANSMISSION_REQUEST
from aps_msgs.msg import CgmMeasurement, InsulinSchedule, SafetyEvent, TransmissionRequest
from aps_offline.design import load_design
from aps_offline.schedule import ScheduleError
from aps_offline.system import ConfigError

from .decision import POLICIES, Controller, Decision, check_measurement

DEFAULTS = {"system_file": "", "policy": "self-triggered", "schedule": [0],
            "adaptive_max": 0, "rho": 1e-2, "tail_steps": 0, "schedule_copies": 0, "steps": 288, "mode": "lockstep",
            "auth_key_file": ""}


class ControllerNode(GraphNode):
    """The controller of the artificial pancreas."""

    def __init__(self) -> None:
        super().__init__("controller", upstream=("cgm",))
        p = declare(self, DEFAULTS)
        policy = require_choice(p, "policy", POLICIES)
        try:
            design = load_design(require_file(p, "system_file"))
        except ConfigError as exc:
            raise ParamError("system_file", str(exc)) from None
        self.steps = require_int(p, "steps", 1)
        self.mode = require_choice(p, "mode", ("lockstep", "realtime"))
        try:
            self.ctrl = Controller(design.system, design.C, design.alpha, policy,
                                   schedule=list(p["schedule"]) if policy == "schedule" else None,
                                   horizon_steps=self.steps,
                                   adaptive_max=require_int(p, "adaptive_max", 0) or None,
                                   rho=require_float(p, "rho", minimum=0.0),
                                   tail_steps=require_int(p, "tail_steps", 0),
                                   schedule_copies=require_int(p, "schedule_copies", 0) or None)
        except (ScheduleError, ValueError) as exc:
            name = "schedule" if isinstance(exc, ScheduleError) else "policy"
            raise ParamError(name, str(exc)) from None
        self.key = require_key_file(p, "auth_key_file")
        self.sample_time_min = design.system.sample_time_min
        # Restored after a restart: schedules must keep increasing sequence numbers.
        self.sequence = int(self.persisted.get("sequence", 0))
        self.last_measurement_seq = int(self.persisted.get("last_measurement_seq", -1))
        self.expected_step = int(self.persisted.get("expected_step", 0))
        self.t = self.resume_step or 0
        self.pending: dict[int, CgmMeasurement] = {}
        self.last_decision: Decision | None = None  # only the last: no growth per step
        # Build and warm the QPs before the run so the first decision is as fast as the rest.
        x0 = np.zeros(design.system.n)
        self.ctrl.decide(0, x0)  # the problem this policy solves inside C∞
        self.ctrl.planner.plan(x0, self.ctrl.alpha + self.ctrl.tail_steps, hard_steps=0)
        self.output(SCHEDULE, InsulinSchedule)
        self.output(TRANSMISSION_REQUEST, TransmissionRequest)
        self.output(SAFETY_EVENTS, SafetyEvent)
        self.input(CGM_MEASUREMENT, CgmMeasurement, self._on_measurement)
        self.get_logger().info(f"policy {policy}, alpha {design.alpha}, "
                               f"C∞ with {design.C.n_constraints} facets")

    def _event(self, step: int, kind: int, reason: str) -> None:
        self.publish(SAFETY_EVENTS, SafetyEvent(
            stamp=step_time(step, self.sample_time_min), step=step, source_node="controller",
            kind=kind, reason=reason))

    def persist_extra(self) -> dict:
        return {"sequence": self.sequence, "last_measurement_seq": self.last_measurement_seq,
                "expected_step": self.expected_step}

    def _on_measurement(self, msg: CgmMeasurement) -> bool:
        """Validate on arrival. Returns False (not the CGM's: it must not advance the
        barrier) for unreadable or replayed messages: wrong length, non-finite values, a stale
        or repeated sequence number. Readable ones with implausible content are rejected
        too, but still count as the CGM's transmission."""
        reason = check_measurement(list(msg.state), msg.glucose_mg_dl, self.ctrl.system)
        readable = len(msg.state) == self.ctrl.system.n and all(
            math.isfinite(v) for v in (*msg.state, msg.glucose_mg_dl))
        fresh = msg.sequence > self.last_measurement_seq
        if readable and not fresh:
            reason = (f"stale or repeated sequence {msg.sequence} "
                      f"(last {self.last_measurement_seq})")
        if readable and fresh:
            self.last_measurement_seq = msg.sequence
        if reason is not None:
            self.get_logger().warning(f"rejected measurement at step {msg.step}: {reason}")
            self._event(msg.step, SafetyEvent.REJECTED_MESSAGE, f"measurement rejected: {reason}")
            return readable and fresh
        if self.mode == "realtime":
            self._handle(msg)
        else:
            self.pending[msg.step] = msg
        return True

    def _handle(self, msg: CgmMeasurement) -> None:
        d = self.ctrl.decide(msg.step, np.asarray(msg.state, dtype=float))
        self.expected_step = d.next_transmission_step
        self.last_decision = d
        if not d.inside_invariant:
            self._event(msg.step, SafetyEvent.STATE_OUTSIDE_INVARIANT,
                        "measured state outside C∞: transmitting every step until back inside")
        inputs = d.inputs.reshape(-1).tolist()
        policy = self.ctrl.policy
        for _ in range(d.copies):  # copies: one plan, each with its own sequence and tag
            self.sequence += 1
            sched = InsulinSchedule(
                stamp=step_time(msg.step, self.sample_time_min), step=msg.step,
                start_step=msg.step, input_dim=self.ctrl.system.m, inputs=inputs,
                next_transmission_step=d.next_transmission_step, sequence=self.sequence,
                policy=policy)
            if self.key is not None:
                sched.auth_tag = list(auth.sign(self.key, auth.schedule_bytes(
                    msg.step, msg.step, self.ctrl.system.m, inputs, d.next_transmission_step,
                    self.sequence, policy)))
            self.publish(SCHEDULE, sched)
        self.publish(TRANSMISSION_REQUEST, TransmissionRequest(
            stamp=step_time(msg.step, self.sample_time_min), step=msg.step,
            next_transmission_step=d.next_transmission_step, sequence=self.sequence,
            acknowledged_sequence=msg.sequence))

    def progress(self) -> None:
        if self.mode != "lockstep":
            return
        while self.t < self.steps and self.barrier.ready(self.t):
            t = self.t
            self.barrier.forget_before(t)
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


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run aps_controller controller``)."""
    return run_node(ControllerNode, "controller", args)


if __name__ == "__main__":
    raise SystemExit(main())
