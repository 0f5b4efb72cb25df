"""CGM node: transmits glucose samples on ``/cgm/measurement`` only when due.

It reads the sensor (the plant's ``cgm_mg_dl``, noise included) every step and sends, at a
transmission, every sample since the last acknowledged one (:mod:`aps_cgm.sensor`). A meal
announcement (``/meal/announcement``) wakes it for a transmission at the meal's step. A
request's guard tube (policies ``...+guard``) wakes it at a sample outside the tube
(:mod:`aps_cgm.guard`; a ``GUARD_WAKE`` safety event each).

Parameters: ``system_file`` (sample time, and the design's α), ``steps``, ``mode``
(``lockstep`` or ``realtime``), ``max_backfill`` (samples kept for backfill, default 288),
``max_sleep_steps`` (longest sleep the CGM accepts; 0: the design's α),
``clinical_max_sleep_steps`` (an upper bound on it whatever α says, default 12 = 1 h),
``auth_key_file`` (the CGM's key: signs transmissions; empty: unauthenticated run),
``peer_key_files`` (``controller=PATH,plant=PATH``: verifies transmission requests and the
announcer's meal announcements, which wake it),
``freshness_steps`` (largest |request step - own step| accepted, default 12),
``tx_energy_mj`` (battery energy one transmission is assumed to cost, for the diagnostics'
estimate; an assumption to set from the transmitter's data sheet, default 1 mJ).
"""

from __future__ import annotations

from typing import Any

from aps_common import auth
from aps_common.diagnostics import OK, Status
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
    require_peer_keys,
)
from aps_common.reasons import Reason, prefixed
from aps_common.stamp import step_time
from aps_common.topics import (
    CGM_MEASUREMENT,
    MEAL_ANNOUNCEMENT,
    PLANT_STATE,
    SAFETY_EVENTS,
    TRANSMISSION_REQUEST,
)
from aps_msgs.msg import (
    CgmMeasurement,
    CgmSample,
    MealAnnouncement,
    PlantState,
    SafetyEvent,
    TransmissionRequest,
)
from aps_offline.system import ConfigError, load_system

from .guard import GuardTube, tube_of_request, wake_if_outside
from .sensor import MAX_BACKFILL, CgmLogic, Transmission

DEFAULTS = {"system_file": "", "steps": 288, "mode": "lockstep", "max_backfill": MAX_BACKFILL,
            "max_sleep_steps": 0, "clinical_max_sleep_steps": 12, "auth_key_file": "",
            "peer_key_files": "", "freshness_steps": 12, "tx_energy_mj": 1.0}


def measurement_message(tx: Transmission, sample_time_min: float,
                        key: bytes | None = None) -> CgmMeasurement:
    """The message of one transmission (signed with ``key`` if given)."""
    msg = CgmMeasurement(
        stamp=step_time(tx.step, sample_time_min), step=tx.step,
        samples=[CgmSample(step=s.step, glucose_mg_dl=s.glucose_mg_dl, quality=s.quality)
                 for s in tx.samples],
        transmission_index=tx.index, sequence=tx.sequence)
    if key is not None:
        msg.auth_tag = list(auth.sign(key, auth.measurement_content(msg)))
    return msg


class CgmNode(GraphNode):
    """The continuous glucose monitor."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("cgm", upstream=("plant", "controller"), **kwargs)
        p = declare(self, DEFAULTS)
        try:
            self.system = load_system(require_file(p, "system_file"))
        except ConfigError as exc:
            raise ParamError("system_file", str(exc)) from None
        self.steps = require_int(p, "steps", 1)
        self.mode = require_choice(p, "mode", ("lockstep", "realtime"))
        self.sample_time_min = self.system.sample_time_min
        clinical = require_int(p, "clinical_max_sleep_steps", 1)
        max_sleep = require_int(p, "max_sleep_steps", 0)
        if max_sleep == 0:
            from aps_offline.design import load_design

            max_sleep = load_design(p["system_file"]).alpha
        self.logic = CgmLogic(require_int(p, "max_backfill", 1), min(max_sleep, clinical))
        self.logic.restore(self.persisted.get("logic", {}))
        self.guard = GuardTube()
        self.guard.restore(self.persisted.get("guard", {}))
        self.key = require_key_file(p, "auth_key_file")
        peers = require_peer_keys(p, "peer_key_files", ("controller", "plant"),
                                  self.key is not None)
        window = require_int(p, "freshness_steps", 1)
        self.requests = auth.Verifier(peers["controller"], window,
                                      int(self.persisted.get("last_request_seq", -1)))
        self.announcements = auth.Verifier(peers["plant"], window,
                                           int(self.persisted.get("last_announcement_seq", -1)))
        self.samples: dict[int, float] = {}
        self.t = self.resume_step or 0
        self.output(CGM_MEASUREMENT, CgmMeasurement)
        self.output(SAFETY_EVENTS, SafetyEvent)
        # After a restart, the readings of the steps the transmitter was down for come from
        # the sensor's history (transient-local): kept for backfill, not transmitted.
        self.input(PLANT_STATE, PlantState, self._on_state, keep_history=True)
        self.input(TRANSMISSION_REQUEST, TransmissionRequest, self._on_request)
        # A meal announcement wakes the sensor for a reading at its step (the carbohydrate
        # goes to the controller only; the CGM uses just the step).
        self.input(MEAL_ANNOUNCEMENT, MealAnnouncement, self._on_announcement)
        tx_energy = require_float(p, "tx_energy_mj", minimum=0.0)
        self.enable_diagnostics(lambda: cgm_status(self.logic, self.t + 1, tx_energy,
                                                   self.guard.wakes), self.mode)

    def persist_extra(self) -> dict:
        return {"logic": self.logic.snapshot(), "guard": self.guard.snapshot(),
                "last_request_seq": self.requests.last_sequence,
                "last_announcement_seq": self.announcements.last_sequence}

    def _on_state(self, msg: PlantState) -> None:
        if self.resume_step is not None and msg.step < self.resume_step:
            if msg.step > int(self.persisted.get("step", -1)):
                self.logic.record(int(msg.step), float(msg.cgm_mg_dl))
            return
        self.samples[msg.step] = float(msg.cgm_mg_dl)

    def _on_announcement(self, msg: MealAnnouncement) -> bool:
        """A meal announcement wakes the CGM for its step; False (not the announcer's: it must
        not advance the barrier, nor wake the CGM) when unauthenticated, replayed or stale."""
        try:
            reason = self.announcements.check(lambda: auth.announcement_content(msg),
                                              bytes(msg.auth_tag), msg.sequence, msg.step, self.t)
        except (OverflowError, ValueError, TypeError) as exc:
            reason = Reason(f"malformed announcement: {exc}", "malformed")
        if reason is not None:
            self.reject(msg.step, prefixed("meal announcement rejected", reason),
                        MEAL_ANNOUNCEMENT,
                        f"rejected meal announcement seq {msg.sequence}: {reason}")
            return False
        self.logic.wake(int(msg.step))
        return True

    def _on_request(self, msg: TransmissionRequest) -> bool:
        """A request from the controller; False (not the controller's: it must not advance
        the barrier) when unauthenticated, replayed or stale."""
        refused = self.logic.sleeps_refused
        reason, authentic = accept_request(self.requests, self.logic, msg, self.t, self.guard)
        if reason is not None:
            log = ""
            if not authentic:
                log = f"rejected request seq {msg.sequence}: {reason}"
                reason = prefixed("request rejected", reason)
            self.reject(msg.step, reason, TRANSMISSION_REQUEST, log)
            return authentic
        if self.logic.sleeps_refused > refused:
            self.event(msg.step, SafetyEvent.SLEEP_REFUSED,
                        f"sleep until step {msg.next_transmission_step} refused: longer than "
                        f"{self.logic.max_sleep} steps; transmitting at {self.logic.next_step}")
        return True

    def _sample(self, t: int) -> None:
        g = self.samples.pop(t)
        left = wake_if_outside(self.guard, self.logic, t, g)
        if left is not None:
            self.event(t, SafetyEvent.GUARD_WAKE,
                        f"sample {g:.1f} mg/dL of step {t} outside the guard's tube "
                        f"[{left[0]:.1f}, {left[1]:.1f}]: transmitting now")
        tx = self.logic.on_sample(t, g)
        if tx is not None:
            self.guard.clear()
            self.publish(CGM_MEASUREMENT, measurement_message(tx, self.sample_time_min,
                                                              self.key))
        self.publish_sync(t)

    def progress(self) -> None:
        # Step t needs the plant's sample of t and the controller's answer to step t-1.
        while self.t < self.steps and self.t in self.samples and (
            self.mode == "realtime" or (
                self.barrier.ready(self.t, ("plant",))
                and (self.t == 0 or self.barrier.ready(self.t - 1, ("controller",))))):
            self.barrier.forget_before(self.t - 1)
            self.release_delayed(self.t)
            self._sample(self.t)
            self.t += 1


def accept_request(verifier: auth.Verifier, logic: CgmLogic, msg: Any, now: int,
                   guard: GuardTube | None = None) -> tuple[str | None, bool]:
    """A transmission request (any object with its fields) at the CGM's step ``now``: (why it
    is refused or None, whether it is the controller's). Its sequence is recorded only when
    the CGM takes it: a signed request refused for its content (an acknowledgement of a
    transmission other than the one awaited, a malformed tube) is the controller's, but
    recording it would make the controller's next genuine request look stale, and the CGM
    would transmit every step from then on. A request taken sets ``guard``'s tube (empty:
    no guard for this sleep)."""
    try:
        reason = verifier.check(lambda: auth.request_content(msg), bytes(msg.auth_tag),
                                msg.sequence, msg.step, now, commit=False)
    except (OverflowError, ValueError, TypeError) as exc:  # fields out of range: malformed
        reason = Reason(f"malformed request: {exc}", "malformed")
    if reason is not None:
        return reason, False
    tube = tube_of_request(msg.step, msg.next_transmission_step, msg.tube_lower_mg_dl,
                           msg.tube_upper_mg_dl)
    if isinstance(tube, Reason):
        return tube, True
    reason = logic.on_request(msg.acknowledged_sequence, msg.next_transmission_step)
    if reason is None:
        verifier.commit(msg.sequence)
        if guard is not None:
            guard.set(int(msg.step) + 1, tube)
    return reason, True


def cgm_status(logic: CgmLogic, steps_done: int, tx_energy_mj: float,
               guard_wakes: int = 0) -> list[Status]:
    """The CGM's diagnostics: transmissions and samples sent, the guard's wakes, estimated
    battery use (``tx_energy_mj`` per transmission) against a periodic CGM (one per step)."""
    used = logic.transmissions * tx_energy_mj
    return [Status("cgm: transmitter", OK,
                   f"{logic.transmissions} transmissions in {steps_done} steps",
                   {"transmissions": logic.transmissions, "samples_sent": logic.samples_sent,
                    "retries": logic.retries, "sleeps_refused": logic.sleeps_refused,
                    "guard_wakes": guard_wakes,
                    "next_transmission_step": logic.next_step,
                    "energy_per_transmission_mJ": tx_energy_mj,
                    "battery_used_mJ": used,
                    "battery_used_periodic_mJ": steps_done * tx_energy_mj})]


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run aps_cgm cgm`` or ``python -m aps_cgm.cgm_node``)."""
    return run_node(CgmNode, "cgm", args)


if __name__ == "__main__":
    raise SystemExit(main())
