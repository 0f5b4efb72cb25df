"""ROS-standard diagnostics: each node's ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics``.

A node hands :class:`DiagnosticsPublisher` a function returning its :class:`Status` list; the
publisher sends one array per finished step in lockstep (from ``GraphNode.publish_sync``, so
the step's StepSync counts include it) and one per second (wall clock) in realtime.
Levels keep ``diagnostic_msgs/DiagnosticStatus``'s meaning: OK, WARN (degraded but safe, e.g.
a pump on basal fallback), ERROR (the guarantee is at stake, e.g. a state outside C∞), STALE.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}
#: Realtime publication period (wall seconds), the usual diagnostics rate.
REALTIME_PERIOD_S = 1.0


@dataclass
class Status:
    """One component's status: ``name`` (``node: component``), a level, a message and
    key/value pairs (values are shown as text, as diagnostic_msgs/KeyValue requires)."""

    name: str
    level: int
    message: str
    values: dict[str, Any] = field(default_factory=dict)
    hardware_id: str = ""


def worst(levels: list[int]) -> int:
    """The most severe of ``levels`` (STALE counts below ERROR, as in diagnostic_aggregator
    for a component that still reports)."""
    rank = {OK: 0, STALE: 1, WARN: 2, ERROR: 3}
    return max(levels, key=rank.__getitem__, default=OK)


def _text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def to_message(stamp: Any, statuses: list[Status]) -> Any:
    """A DiagnosticArray with ``stamp`` (builtin_interfaces/Time) and ``statuses``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from std_msgs.msg import Header

    return DiagnosticArray(header=Header(stamp=stamp), status=[
        DiagnosticStatus(level=bytes([s.level]), name=s.name, message=s.message,
                         hardware_id=s.hardware_id,
                         values=[KeyValue(key=k, value=_text(v)) for k, v in s.values.items()])
        for s in statuses])


def _cdr_string(out: bytearray, text: str) -> None:
    """Append a CDR string: 4-aligned uint32 length (with the NUL), the bytes, a NUL."""
    b = text.encode()
    out += b"\0" * (-len(out) % 4)  # the 4-byte encapsulation keeps offsets 4-aligned
    out += struct.pack("<I", len(b) + 1)
    out += b
    out += b"\0"


def serialize(stamp: Any, statuses: list[Status]) -> bytes:
    """The CDR bytes (little-endian, as rmw_fastrtps writes them) of
    ``to_message(stamp, statuses)``: published as they are, without building the nested
    messages rclpy would convert and serialize at every step (most of what a node's
    diagnostics cost per step). Alignment padding is zero (rmw leaves it uninitialized)."""
    out = bytearray(b"\0\x01\0\0")
    out += struct.pack("<iI", stamp.sec, stamp.nanosec)
    _cdr_string(out, "")  # header.frame_id
    out += b"\0" * (-len(out) % 4)
    out += struct.pack("<I", len(statuses))
    for st in statuses:
        out.append(st.level)
        _cdr_string(out, st.name)
        _cdr_string(out, st.message)
        _cdr_string(out, st.hardware_id)
        out += b"\0" * (-len(out) % 4)
        out += struct.pack("<I", len(st.values))
        for k, v in st.values.items():
            _cdr_string(out, k)
            _cdr_string(out, _text(v))
    return bytes(out)


class DiagnosticsPublisher:
    """Publishes ``collect()`` on ``/diagnostics`` through the node's counted outputs."""

    def __init__(self, node: Any, collect: Callable[[], list[Status]], mode: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType

        from .stamp import step_time
        from .topics import DIAGNOSTICS

        self.node, self.collect, self.mode = node, collect, mode
        self.last_step = -1
        self._topic, self._step_time = DIAGNOSTICS, step_time
        node.output(DIAGNOSTICS, DiagnosticArray)
        self._timer = None
        if mode == "realtime":
            self._timer = node.create_timer(REALTIME_PERIOD_S, self._tick,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_step(self, step: int) -> None:
        """Called as the node finishes ``step`` (before its StepSync)."""
        self.last_step = step
        if self.mode == "lockstep":
            self._publish(step)

    def _tick(self) -> None:
        if self.last_step >= 0:
            self._publish(self.last_step)

    def _publish(self, step: int) -> None:
        self.node.publish(self._topic, serialize(
            self._step_time(step, self.node.sample_time_min), self.collect()))
