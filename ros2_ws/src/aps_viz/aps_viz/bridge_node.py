"""Bridge node: every topic of the graph, live, on a Foxglove WebSocket server.

``ros2 run aps_viz bridge`` (or ``aps-viz-bridge``; ``aps-run --viz`` starts it with the graph)
subscribes with serialized (raw CDR) subscriptions to every topic of
:data:`aps_common.topics.GRAPH_TOPICS`, as the recorder does (same QoS), and logs each message
unchanged on a ``cdr`` channel of the Foxglove SDK's server with the type's complete
``ros2msg`` schema (:mod:`aps_bag.foxglove_server`). Log time: the message's leading stamp
(simulated time, the bag's time axis), else the node clock; ``/clock`` also drives the
server's time (the Time capability), so Foxglove's timeline follows the simulation.

On its own channel ``/viz/scene`` (``foxglove.SceneUpdate``, JSON) it draws C∞ of the design
as a mesh, the plant's state as a moving point with its path, and the state at each CGM
transmission (:mod:`aps_viz.scene`); rebuilt on each of those messages, only while a
client listens.

Parameters: ``host`` (default 127.0.0.1), ``port`` (default 8765; 0 picks a free port),
``port_file`` (write the port there once listening), ``system_file`` (the design whose C∞ is
drawn; empty: no scene), ``scene_scale`` (metres per mg/dL), ``wait_for_clients`` (the node
reports itself ready to the harness only once this many clients have subscribed: a run
started with it is seen from its first step; default 0).

Progress (as the recorder): once the run has started it publishes on its sync topic a
StepSync with ``step = RECORDER_STATUS_STEP`` whose counts are the messages forwarded per
topic; the harness waits for these before it stops the graph. SIGINT/SIGTERM: what DDS has
already delivered is forwarded, then the server stops (it sends what it has queued).
"""

from __future__ import annotations

import json
from typing import Any

from aps_bag import foxglove_server, msgdefs
from aps_bag.recorder_node import RECORD_QOS, TAKE_BATCH, stamp_ns, starts_with_stamp
from aps_common.graph_node import RECORDER_STATUS_STEP, GraphNode
from aps_common.node_main import drain_until_quiet, run_node, take_backlog
from aps_common.params import ParamError, declare, require_file, require_float, require_int
from aps_common.topics import (
    CGM_MEASUREMENT,
    CLOCK,
    ESTIMATE,
    GRAPH_TOPICS,
    LATCHED_QOS,
    PLANT_STATE,
)
from aps_msgs.msg import CgmMeasurement, PlantState, StateEstimate
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from .cdr import leading_state, leading_step
from .scene import JSON_SCHEMA, SCENE_TOPIC, SCHEMA_NAME, Scene

NAME = "bridge"
DEFAULTS = {"host": foxglove_server.DEFAULT_HOST, "port": foxglove_server.DEFAULT_PORT,
            "port_file": "", "system_file": "", "scene_scale": 0.05, "wait_for_clients": 0}
STATUS_PERIOD_S = 0.05
#: Heartbeat key of the clients subscribed (what ``wait_for_clients`` waits for).
CLIENTS_KEY = "ws:clients"


class BridgeNode(GraphNode):
    """Forwards the graph's topics to Foxglove clients."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NAME, **kwargs)
        if "use_sim_time" not in getattr(self, "_parameter_overrides", {}):
            self.set_parameters([Parameter("use_sim_time", value=True)])
        p = declare(self, DEFAULTS)
        port = require_int(p, "port", 0)
        if port > 65535:
            raise ParamError("port", f"must be in 0..65535, got {port}")
        if not isinstance(p["host"], str) or not p["host"]:
            raise ParamError("host", "must be a host name or address")
        self.wait_for_clients = require_int(p, "wait_for_clients", 0)
        scale = require_float(p, "scene_scale", positive=True)
        self.scene: Scene | None = None
        self._truth = False  # the plant publishes a model state
        if p["system_file"]:
            from aps_offline.design import load_design
            from aps_offline.system import ConfigError

            try:
                C = load_design(require_file(p, "system_file")).C
                self.scene = Scene(C, scale)
            except (ConfigError, ValueError) as exc:
                raise ParamError("system_file", str(exc)) from None
        import foxglove
        from foxglove.websocket import Capability

        self.fox_context = foxglove.Context()
        # A Foxglove client subscribing is no DDS event: without a report of its own the
        # harness (waiting for wait_for_clients) would hear of it only if some endpoint
        # matched afterwards. The SDK's thread hands the report (a ready beat) to the
        # executor as a task, run on this node's thread (the events executor has no guard
        # conditions). Before the node is on an executor there is nothing to hand it to, and
        # no need: every beat reads the count afresh, and the first come after that.
        self.listeners = foxglove_server.SubscriberCount(self._clients_changed)
        self.channels = foxglove_server.cdr_channels(
            self.fox_context, [(t, typ) for t, typ, _ in GRAPH_TOPICS])
        self.scene_channel = foxglove.Channel(
            SCENE_TOPIC, schema=foxglove.Schema(name=SCHEMA_NAME, encoding="jsonschema",
                                                data=JSON_SCHEMA),
            message_encoding="json", context=self.fox_context)
        try:
            self.server = foxglove_server.start(self.fox_context, p["host"], port, "aps bridge",
                                                self.listeners, [Capability.Time])
        except RuntimeError as exc:
            raise ParamError("port", f"cannot listen on {p['host']}:{port}: {exc}") from None
        if p["port_file"]:
            foxglove_server.write_port_file(p["port_file"], self.server.port)
        self.forwarded: dict[str, int] = {t: 0 for t, _, _ in GRAPH_TOPICS}
        for topic, typ, latched in GRAPH_TOPICS:
            self.input(topic, msgdefs.message_class(typ), self._receiver(topic, typ),
                       qos=LATCHED_QOS if latched else RECORD_QOS, counted=False, raw=True)
        self._status_timer = None
        self._status_sent: list[int] = []
        self.get_logger().info(f"Foxglove bridge on ws://{p['host']}:{self.server.port} "
                               f"({len(GRAPH_TOPICS)} topics"
                               f"{', scene ' + SCENE_TOPIC if self.scene else ''})")

    def _matches(self) -> dict[str, int]:
        out = super()._matches()
        out[CLIENTS_KEY] = self.listeners.clients()
        return out

    def _clients_changed(self) -> None:
        """On the SDK's thread: schedule the report on the node's executor."""
        executor = self.executor
        if executor is not None:
            executor.create_task(self._on_clients_changed)

    def _on_clients_changed(self) -> None:
        if self._ready_reports:
            self._beat()

    def _start_if_matched(self) -> None:
        if self.listeners.clients() < self.wait_for_clients:
            return  # the harness waits for it too; this keeps a restarted bridge honest
        super()._start_if_matched()

    def on_start(self, info: Any) -> None:
        self._status_timer = self.create_timer(STATUS_PERIOD_S, self._status,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _status(self) -> None:
        counts = list(self.forwarded.values())
        if counts != self._status_sent:
            self._sync_pub.publish(self.sync_message(RECORDER_STATUS_STEP, list(self.forwarded),
                                                     counts))
            self._status_sent = counts

    def _receiver(self, topic: str, typ: str):
        channel = self.channels[topic]
        stamped = starts_with_stamp(typ)
        clock = self.get_clock()
        scene_input = {PLANT_STATE: PlantState, CGM_MEASUREMENT: CgmMeasurement,
                       ESTIMATE: StateEstimate}.get(topic)

        def forward(data: bytes) -> None:
            t = stamp_ns(data) if stamped else clock.now().nanoseconds
            channel.log(data, log_time=t)
            self.forwarded[topic] += 1
            if topic == CLOCK:
                self.server.broadcast_time(t)
            if scene_input is not None and self.scene is not None:
                self._scene(topic, data, scene_input, t)

        def cb(data: bytes) -> None:
            forward(data)
            # as the recorder: the backlog of this topic at once, a bounded batch
            take_backlog(self._subs.get(topic), forward, TAKE_BATCH)
        return cb

    def _scene(self, topic: str, data: bytes, msg_type: type, t: int) -> None:
        """Feed the scene the step (and the state) of a message, read from its bytes
        (:mod:`aps_viz.cdr`; deserialized only if they are not plain CDR)."""
        got = leading_step(data) if topic == CGM_MEASUREMENT else leading_state(data)
        if got is None:
            msg = deserialize_message(data, msg_type)
            got = int(msg.step) if topic == CGM_MEASUREMENT else (int(msg.step),
                                                                 list(msg.state)[:3])
        if topic == CGM_MEASUREMENT:
            self.scene.on_transmission(got)
        elif topic == PLANT_STATE:
            self._truth = self._truth or len(got[1]) > 0
            self.scene.on_state(*got)
        elif not self._truth:  # a plant without a model state (a patient): the estimate
            self.scene.on_state(*got)
        if self.scene_channel.has_sinks():
            full = self.listeners.new_subscriber(self.scene_channel.id())
            self.scene_channel.log(json.dumps(self.scene.update(t, full)).encode(),
                                   log_time=t)

    def drain(self, executor: Any) -> None:
        """Forward what DDS has already delivered: spin until nothing arrives for a while."""
        self._ready_reports = False
        n = drain_until_quiet(executor, lambda: sum(self.forwarded.values()))
        self.get_logger().info(f"stopping: forwarded {n} messages after the stop signal")

    def finish(self) -> None:
        """Stop the server (it sends what is queued first)."""
        self.server.stop()


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run aps_viz bridge``, ``aps-viz-bridge``)."""
    return run_node(BridgeNode, NAME, args)


if __name__ == "__main__":
    raise SystemExit(main())
