"""The ``SafetyEvent`` a node publishes: one builder for every node, so that the code of a
refusal (:mod:`aps_common.reasons`) and the refused message's topic always go with it."""

from __future__ import annotations

from aps_msgs.msg import SafetyEvent

from .reasons import event_code
from .stamp import step_time


def safety_event(step: int, sample_time_min: float, source: str, kind: int, reason: str,
                 topic: str = "") -> SafetyEvent:
    """The event of ``kind`` at ``step`` from node ``source``; ``topic``: a rejected
    message's topic."""
    return SafetyEvent(stamp=step_time(step, sample_time_min), step=step, source_node=source,
                       kind=kind, reason=str(reason), code=event_code(reason, SafetyEvent),
                       topic=topic)
