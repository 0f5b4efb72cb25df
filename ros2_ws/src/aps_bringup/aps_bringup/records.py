"""What the monitor records: the topics it subscribes to and its compact per-step tables
(8 bytes a value, not a ROS message object per step)."""

from __future__ import annotations

from array import array
from collections.abc import Sequence

import numpy as np
from aps_common.topics import (
    CGM_MEASUREMENT,
    ESTIMATE,
    MEAL_ANNOUNCEMENT,
    NODES,
    PLANT_STATE,
    PUMP_DELIVERY,
    SAFETY_EVENTS,
    SCHEDULE,
    TRANSMISSION_REQUEST,
    sync_topic,
)
from aps_msgs.msg import (
    CgmMeasurement,
    InsulinSchedule,
    MealAnnouncement,
    PlantState,
    PumpDelivery,
    SafetyEvent,
    StateEstimate,
    StepSync,
    TransmissionRequest,
)

SYNC_TOPICS = {sync_topic(n): StepSync for n in (*NODES, "injector", "rogue")}
MONITORED = {PLANT_STATE: PlantState, CGM_MEASUREMENT: CgmMeasurement,
             TRANSMISSION_REQUEST: TransmissionRequest, SCHEDULE: InsulinSchedule,
             PUMP_DELIVERY: PumpDelivery, SAFETY_EVENTS: SafetyEvent, ESTIMATE: StateEstimate,
             MEAL_ANNOUNCEMENT: MealAnnouncement,
             **SYNC_TOPICS}


class StepTable:
    """Float rows indexed by step, grown by doubling as steps arrive: what the monitor keeps
    per step (8 bytes per value, not a ROS message object per step). A later row for the
    same step replaces the earlier one, as a dict would."""

    def __init__(self, width: int) -> None:
        self.width = width
        self.rows = np.zeros((0, width))
        self.have = np.zeros(0, dtype=bool)

    def set(self, step: int, values: Sequence[float]) -> None:
        """Store the row of ``step`` (a step < 0 is ignored)."""
        if step < 0:
            return
        if step >= len(self.have):
            size = max(64, 2 * len(self.have), step + 1)
            rows, have = np.zeros((size, self.width)), np.zeros(size, dtype=bool)
            rows[:len(self.have)], have[:len(self.have)] = self.rows, self.have
            self.rows, self.have = rows, have
        self.rows[step] = values
        self.have[step] = True

    def steps(self) -> list[int]:
        """The steps with a row, in order."""
        return np.flatnonzero(self.have).tolist()

    def __contains__(self, step: int) -> bool:
        return 0 <= step < len(self.have) and bool(self.have[step])

    def __len__(self) -> int:
        return int(self.have.sum())


class PairLog:
    """An append-only list of integer pairs in two ``array('q')`` columns (16 bytes a pair
    instead of a tuple of two Python ints)."""

    def __init__(self) -> None:
        self.a, self.b = array("q"), array("q")

    def append(self, a: int, b: int) -> None:
        """Add the pair (a, b)."""
        self.a.append(a)
        self.b.append(b)

    def pairs(self) -> list[tuple[int, int]]:
        """All pairs, in order."""
        return list(zip(self.a, self.b))
