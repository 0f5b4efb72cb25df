"""CGM node: transmits the measured state on ``/cgm/measurement`` only when due.

Parameters: ``system_file`` (for the output matrix C: glucose = 110 + C x), ``steps``,
``mode`` (``lockstep`` or ``realtime``).
"""

from __future__ import annotations

import numpy as np
from aps_common.graph_node import GraphNode
from aps_common.node_main import run_node
from aps_common.params import ParamError, declare, require_choice, require_file, require_int
from aps_common.stamp import step_time
from aps_common.topics import CGM_MEASUREMENT, PLANT_STATE, SAFETY_EVENTS, TRANSMISSION_REQUEST
from aps_msgs.msg import CgmMeasurement, PlantState, SafetyEvent, TransmissionRequest
from aps_offline.system import ConfigError, load_system

from .sensor import CgmLogic

DEFAULTS = {"system_file": "", "steps": 288, "mode": "lockstep"}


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
        self.logic = CgmLogic(self.system.n)
        self.logic.restore(self.persisted.get("logic", {}))
        self.samples: dict[int, np.ndarray] = {}
        self.t = self.resume_step or 0
        self.output(CGM_MEASUREMENT, CgmMeasurement)
        self.output(SAFETY_EVENTS, SafetyEvent)
        self.input(PLANT_STATE, PlantState, self._on_state)
        self.input(TRANSMISSION_REQUEST, TransmissionRequest, self._on_request)

    def persist_extra(self) -> dict:
        return {"logic": self.logic.snapshot()}

    def _on_state(self, msg: PlantState) -> None:
        self.samples[msg.step] = np.asarray(msg.state, dtype=float)

    def _on_request(self, msg: TransmissionRequest) -> None:
        reason = self.logic.on_request(msg.acknowledged_sequence, msg.next_transmission_step)
        if reason is not None:
            self.publish(SAFETY_EVENTS, SafetyEvent(
                stamp=step_time(msg.step, self.sample_time_min), step=msg.step,
                source_node="cgm", kind=SafetyEvent.REJECTED_MESSAGE, reason=reason))

    def _sample(self, t: int) -> None:
        x = self.samples.pop(t)
        tx = self.logic.on_sample(t, x)
        if tx is not None:
            glucose = self.system.glucose(x)
            self.publish(CGM_MEASUREMENT, CgmMeasurement(
                stamp=step_time(t, self.sample_time_min), step=t, glucose_mg_dl=glucose,
                state=x.tolist(), transmission_index=tx.index, sequence=tx.sequence))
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
