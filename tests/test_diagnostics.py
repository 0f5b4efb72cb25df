"""/diagnostics arrays: the bytes the nodes publish decode to the array, with rclpy's layout
(same length; rclpy's alignment padding is uninitialized memory, so bytes are not compared)."""

from __future__ import annotations

import pytest
from aps_common.diagnostics import ERROR, OK, WARN, Status, serialize, to_message
from aps_common.stamp import step_time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message, serialize_message


def statuses(step: int, level: int, flag: bool) -> list[Status]:
    return [Status("pump: delivery", level, f"message {step}" * (step % 3),
                   {"buffer_depth_steps": step % 4, "fallback": flag, "ratio": step / 7,
                    "ünïcode µ": "C∞"}),
            Status("pump: other", OK, "", {}, hardware_id="hw" * step),
            Status("c", STALE_LEVEL, "x" * step, {"k" * step: "v"})]


STALE_LEVEL = 3


@pytest.mark.parametrize("step", range(8))
@pytest.mark.parametrize("level", [OK, WARN, ERROR])
def test_serialize_equals_rclpy(step: int, level: int) -> None:
    st = statuses(step, level, step % 2 == 0)
    check(step, st)


def check(step: int, st: list[Status]) -> None:
    ours, want = serialize(step_time(step), st), to_message(step_time(step), st)
    assert deserialize_message(ours, DiagnosticArray) == want
    assert len(ours) == len(serialize_message(want))


def test_empty_array() -> None:
    check(5, [])
