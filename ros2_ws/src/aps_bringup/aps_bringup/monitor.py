"""The harness's own node: readiness check, start signal, and the run's summary.

It subscribes to every topic of the graph, so the summary is computed from what was actually
published (the nodes' StepSync counts) and received here. What it records is kept in the
tables of :mod:`.records`; the summary and trace are computed in :mod:`.run_summary`, the
readiness counts in :mod:`.readiness`.
"""

from __future__ import annotations

import struct
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from aps_common.events import event_weight
from aps_common.faults import injector_roles
from aps_common.graph_node import READY_STEP, RECORDER_STATUS_STEP, drop_event_handlers
from aps_common.profile import run_profile
from aps_common.reasons import BOLUS_LIMITED, code_names
from aps_common.stamp import step_time
from aps_common.topics import (
    CGM_MEASUREMENT,
    DATA_QOS,
    ESTIMATE,
    GRAPH_TOPICS,
    LATCHED_QOS,
    MEAL_ANNOUNCEMENT,
    PLANT_STATE,
    PUMP_DELIVERY,
    RUN_INFO,
    SAFETY_EVENTS,
    SCHEDULE,
    TRANSMISSION_REQUEST,
    sync_topic,
)
from aps_common.topology import BRIDGE, RECORDER
from aps_msgs.msg import (
    CgmMeasurement,
    InsulinSchedule,
    PlantState,
    PumpDelivery,
    RunInfo,
    SafetyEvent,
    StepSync,
)
from aps_offline.design import load_design
from rclpy.event_handler import PublisherEventCallbacks

from . import run_summary
from .readiness import expected_matches, unmatched
from .records import MONITORED, SYNC_TOPICS, PairLog, StepTable

#: The topics the recorder subscribes to (aps_bag.recorder_node records GRAPH_TOPICS).
RECORDED = frozenset(t for t, _, _ in GRAPH_TOPICS)


def make_executor(context: Any) -> Any:
    """The executor of this process's nodes: rclpy's C++ events executor (the single-threaded
    executor's per-wait rebuild of the wait set over every entity of every node cost about
    4 ms a step in Python in a composed graph; the monitor alone has some 30 entities)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context)


#: SafetyEvent.code -> the name rejected_messages counts (aps_common.reasons).
CODE_NAMES = code_names(SafetyEvent)
#: SafetyEvent.kind -> its name (the kind constants; the CODE_* ones are codes, not kinds).
EVENT_KINDS = {v: k for k, v in vars(SafetyEvent).items()
               if k.isupper() and isinstance(v, int) and not k.startswith("CODE_")}


class Monitor:
    """Readiness, start and bookkeeping of one run (runs in the harness process)."""

    def __init__(self, cfg: Any, extra_subscribers: int = 1, plan: Any = None,
                 keys: dict[str, str] | None = None) -> None:
        from aps_common.auth import read_key_file
        from aps_common.faults import FaultPlan

        self.cfg = cfg
        self.plan = plan if plan is not None else FaultPlan()
        # Every sender's key (a run without authentication: none): what the monitor counts as
        # the CGM's, the controller's or the pump's message is what that sender signed.
        self.keys = {n: read_key_file(f) for n, f in (keys or {}).items()}
        self.key = self.keys.get("controller")
        from aps_common.auth import SyncAuth

        # StepSyncs (steps, published counts, readiness, the recorder's progress) count only
        # when signed with the run's sync key: a forged one cannot end the run or change
        # the summary (sync_messages_rejected counts those refused).
        self.sync_auth = SyncAuth(self.keys.get("sync"))
        self.design = load_design(cfg.system_file)
        #: Nodes composed into this process, taken off the executor, destroyed by close().
        self.retired: dict[str, Any] = {}
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("monitor", context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        #: The kind of run (aps_common.profile): its input set, bolus channel, topology.
        self.profile = run_profile(cfg.system_file)
        graph = self.profile.graph(cfg.mode, record=getattr(cfg, "record", False),
                                   viz=getattr(cfg, "viz", False),
                                   injectors=injector_roles(self.plan))
        self.expected = expected_matches(graph, extra_subscribers)
        if BRIDGE in graph:
            from aps_viz.bridge_node import CLIENTS_KEY

            self.expected[BRIDGE][CLIENTS_KEY] = int(getattr(cfg, "viz_wait_clients", 0))
        self._graph, self._extra_subscribers = graph, extra_subscribers
        self._stand_in_pubs: dict[str, Any] = {}
        self.heartbeats: dict[str, dict[str, int]] = {}
        self.received: Counter = Counter()
        self.syncs: dict[str, StepSync] = {}
        self._step_future: Any = None  # completed by the next StepSync (spin_until_step)
        # What the summary and the trace need, reduced on arrival (not the messages: the
        # harness must not grow by a message object per step). Per step: the true state, the
        # disturbance and the glucose; the delivered input, whether it was a fallback and the
        # schedule it came from.
        n, m, p = self.design.system.n, self.design.system.m, self.design.system.p
        # Deliveries are judged against the profile's input set (a patient's design file: two
        # channels, temp basal and bolus, within the pump's limits).
        self.U = self.profile.input_set(self.design.system)
        m = self.profile.input_dim(self.design.system)
        self._n, self._m, self._p = n, m, p
        self.announced_carbs: list[float] = []  # [g] per announced meal (a few a day)
        self.forged_announcements = 0  # seen on /meal/announcement, not the announcer's
        # per step: state (n), disturbance (p), glucose, CGM reading, the input applied last (m)
        self.states = StepTable(n + p + 2 + m)
        self.deliveries = StepTable(m + 2)
        self._tx = PairLog()  # (step, sequence) of the CGM's transmissions
        self._last_tx_sequence = -1
        self._schedules = PairLog()  # (sequence, step) of the controller's schedules
        self.rogue_schedules = 0
        self.n_schedules = 0
        self._requests = PairLog()  # (step, sequence)
        self.n_events = 0
        self.event_kinds: Counter = Counter()
        self.rejected: Counter = Counter()
        self.rejected_by_link: Counter = Counter()  # (source node, topic) of rejections
        self.bolus_limited: Counter = Counter()  # by node
        self.guard_wakes = 0  # the CGM's GUARD_WAKE events (aps_cgm.guard)
        self.estimates: dict[int, tuple[list[float], int]] = {}  # step -> (x̂, assumed)
        self._tx_samples: list[int] = []  # samples per CGM transmission
        # Loop latency as seen here: a transmission's arrival to that of the controller's
        # schedule for the same step (wall clock) [s]
        self._tx_arrival: dict[int, float] = {}
        self._loop_latency: list[float] = []
        self._cgm_samples: dict[int, float] = {}  # the transmitted samples by step
        # Its matched events wake the harness's wait for the graph (nothing else to do).
        self._info_pub = self.node.create_publisher(
            RunInfo, RUN_INFO, LATCHED_QOS,
            event_callbacks=PublisherEventCallbacks(matched=self._wake))
        for topic, typ in MONITORED.items():
            self.node.create_subscription(typ, topic, self._handler(topic), DATA_QOS)
        self.recorded: dict[str, int] = {}  # the recorder's progress reports
        self.forwarded: dict[str, int] = {}  # the bridge's
        if BRIDGE in graph:
            self.node.create_subscription(StepSync, sync_topic(BRIDGE),
                                          self._on_bridge_sync, DATA_QOS)
        if getattr(cfg, "record", False):
            self.node.create_subscription(StepSync, sync_topic(RECORDER),
                                          self._on_recorder_sync, DATA_QOS)

    def _sync_ok(self, topic: str, msg: StepSync) -> bool:
        """A StepSync of the node its topic names, signed with the run's sync key, its
        sequence above that node's last one (any StepSync in a run without authentication)."""
        if self.sync_auth.key is None:
            return True
        if topic != sync_topic(msg.node):
            self.sync_auth.rejected += 1
            return False
        return self.sync_auth.check_sync(msg.step, msg.node, list(msg.topics),
                                         list(msg.published_counts), msg.sequence,
                                         bytes(msg.auth_tag))

    def _on_recorder_sync(self, msg: StepSync) -> None:
        if not self._sync_ok(sync_topic(RECORDER), msg):
            return
        if msg.step == READY_STEP:
            self.heartbeats[msg.node] = dict(zip(msg.topics, msg.published_counts))
        elif msg.step == RECORDER_STATUS_STEP:
            self.recorded = dict(zip(msg.topics, msg.published_counts))

    def _on_bridge_sync(self, msg: StepSync) -> None:
        if not self._sync_ok(sync_topic(BRIDGE), msg):
            return
        if msg.step == READY_STEP:
            self.heartbeats[msg.node] = dict(zip(msg.topics, msg.published_counts))
        elif msg.step == RECORDER_STATUS_STEP:
            self.forwarded = dict(zip(msg.topics, msg.published_counts))

    def bridge_caught_up(self) -> bool:
        """The bridge has forwarded every message published (the nodes' StepSync counts)."""
        return all(self.forwarded.get(t, 0) >= n for t, n in self.published().items()
                   if t in self.forwarded)

    def recorder_caught_up(self) -> bool:
        """The recorder has written every message published on the topics it records (as far
        as this monitor knows: the nodes' StepSync counts and what it received itself) and the
        RunInfo. What the monitor receives on a topic the recorder does not record (a fault
        injector's own sync topic) is not waited for: it never would be written, and each run
        with an injector waited out wait_for_recorder's whole timeout (60 s). A published
        message the bag lacks is still counted by bag_summary (bag_messages_lost)."""
        want = self.published()
        for t, n in self.received.items():
            want[t] = max(want[t], n)
        want[RUN_INFO] = 1
        return all(self.recorded.get(t, 0) >= n for t, n in want.items() if t in RECORDED)

    def _handler(self, topic: str):
        def cb(msg: Any) -> None:
            if topic in SYNC_TOPICS:
                if not self._sync_ok(topic, msg):  # arrived (counted), but not the run's
                    self.received[topic] += 1
                    return
                if msg.step == READY_STEP:
                    self.heartbeats[msg.node] = dict(zip(msg.topics, msg.published_counts))
                    return
                self.syncs[msg.node] = msg
                if self._step_future is not None:
                    self._step_future.set_result(msg.node)
                    self._step_future = None
            self.received[topic] += 1
            if topic == PLANT_STATE:
                self._on_state(msg)
            elif topic == PUMP_DELIVERY:
                self._on_delivery(msg)
            elif topic == CGM_MEASUREMENT:
                self._on_measurement(msg)
            elif topic == SCHEDULE:
                self._on_schedule(msg)
            elif topic == SAFETY_EVENTS:
                n = event_weight(msg)  # an aggregate of refusals counts each one
                self.n_events += n
                self.event_kinds[EVENT_KINDS.get(msg.kind, str(msg.kind))] += n
                code = CODE_NAMES.get(msg.code, "other")
                if msg.kind == SafetyEvent.REJECTED_MESSAGE:
                    self.rejected[code] += n
                    self.rejected_by_link[(msg.source_node, msg.topic)] += n
                elif msg.kind == SafetyEvent.INPUT_CLIPPED and code == BOLUS_LIMITED:
                    self.bolus_limited[msg.source_node] += n
                elif msg.kind == SafetyEvent.GUARD_WAKE and msg.source_node == "cgm":
                    self.guard_wakes += 1
            elif topic == TRANSMISSION_REQUEST:
                from aps_common.auth import request_content

                if self._signed_by("controller", request_content, msg):
                    self._requests.append(int(msg.step), int(msg.sequence))
            elif topic == ESTIMATE:
                self.estimates[int(msg.step)] = (list(msg.state), int(msg.assumed_inputs))
            elif topic == MEAL_ANNOUNCEMENT:
                from aps_common.auth import announcement_content

                if self._signed_by("plant", announcement_content, msg):
                    self.announced_carbs.append(float(msg.carbs_g))
                else:  # not the announcer's: never counted as the patient's meal
                    self.forged_announcements += 1
        return cb

    def _on_state(self, msg: PlantState) -> None:
        # A patient has no state in model coordinates (empty): stored as NaN.
        state = list(msg.state) if len(msg.state) == self._n else (
            [float("nan")] * self._n if len(msg.state) == 0 else None)
        if state is not None and len(msg.disturbance) == self._p:
            self.states.set(msg.step, [*state, *msg.disturbance, msg.glucose_mg_dl,
                                       msg.cgm_mg_dl,
                                       *(msg.input if len(msg.input) == self._m
                                         else [np.nan] * self._m)])

    def _signed_by(self, node: str, content, msg: Any) -> bool:
        """Did ``node`` sign ``msg`` (always True in a run without authentication)?"""
        key = self.keys.get(node)
        if key is None:
            return True
        from aps_common import auth

        try:
            return auth.verify(key, content(msg), bytes(msg.auth_tag))
        except (struct.error, ValueError, TypeError, OverflowError):
            return False

    def _on_delivery(self, msg: PumpDelivery) -> None:
        from aps_common.auth import delivery_content

        if len(msg.input) == self._m and self._signed_by("pump", delivery_content, msg):
            self.deliveries.set(msg.step, [*msg.input,
                                           float(msg.source == PumpDelivery.SOURCE_FALLBACK),
                                           float(msg.schedule_sequence)])

    def _on_measurement(self, msg: CgmMeasurement) -> None:
        """Keep the CGM's own transmissions among what is seen on /cgm/measurement:
        well-formed, with strictly increasing sequence numbers (injected ones are not), in
        arrival order."""
        from aps_common.auth import measurement_content
        from aps_controller.observer import check_samples

        if msg.sequence > self._last_tx_sequence and check_samples(
                [(q.step, q.glucose_mg_dl) for q in msg.samples], msg.step) is None \
                and self._signed_by("cgm", measurement_content, msg):
            self._tx.append(int(msg.step), int(msg.sequence))
            self._tx_arrival[int(msg.step)] = time.monotonic()
            self._tx_samples.append(len(msg.samples))
            self._last_tx_sequence = msg.sequence
            for q in msg.samples:
                self._cgm_samples[int(q.step)] = float(q.glucose_mg_dl)

    def _on_schedule(self, msg: InsulinSchedule) -> None:
        """Count every schedule seen; keep (sequence, step) of the controller's: authentic
        when the run authenticates, else any not from the fault injectors."""
        self.n_schedules += 1
        self.rogue_schedules += msg.policy == "rogue"
        if self.key is None:
            ours = msg.policy not in ("rogue", "injected")
        else:
            from aps_common.auth import verify
            from aps_pump.pump_node import schedule_data

            try:
                ours = verify(self.key, schedule_data(msg).content(), bytes(msg.auth_tag))
            except (struct.error, ValueError, TypeError, OverflowError):  # malformed
                ours = False
        if ours:
            self._schedules.append(int(msg.sequence), int(msg.step))
            t = self._tx_arrival.pop(int(msg.step), None)
            if t is not None:
                self._loop_latency.append(time.monotonic() - t)

    def spin_once(self, timeout_s: float) -> None:
        """Process pending callbacks (waits at most ``timeout_s`` for one)."""
        self.executor.spin_once(timeout_sec=timeout_s)

    def spin_until_step(self, timeout_s: float) -> None:
        """Process callbacks until some node announces a step (a StepSync of the run), at
        most ``timeout_s``. One call runs every callback up to it inside the executor: the
        harness loop then wakes a few times a step instead of once per callback (about 20 a
        step, each followed by the loop's own checks)."""
        from rclpy.task import Future

        self._step_future = Future()
        try:
            self.executor.spin_until_future_complete(self._step_future, timeout_sec=timeout_s)
        finally:
            self._step_future = None

    def unmatched(self, nodes: list[str]) -> dict[str, dict[str, str]]:
        """Endpoints not yet matched, per node (for error messages)."""
        return unmatched(self.heartbeats, self.expected, nodes)

    def expected_without(self, name: str, down: set[str]) -> dict[str, int]:
        """What ``name`` must see matched when the nodes in ``down`` are not running (the
        restart handshake, :mod:`aps_common.graph_node`)."""
        graph = {n: e for n, e in self._graph.items() if n not in down or n == name}
        return expected_matches(graph, self._extra_subscribers)[name]

    def connected(self, nodes: list[str]) -> bool:
        """True when every node's endpoints and this monitor's subscriptions are matched."""
        if self.unmatched(nodes):
            return False
        return self._info_pub.get_subscription_count() >= len(nodes)

    @staticmethod
    def _wake(_info: Any) -> None:
        """A subscriber of the RunInfo matched: the executor's wait returns."""

    def start_run(self) -> None:
        """Publish the latched RunInfo: every node starts on it (this node's DDS event
        handlers are no longer needed: :func:`aps_common.graph_node.drop_event_handlers`)."""
        drop_event_handlers(self.node, (*self.node.publishers, *self.node.subscriptions))
        sc = Path(self.cfg.scenario_file)
        info = RunInfo(
            system_name=self.design.system.name, policy=self.cfg.policy,
            alpha=self.design.alpha, state_dim=self.design.system.n,
            input_dim=self.design.system.m, config_yaml=Path(self.cfg.system_file).read_text(),
            scenario_yaml=sc.read_text(), seed=self.cfg.seed, steps=self.cfg.steps)
        self.sync_auth.sign_run_info(info)  # the nodes start only on the harness's
        self._info_pub.publish(info)

    def step_of(self, node: str) -> int:
        """The last step ``node`` (or its stand-in) has announced; -1 before any."""
        s = self.syncs.get(node)
        return -1 if s is None else s.step

    def announce_for(self, node: str, step: int, topics: list[str], counts: list[int]) -> None:
        """Publish a StepSync on behalf of a dead node (the harness's stand-in)."""
        if node not in self._stand_in_pubs:
            self._stand_in_pubs[node] = self.node.create_publisher(
                StepSync, sync_topic(node), DATA_QOS)
        seq, tag = self.sync_auth.sign_sync(step, node, topics, counts)
        msg = StepSync(stamp=step_time(step, self.design.system.sample_time_min), step=step,
                       node=node, topics=topics, published_counts=counts, sequence=seq,
                       auth_tag=list(tag))
        self._stand_in_pubs[node].publish(msg)
        self.syncs[node] = msg

    @property
    def plant_step(self) -> int:
        """The last step the plant has published."""
        s = self.syncs.get("plant")
        return -1 if s is None else s.step

    def published(self, exclude: tuple[str, ...] = ()) -> Counter:
        """Messages published per topic, from the nodes' latest StepSync counts (but those
        of the nodes in ``exclude``)."""
        total: Counter = Counter()
        for node, s in self.syncs.items():
            if node in exclude:
                continue
            for t, c in zip(s.topics, s.published_counts):
                total[t] += c
        return total

    def finished(self) -> bool:
        """The plant has published its final state and every announced message arrived."""
        if self.plant_step < self.cfg.steps:
            return False
        # Every loop node's last step announced too (so the counts below are final); in
        # realtime the controller answers measurements as they come and announces no steps.
        loop = ("cgm", "controller", "pump") if self.cfg.mode == "lockstep" else ("cgm", "pump")
        if any(self.step_of(n) < self.cfg.steps - 1 for n in loop):
            return False
        # A flood is not waited for: bounded queues drop what the receivers cannot take.
        flood = (self.plan.rogue or {}).get("kind") == "flood"
        pub = self.published(exclude=("rogue",) if flood else ())
        return all(self.received[t] >= n for t, n in pub.items() if t in MONITORED)

    def trace(self) -> dict:
        """Per-step true state, disturbance, delivered input and transmissions."""
        return run_summary.trace(self)

    def cgm_measurements(self) -> list[tuple[int, int]]:
        """(step, sequence) of the CGM's own transmissions (see :meth:`_on_measurement`)."""
        return self._tx.pairs()

    def controller_schedules(self) -> list[tuple[int, int]]:
        """(sequence, step) of the schedules the controller sent (see :meth:`_on_schedule`)."""
        return self._schedules.pairs()

    def fault_summary(self, tx: list[tuple[int, int]], sched: list[tuple[int, int]]) -> dict:
        """The fault-related summary fields (issue 5)."""
        return run_summary.fault_summary(self, tx, sched)

    def summary(self) -> dict:
        """The run's summary (the keys `make run` and the tests rely on)."""
        return run_summary.summary(self)

    def close(self) -> None:
        """Tear down this node, the composed nodes of the run (``retired``) and the context."""
        self.executor.shutdown()
        from .container import destroy_nodes

        destroy_nodes(self.retired)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
