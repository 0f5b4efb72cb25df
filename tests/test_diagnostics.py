"""/diagnostics arrays: the publisher's in-place update equals a freshly built array."""

from __future__ import annotations

from aps_common.diagnostics import ERROR, OK, WARN, Status, _shape, to_message, update_message
from aps_common.stamp import step_time
from rclpy.serialization import serialize_message


def statuses(step: int, level: int, flag: bool) -> list[Status]:
    return [Status("pump: delivery", level, f"message {step}",
                   {"buffer_depth_steps": step % 4, "fallback": flag, "ratio": step / 7}),
            Status("pump: other", OK, "", {"n": step}, hardware_id="hw")]


def test_update_in_place_serializes_as_a_fresh_array() -> None:
    msg = to_message(step_time(0), statuses(0, OK, False))
    for step, level, flag in [(1, WARN, True), (2, ERROR, False), (3, OK, True)]:
        new = statuses(step, level, flag)
        assert _shape(new) == _shape(statuses(0, OK, False))
        update_message(msg, step_time(step), new)
        assert serialize_message(msg) == serialize_message(to_message(step_time(step), new))


def test_shape_tells_a_changed_structure() -> None:
    a = [Status("controller: decision", OK, "", {"policy": "x"})]
    b = [Status("controller: decision", OK, "", {"policy": "x", "latency_ms_last": 0.1})]
    assert _shape(a) != _shape(b)
