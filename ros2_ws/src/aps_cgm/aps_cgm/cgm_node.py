"""CGM node: transmits glucose samples on ``/cgm/measurement`` only when due.

It reads the sensor (the plant's ``cgm_mg_dl``, noise included) every step and sends, at a
transmission, every sample since the last acknowledged one (:mod:`aps_cgm.sensor`).

Parameters: ``system_file`` (sample time), ``steps``, ``mode`` (``lockstep`` or
``realtime``), ``max_backfill`` (samples kept for backfill, default 288).
"""

from __future__ import annotations

from aps_common.graph_node import GraphNode
from aps_common.node_main import run_node
from aps_common.params import ParamError, declare, require_choice, require_file, require_int
from aps_common.stamp import step_time
from aps_common.topics import CGM_MEASUREMENT, PLANT_STATE, SAFETY_EVENTS, TRANSMISSION_REQUEST
from aps_msgs.msg import CgmMeasurement, CgmSample, PlantState, SafetyEvent, TransmissionRequest
from aps_offline.system import ConfigError, load_system

from .sensor import MAX_BACKFILL, CgmLogic, Transmission

DEFAULTS = {"system_file": "", "steps": 288, "mode": "lockstep", "max_backfill": MAX_BACKFILL}


def measurement_message(tx: Transmission, sample_time_min: float) -> CgmMeasurement:
    """The message of one transmission."""
    return CgmMeasurement(
        stamp=step_time(tx.step, sample_time_min), step=tx.step,
        samples=[CgmSample(step=s.step, glucose_mg_dl=s.glucose_mg_dl, quality=s.quality)
                 for s in tx.samples],
        transmission_index=tx.index, sequence=tx.sequence)


class CgmNode(GraphNode):
    """The continuous glucose monitor."""

    def __init__(self) -> None:
        super().__init__("cgm", upstream=("plant", "controller"))
        p = declare(self, DEFAULTS)
        try:
            self.system = load_system(require_file(p, "system_file"))
        except ConfigError as exc:
            raise ParamError("system_file", str(exc)) from None
        self.steps = require_int(p, "steps", 1)
        self.mode = require_choice(p, "mode", ("lockstep", "realtime"))
        self.sample_time_min = self.system.sample_time_min
        self.logic = CgmLogic(require_int(p, "max_backfill", 1))
        self.logic.restore(self.persisted.get("logic", {}))
        self.samples: dict[int, float] = {}
        self.t = self.resume_step or 0
        self.output(CGM_MEASUREMENT, CgmMeasurement)
        self.output(SAFETY_EVENTS, SafetyEvent)
        self.input(PLANT_STATE, PlantState, self._on_state)
        self.input(TRANSMISSION_REQUEST, TransmissionRequest, self._on_request)

    def persist_extra(self) -> dict:
        return {"logic": self.logic.snapshot()}

    def _on_state(self, msg: PlantState) -> None:
        self.samples[msg.step] = float(msg.cgm_mg_dl)

    def _on_request(self, msg: TransmissionRequest) -> None:
        reason = self.logic.on_request(msg.acknowledged_sequence, msg.next_transmission_step)
        if reason is not None:
            self.publish(SAFETY_EVENTS, SafetyEvent(
                stamp=step_time(msg.step, self.sample_time_min), step=msg.step,
                source_node="cgm", kind=SafetyEvent.REJECTED_MESSAGE, reason=reason))

    def _sample(self, t: int) -> None:
        tx = self.logic.on_sample(t, self.samples.pop(t))
        if tx is not None:
            self.publish(CGM_MEASUREMENT, measurement_message(tx, self.sample_time_min))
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


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run aps_cgm cgm`` or ``python -m aps_cgm.cgm_node``)."""
    return run_node(CgmNode, "cgm", args)


if __name__ == "__main__":
    raise SystemExit(main())
