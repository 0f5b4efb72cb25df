"""The ``SafetyEvent`` a node publishes: one builder for every node, so that the code of a
refusal (:mod:`aps_common.reasons`) and the refused message's topic always go with it; and the
budget that keeps a flood of refused messages from turning into a flood of events.

Why a budget: every refused message used to cost a published event and a log line, and the
monitor and the recorder then took every event too. Under a flood of forged messages (tried:
2,251 forged messages a second on the loop's input topics) that work, not the refusals
themselves, delayed the loop by seconds (issue 19). So per step, the first
:data:`REPORTED_PER_STEP` refusals of each (topic, code) are reported one by one (event and log
line, as before), and the others only counted and reported as one event whose ``count`` says
how many it stands for, published before the node's StepSync of that step (so the lockstep
counts and the bag stay exact). Every refusal is still counted once by the monitor (it adds
``count``).
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from .reasons import event_code
from .stamp import step_time

#: Refusals per (topic, code) and step reported one by one; the rest as one aggregate.
REPORTED_PER_STEP = 4


def safety_event(step: int, sample_time_min: float, source: str, kind: int, reason: str,
                 topic: str = "") -> Any:
    """The event of ``kind`` at ``step`` from node ``source``; ``topic``: a rejected
    message's topic."""
    from aps_msgs.msg import SafetyEvent  # here: the bag tools read events without aps_msgs

    return SafetyEvent(stamp=step_time(step, sample_time_min), step=step, source_node=source,
                       kind=kind, reason=str(reason), code=event_code(reason, SafetyEvent),
                       topic=topic, count=1)


def aggregate_event(step: int, sample_time_min: float, source: str, topic: str, code: int,
                    count: int) -> Any:
    """One REJECTED_MESSAGE event standing for ``count`` refusals of ``code`` on ``topic``
    during ``step`` that were not reported one by one."""
    from aps_msgs.msg import SafetyEvent

    return SafetyEvent(stamp=step_time(max(step, 0), sample_time_min), step=step,
                       source_node=source, kind=SafetyEvent.REJECTED_MESSAGE,
                       reason=f"{count} more refused messages on {topic} during step {step} "
                              "(counted, not reported one by one)",
                       code=code, topic=topic, count=count)


def event_weight(msg: Any) -> int:
    """How many refusals (or events) ``msg`` stands for: its ``count``, 1 when 0 or absent (a
    bag recorded before the field existed, decoded with its own schema)."""
    return max(1, int(getattr(msg, "count", 0)))


class RejectionBudget:
    """Which refusals a node reports one by one (see the module docstring).

    Keys are (topic, code): both come from fixed sets (the node's input topics, the
    ``CODE_*`` constants), never from a message's content, so a forger cannot grow it."""

    def __init__(self, per_step: int = REPORTED_PER_STEP) -> None:
        if per_step < 1:
            raise ValueError(f"per_step must be >= 1, got {per_step}")
        self.per_step = per_step
        self._reported: Counter = Counter()
        self._held: Counter = Counter()

    def offer(self, topic: str, code: int) -> bool:
        """A refusal of ``code`` on ``topic`` now: True to report it one by one, False when
        the step's budget for that pair is spent (it is counted for :meth:`flush`)."""
        key = (topic, int(code))
        if self._reported[key] < self.per_step:
            self._reported[key] += 1
            return True
        self._held[key] += 1
        return False

    def flush(self) -> list[tuple[str, int, int]]:
        """The step is over: (topic, code, count) of the refusals held back, in a fixed
        order, and a fresh budget for the next step."""
        held = sorted((t, c, n) for (t, c), n in self._held.items())
        self._reported.clear()
        self._held.clear()
        return held
