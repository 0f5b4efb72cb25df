"""Transmission schedules and the energy they save.

A schedule is the sorted list of steps at which the CGM transmits. It is valid for a safe
time α when it starts at 0 and every gap between consecutive transmissions is at most α:
the open-loop sequence chosen at one transmission keeps the state in C∞ until the next.

Energy is counted in transmissions: transmitting every α steps over N steps takes
``ceil(N / α)`` transmissions instead of N, a reduction of ``1 - ceil(N/α)/N``; for α = 3 and
N divisible by 3 that is 2/3 = 66.67 % (the paper prints 67.67 %, a slip).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence


class ScheduleError(ValueError):
    """An invalid transmission schedule; ``str()`` is one line naming the problem."""


def validate_schedule(schedule: Sequence[int], alpha: int) -> list[int]:
    """Check that ``schedule`` is sorted integers from 0 with every gap ``<= alpha``."""
    if alpha < 1:
        raise ScheduleError(f"safe time alpha = {alpha} admits no schedule")
    if len(schedule) == 0:
        raise ScheduleError("schedule is empty")
    out: list[int] = []
    for i, s in enumerate(schedule):
        if isinstance(s, bool) or not isinstance(s, int) and not (
            isinstance(s, float) and s.is_integer()
        ):
            raise ScheduleError(f"schedule entry {i} ({s!r}) is not an integer step")
        out.append(int(s))
    if out[0] != 0:
        raise ScheduleError(f"schedule must start at step 0, starts at {out[0]}")
    for a, b in itertools.pairwise(out):
        if b <= a:
            raise ScheduleError(f"schedule is not strictly increasing at {a} -> {b}")
        if b - a > alpha:
            raise ScheduleError(f"gap of {b - a} between steps {a} and {b} exceeds alpha = {alpha}")
    return out


def gaps(schedule: Sequence[int]) -> list[int]:
    """Differences between consecutive transmission steps."""
    return [b - a for a, b in itertools.pairwise(schedule)]


def extend_schedule(schedule: Sequence[int], horizon: int) -> list[int]:
    """Repeat a finite schedule's last gap pattern cyclically up to ``horizon`` steps.

    The paper writes Λ1 = {0, 2, 4, 7, 10, ...}; the given prefix is used as is and then its
    gaps are repeated in order until the horizon is covered.
    """
    s = list(schedule)
    g = gaps(s) or [1]
    i = 0
    while s[-1] + g[i % len(g)] < horizon:
        s.append(s[-1] + g[i % len(g)])
        i += 1
    return [x for x in s if x < horizon]


def transmissions_periodic(horizon: int, period: int = 1) -> int:
    """Transmissions of a period-``period`` scheme over ``horizon`` steps: ``ceil(N/period)``."""
    return math.ceil(horizon / period)


def reduction_percent(transmissions: int, horizon: int) -> float:
    """Percent fewer transmissions than transmitting at every one of ``horizon`` steps."""
    return 100.0 * (1.0 - transmissions / horizon)
