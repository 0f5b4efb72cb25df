"""Simulated time: step index <-> ``builtin_interfaces/Time``."""

from __future__ import annotations

from builtin_interfaces.msg import Time


def step_time(step: int, sample_time_min: float = 5.0) -> Time:
    """The simulated time of ``step``: ``step * sample_time_min`` minutes after t = 0."""
    ns = round(step * sample_time_min * 60e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
