"""Recorder node: every topic of the graph into a rosbag2 bag (MCAP storage).

``ros2 run aps_bag recorder --ros-args -p output:=BAG_DIR`` (or ``aps-recorder``) subscribes,
with serialized (raw) subscriptions, to every topic in :data:`aps_common.topics.GRAPH_TOPICS`
and writes what arrives, as it arrives, with :class:`aps_bag.bagfile.BagWriter`. Subscription
QoS: reliable and keep-all (a slow recorder applies back-pressure instead of dropping) and
transient-local like every other subscriber of the graph, so that a publisher the recorder
matches late (a restarted node acts as soon as it has the latched start signal) still hands
over the history it published before the match (up to its depth,
:data:`aps_common.topics.HISTORY_DEPTH`) instead of losing it; every graph publisher is
transient-local. ``/run/info`` is latched (depth 1).

Parameters: ``output`` (bag directory; default ``rosbag2_<date-time>`` as rosbag2 names it),
``overwrite`` (replace an existing bag there), ``chunk_bytes`` (an MCAP chunk is closed and
flushed to the OS after this much message data), ``flush_period_s`` (and at least this often,
wall clock), ``compression`` (chunk compression: zstd, lz4, none), ``log_time`` (``stamp`` or
``clock``, below), ``use_sim_time`` (default true here).

Time axis (simulated time throughout). Every graph type starts with a ``stamp``: the simulated
time of the step the message belongs to, which is also each message's MCAP publish time.
``log_time: stamp`` (default) uses that stamp as the log time too, so the bag's timeline is the
simulation's, deterministic and in causal order (ties keep the order of reception).
``log_time: clock`` is ``ros2 bag record --use-sim-time``: the recorder's node clock (the last
``/clock`` it has seen) at reception, and the stamp while that clock is still 0. In lockstep
runs the simulation outpaces a Python recorder, so clock log times run ahead of the data by up
to ~20 steps (measured); hence the default. Types without a leading stamp always get the clock.

Progress: once the run has started, the recorder publishes on its sync topic a StepSync with
``step = RECORDER_STATUS_STEP`` (-2) whose counts are the messages written per topic; the
harness waits for these to cover everything published before it stops the other nodes.

Shutdown: SIGINT or SIGTERM stop the intake, the messages already delivered are drained
(until none has arrived for 0.3 s, at most 3 s), the MCAP file is finished and ``metadata.yaml`` written.
A SIGKILL leaves the chunks flushed so far; ``aps-bag reindex`` recovers them.

``~/stop`` (``std_srvs/srv/Trigger``, as rosbag2's recorder has a ``~/stop`` service): finish
the bag now, without stopping the process -- what a supervisor that did not start the
recorder (``aps-start`` under ``ros2 launch``) calls at the end of the run, once the recorder
has reported everything written. The messages already waiting in the subscriptions are taken
first; what arrives afterwards is not recorded; the reply's ``message`` is the bag directory.
"""

from __future__ import annotations

import struct
import time
from typing import Any

from aps_common.graph_node import RECORDER_STATUS_STEP, GraphNode
from aps_common.node_main import drain_until_quiet, run_node, take_backlog
from aps_common.params import ParamError, declare, require_choice, require_float, require_int
from aps_common.topics import DATA_QOS, GRAPH_TOPICS, LATCHED_QOS
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from . import msgdefs
from .bagfile import DEFAULT_CHUNK_BYTES, BagError, BagWriter, qos_dict

DEFAULTS = {"output": "", "overwrite": False, "chunk_bytes": DEFAULT_CHUNK_BYTES,
            "flush_period_s": 0.5, "compression": "zstd", "log_time": "stamp"}
STATUS_PERIOD_S = 0.05
TAKE_BATCH = 256
DRAIN_QUIET_S = 0.3
DRAIN_MAX_S = 3.0
#: What the recorder asks for on data topics (see the module docstring).
RECORD_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
STAMPED_FIRST = ("builtin_interfaces/Time", "builtin_interfaces/msg/Time", "std_msgs/Header",
                 "std_msgs/msg/Header", "Header")


def starts_with_stamp(msgtype: str) -> bool:
    """True if the type's first field is a Time (or a Header, whose first field is one)."""
    text = msgdefs.msg_text(msgtype) or msgdefs.message_definition(msgtype)
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        tokens = line.split()
        if len(tokens) >= 2 and "=" in tokens[1]:
            continue  # a constant
        return tokens[0] in STAMPED_FIRST
    return False


def stamp_ns(data: bytes) -> int:
    """The leading ``builtin_interfaces/Time`` of a CDR message, in ns (0 if unreadable)."""
    if len(data) < 12:
        return 0
    fmt = "<iI" if data[1] & 1 else ">iI"  # encapsulation: 0x0001 CDR_LE, 0x0000 CDR_BE
    sec, nsec = struct.unpack_from(fmt, data, 4)
    return max(0, sec * 1_000_000_000 + nsec)


class RecorderNode(GraphNode):
    """Subscribes to every graph topic and writes a rosbag2 bag."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("recorder", **kwargs)
        if "use_sim_time" not in getattr(self, "_parameter_overrides", {}):
            self.set_parameters([Parameter("use_sim_time", value=True)])
        # The flush period may change while recording (``ros2 param set /recorder
        # flush_period_s 2.0``); everything else is read once (read-only).
        p = declare(self, DEFAULTS, changeable={"flush_period_s": self._set_flush_period})
        output = p["output"] or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
        if not isinstance(output, str):
            raise ParamError("output", "must be a directory path")
        chunk = require_int(p, "chunk_bytes", 1)
        period = require_float(p, "flush_period_s", positive=True)
        compression = require_choice(p, "compression", ("zstd", "lz4", "none"))
        self.log_time = require_choice(p, "log_time", ("stamp", "clock"))
        if not isinstance(p["overwrite"], bool):
            raise ParamError("overwrite", "must be true or false")
        try:
            self.writer = BagWriter(output, chunk_bytes=chunk, compression=compression,
                                    overwrite=p["overwrite"],
                                    custom_data={"recorder": "aps_bag"})
        except (BagError, OSError) as exc:
            raise ParamError("output", str(exc)) from None
        self._stamped: dict[str, bool] = {}
        self._qos_known: set[str] = set()
        self._latched: dict[str, bool] = {}
        for topic, typ, latched in GRAPH_TOPICS:
            self.writer.add_topic(topic, typ)
            self._stamped[topic] = starts_with_stamp(typ)
            self._latched[topic] = latched
            self.input(topic, msgdefs.message_class(typ), self._receiver(topic),
                       qos=LATCHED_QOS if latched else RECORD_QOS, counted=False, raw=True)
        self._flush_timer = self.create_timer(period, self.writer.flush,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._status_timer = None
        self._status_sent: list[int] = []
        self._closed = False
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.get_logger().info(f"recording {len(GRAPH_TOPICS)} topics to {self.writer.path}")

    def _set_flush_period(self, value: Any) -> str | None:
        """Validate and apply a new ``flush_period_s`` (the flush timer restarts with it)."""
        try:
            period = require_float({"flush_period_s": value}, "flush_period_s", positive=True)
        except ParamError as exc:
            return str(exc).partition(": ")[2]
        self._flush_timer.cancel()
        self.destroy_timer(self._flush_timer)
        self._flush_timer = self.create_timer(period, self.writer.flush,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        return None

    def on_start(self, info: Any) -> None:
        """Once the run has started: report progress (what the harness waits for before it
        stops the publishers) on this node's sync topic."""
        self._status_timer = self.create_timer(STATUS_PERIOD_S, self._status,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _status(self) -> None:
        counts = [t.count for t in self.writer.topics.values()]
        if counts != self._status_sent:
            self._sync_pub.publish(self.sync_message(RECORDER_STATUS_STEP, list(self.writer.topics),
                                                     counts))
            self._status_sent = counts

    def _receiver(self, topic: str):
        stamped = self._stamped[topic]
        by_stamp = stamped and self.log_time == "stamp"
        writer = self.writer
        clock = self.get_clock()

        def record(data: bytes) -> None:
            stamp = stamp_ns(data) if stamped else 0
            if by_stamp:
                log = stamp
            else:
                now = clock.now().nanoseconds
                log = now if now > 0 or not stamped else stamp
            writer.write(topic, log, data, publish_time_ns=stamp if stamped else log)

        def cb(data: bytes) -> None:
            if self._closed:  # after ~/stop: the bag is finished
                return
            if topic not in self._qos_known:
                self._learn_qos(topic)
            record(data)
            # The executor hands over one message per wait; take the backlog of this topic
            # directly (a bounded batch, so that the other topics get their turn).
            take_backlog(self._subs.get(topic), record, TAKE_BATCH)
        return cb

    def _learn_qos(self, topic: str) -> None:
        """Offered QoS of the topic's publishers, as discovery reports them (like rosbag2)."""
        infos = self.get_publishers_info_by_topic(topic)
        if infos:
            self.writer.set_qos(topic, [qos_dict(i.qos_profile) for i in infos])
        else:  # publisher already gone: what the graph's publishers are declared with
            self.writer.set_qos(topic, [qos_dict(LATCHED_QOS if self._latched[topic]
                                                 else DATA_QOS)])
        self._qos_known.add(topic)

    def _on_stop(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        """``~/stop``: take what the subscriptions already hold, then finish the bag."""
        if not self._closed:
            for topic, _, _ in GRAPH_TOPICS:
                receive = self._receiver(topic)
                while take_backlog(self._subs.get(topic), receive, TAKE_BATCH):
                    pass
            if self._status_timer is not None:
                self._status_timer.cancel()
            self.finish()
        resp.success, resp.message = True, str(self.writer.path)
        return resp

    def drain(self, executor: Any) -> None:
        """Take what DDS has already delivered: spin until nothing arrives for a while."""
        self._ready_reports = False
        if self._status_timer is not None:
            self._status_timer.cancel()
        first = self.writer.message_count
        n = drain_until_quiet(executor, lambda: self.writer.message_count, DRAIN_QUIET_S,
                              DRAIN_MAX_S)
        self.get_logger().info(f"stopping: drained {n} messages after the "
                               f"stop signal ({first} before)")

    def finish(self) -> dict:
        """Finish the MCAP file and write metadata.yaml (idempotent)."""
        self._closed = True
        self._flush_timer.cancel()
        for topic, _, _ in GRAPH_TOPICS:
            if topic not in self._qos_known:
                self._learn_qos(topic)
        meta = self.writer.close()
        counts = {t["topic_metadata"]["name"]: t["message_count"]
                  for t in meta["topics_with_message_count"]}
        self.get_logger().info(f"bag {self.writer.path}: {meta['message_count']} messages "
                               f"{counts}")
        return meta


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run aps_bag recorder``, ``aps-recorder``)."""
    return run_node(RecorderNode, "recorder", args)


if __name__ == "__main__":
    raise SystemExit(main())
