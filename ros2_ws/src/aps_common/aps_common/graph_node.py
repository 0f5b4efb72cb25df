"""Base class of the APS nodes: counted publishers, the lockstep barrier and readiness.

Start-up handshake (no sleeps, no polling): until the run starts, every node publishes a
readiness report on its ``/sim/sync/<node>`` each time one of its endpoints matches or
unmatches a peer (the DDS matched events of every publisher and subscription it creates): a
StepSync with ``step = -1`` whose ``topics`` are ``pub:<topic>`` / ``sub:<topic>`` and whose
counts are the matched endpoint counts of its publishers and subscriptions. The sync topic
keeps its history for late subscribers, so the last report is the node's current state. The
harness knows the graph, waits until every expected endpoint is matched, then publishes the
latched RunInfo on ``/run/info``: that is the start. A managed node (:mod:`.lifecycle`) has its
endpoints, and reports, only once configured: the harness configures the managed nodes first,
waits for the graph, then activates them (a node starts the run only when active).

A node restarted mid-run (fault injection) finds the latched RunInfo at once; it repeats the
same check before it acts: the harness writes the endpoint counts the node must see matched
(``ready_matches``, its downstream nodes, the monitor and the recorder) into its state file,
and the node keeps reporting at each matched event, and does not start, until its own
endpoints reach them. Without
this, what it publishes before a subscriber has matched it reaches that subscriber only
through the transient-local history, and not at all where a subscriber has none.
"""

from __future__ import annotations

import json
import os
import signal
from collections import Counter
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from aps_msgs.msg import RunInfo, SafetyEvent, StepSync
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node

from . import auth
from .events import RejectionBudget, aggregate_event, safety_event
from .faults import FaultError, load_fault_plan
from .lockstep import Barrier, decode_sync
from .params import ParamError, declare
from .reasons import event_code
from .stamp import step_time
from .topics import DATA_QOS, LATCHED_QOS, RUN_INFO, SAFETY_EVENTS, sync_topic

READY_STEP = -1
#: StepSync ``step`` of the bag recorder's progress reports (aps_bag): counts recorded so far.
RECORDER_STATUS_STEP = -2


def drop_event_handlers(node: Node, endpoints: Iterable[Any]) -> int:
    """Take every DDS event handler of ``endpoints`` (matched events, rclpy's default
    incompatible-QoS and -type warnings) out of ``node``, when it spins on one of rclpy's
    wait-set executors; returns how many. Those executors go over every handler at every
    wait: two per endpoint by default, they doubled the cost of a publish-and-spin on a node
    of 16 endpoints. Called once the run has started, when every endpoint has matched (a
    restarted node has its own before its start). The events executor does not poll them and
    may still hold queued events of a handler: there they stay."""
    from rclpy.executors import Executor

    if not isinstance(node.executor, Executor):
        return 0
    n = 0
    for ent in endpoints:
        for h in list(ent.event_handlers):
            ent.event_handlers.remove(h)
            node.remove_waitable(h)
            h.destroy()
            n += 1
    return n


class GraphNode(Node):
    """A node of the graph with counted outputs and a lockstep barrier on its upstream.

    Its endpoints (the sync topics, RunInfo, and what the subclass creates with
    :meth:`output` / :meth:`input`) and the files it reads (fault plan, state file) are made by
    :meth:`configure_graph`: at construction, or, for a managed node (``managed=True``,
    :mod:`aps_common.lifecycle`), at its ``configure`` transition; :meth:`release_graph`
    destroys them again (its ``cleanup``).
    """

    def __init__(self, name: str, upstream: tuple[str, ...] = (), managed: bool = False,
                 **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self._upstream = tuple(upstream)
        self._pubs: dict[str, Any] = {}
        self._subs: dict[str, Any] = {}
        self._sync_pub: Any = None
        self._sync_subs: dict[str, Any] = {}
        self._run_info_sub: Any = None
        self.counts: dict[str, int] = {}
        self.sample_time_min = 5.0
        self.run_info: RunInfo | None = None
        self._pending_info: RunInfo | None = None
        self.diagnostics: Any = None  # a DiagnosticsPublisher (enable_diagnostics)
        #: Bumped by every configure and release: a callback of an older endpoint does nothing.
        self._epoch = 0
        #: Released endpoints and timers not destroyed yet (see release_graph).
        self._retired: list[Any] = []
        # The run's sync key (aps_common.auth.SyncAuth): this node's StepSyncs are signed, the
        # upstream's and the RunInfo verified; read (configure_graph) before any endpoint exists.
        self.declare_parameter("sync_key_file", "")
        # Fault injection at the receiver (see aps_common.faults) and the state a node keeps
        # across a restart (its "non-volatile memory", a JSON file).
        declare(self, {"faults_file": "", "state_file": ""})
        # Looked up once, not at every step's StepSync.
        self._name = self.get_name()
        if not managed:
            self.configure_graph()

    def configure_graph(self) -> None:
        """The node's graph machinery: fault plan and state file read (a bad one is a
        :class:`ParamError`), the barrier, the sync topics and the RunInfo subscription."""
        try:
            self.faults = load_fault_plan(self.get_parameter("faults_file").value)
        except FaultError as exc:
            raise ParamError("faults_file", str(exc)) from None
        sf = self.get_parameter("state_file").value
        self.state_file = Path(sf) if sf else None
        self.persisted: dict = {}
        if self.state_file is not None and self.state_file.is_file():
            try:
                self.persisted = json.loads(self.state_file.read_text())
            except (OSError, ValueError) as exc:
                raise ParamError("state_file", f"unreadable {sf}: {exc}") from None
        self.resume_step: int | None = self.persisted.get("resume_step")
        self.barrier = Barrier(self._upstream, frozenset())
        self.barrier.resume_step = self.resume_step
        self.faults_seen: Counter = Counter()
        self._delayed: list[tuple[int, Callable[[Any], Any], Any]] = []
        self._kill_steps = {k["at_step"] for k in self.faults.kills if k["node"] == self._name}
        self._stall_steps = {k["at_step"] for k in self.faults.stalls if k["node"] == self._name}
        self.run_info = self._pending_info = None
        self.sync_auth = auth.SyncAuth(self._read_sync_key())
        self.rejections = RejectionBudget()
        self._epoch += 1
        # Each node announces its steps on its own topic and listens only to its upstream's,
        # so a StepSync reaches just the nodes that wait for it.
        self._ready_reports = True  # until the run starts (see the module docstring)
        self._sync_pub = self.create_publisher(StepSync, sync_topic(self._name), DATA_QOS,
                                               event_callbacks=self._pub_events())
        # Raw: the barrier reads what it needs from the bytes (lockstep.decode_sync).
        self._sync_subs = {
            sync_topic(u): self.create_subscription(StepSync, sync_topic(u),
                                                    self._current(self._on_sync_data),
                                                    DATA_QOS, raw=True,
                                                    event_callbacks=self._sub_events())
            for u in self._upstream}
        self._run_info_sub = self.create_subscription(RunInfo, RUN_INFO,
                                                      self._current(self._on_run_info),
                                                      LATCHED_QOS,
                                                      event_callbacks=self._sub_events())

    def release_graph(self) -> None:
        """Release what :meth:`configure_graph` and the subclass made (endpoints, timers): from
        here on none of their callbacks acts, and the node is as constructed.

        On rclpy's events executor an endpoint with DDS event handlers (the matched events
        of every endpoint here) cannot be destroyed while that executor holds it: it crashes
        (SIGSEGV; ros2/rclpy#1644, seen at the end of every run). So there they are only
        retired (timers cancelled) and destroyed by whoever spins the executor, once it has
        let go of them (a node process: :func:`aps_common.node_main.renew_executor`, right
        after the transition; a node composed into the harness: when the harness shuts its
        executor down and destroys the node). Elsewhere (a wait-set executor, none): at once.
        """
        from rclpy.executors import Executor

        self._epoch += 1
        self._retired += [*self._pubs.values(), *self._subs.values(),
                          *self._sync_subs.values(),
                          *(e for e in (self._sync_pub, self._run_info_sub) if e is not None)]
        for timer in list(self.timers):
            timer.cancel()
            self._retired.append(timer)
        self._pubs, self._subs, self._sync_subs, self.counts = {}, {}, {}, {}
        self._sync_pub = self._run_info_sub = self.diagnostics = None
        self.run_info = self._pending_info = None
        if self.executor is None or isinstance(self.executor, Executor):
            self.destroy_retired()

    @property
    def retired(self) -> bool:
        """Released endpoints or timers wait to be destroyed (:meth:`destroy_retired`)."""
        return bool(self._retired)

    @property
    def release_delay_s(self) -> float:
        """Fault injection (``slow_release``): how long releasing the retired endpoints is
        made to take [s], 0 without the fault."""
        return self.faults.release_delay_s(self._name) if self._retired else 0.0

    def destroy_retired(self) -> None:
        """Destroy the released endpoints and timers (the node must be on no events
        executor that may still dispatch their events: :meth:`release_graph`)."""
        from rclpy.publisher import Publisher
        from rclpy.timer import Timer

        for ent in self._retired:
            if isinstance(ent, Publisher):
                self.destroy_publisher(ent)
            elif isinstance(ent, Timer):
                self.destroy_timer(ent)
            else:
                self.destroy_subscription(ent)
        self._retired = []

    def _current(self, callback: Callable[[Any], Any]) -> Callable[[Any], Any]:
        """``callback`` for an endpoint made now: inert once the endpoint is released."""
        epoch = self._epoch

        def call(arg: Any) -> Any:
            if epoch == self._epoch:
                return callback(arg)
            return None
        return call

    def _read_sync_key(self) -> bytes | None:
        f = self.get_parameter("sync_key_file").value
        if not f:
            return None
        try:
            return auth.read_key_file(f)
        except (OSError, ValueError) as exc:
            raise ParamError("sync_key_file", str(exc)) from None

    def sync_message(self, step: int, topics: list[str], counts: list[int]) -> StepSync:
        """A StepSync of this node, signed (:class:`aps_common.auth.SyncAuth`)."""
        seq, tag = self.sync_auth.sign_sync(step, self._name, topics, counts)
        return StepSync(stamp=step_time(max(step, 0), self.sample_time_min), step=step,
                        node=self._name, topics=topics, published_counts=counts,
                        sequence=seq, auth_tag=list(tag))

    def _pub_events(self) -> PublisherEventCallbacks:
        return PublisherEventCallbacks(matched=self._current(self._on_matched))

    def _sub_events(self) -> SubscriptionEventCallbacks:
        return SubscriptionEventCallbacks(matched=self._current(self._on_matched))

    def _on_matched(self, _info: Any) -> None:
        """An endpoint of this node matched or unmatched a peer: report, and start if due."""
        if self._ready_reports:
            self._beat()

    def _drop_event_handlers(self) -> None:
        """Once the run has started no report is due (:func:`drop_event_handlers`)."""
        drop_event_handlers(self, (*self.publishers, *self.subscriptions))

    # ----- outputs ----------------------------------------------------------------------
    def output(self, topic: str, msg_type: type, qos: Any = DATA_QOS) -> None:
        """Create a counted publisher on ``topic``."""
        self._pubs[topic] = self.create_publisher(msg_type, topic, qos,
                                                  event_callbacks=self._pub_events())
        self.counts[topic] = int(self.persisted.get("counts", {}).get(topic, 0))

    def publish(self, topic: str, msg: Any) -> None:
        """Publish on an output topic and count it."""
        self._pubs[topic].publish(msg)
        self.counts[topic] += 1

    def event(self, step: int, kind: int, reason: str, topic: str = "") -> None:
        """Publish a SafetyEvent of this node (on its ``SAFETY_EVENTS`` output)."""
        self.publish(SAFETY_EVENTS, safety_event(step, self.sample_time_min, self._name, kind,
                                                 reason, topic))

    def reject(self, step: int, reason: str, topic: str, log: str = "") -> None:
        """A message on ``topic`` refused for ``reason``: its REJECTED_MESSAGE event and the
        warning ``log`` (if any) while the step's budget for that topic and refusal lasts,
        else only counted, for one aggregate event before this step's StepSync
        (:class:`aps_common.events.RejectionBudget`: a flood costs one event per step)."""
        if self.rejections.offer(topic, event_code(reason, SafetyEvent)):
            if log:
                self.get_logger().warning(log)
            self.event(step, SafetyEvent.REJECTED_MESSAGE, reason, topic)

    def _report_held_rejections(self, step: int) -> None:
        for topic, code, count in self.rejections.flush():
            self.get_logger().warning(f"{count} more messages on {topic} refused during step "
                                      f"{step} (code {code}; not logged one by one)")
            self.publish(SAFETY_EVENTS, aggregate_event(step, self.sample_time_min, self._name,
                                                        topic, code, count))

    def publish_sync(self, step: int) -> None:
        """Announce that this node has finished ``step`` (and what it has published)."""
        self._report_held_rejections(step)  # before the sync: its counts include them
        if self.diagnostics is not None:
            self.diagnostics.on_step(step)
        if self.state_file is not None:
            self._persist(step)
        self._sync_pub.publish(self.sync_message(step, list(self.counts),
                                                 list(self.counts.values())))
        if self.resume_step is None and step in self._kill_steps:
            self._die()
        if step in self._stall_steps:
            self._stall(step)

    def enable_diagnostics(self, collect: Callable[[], list], mode: str) -> None:
        """Publish ``collect()`` (a list of :class:`aps_common.diagnostics.Status`) on
        ``/diagnostics``: per step in lockstep, at 1 Hz in realtime."""
        from .diagnostics import DiagnosticsPublisher

        self.diagnostics = DiagnosticsPublisher(self, collect, mode)

    def _die(self) -> None:
        """Fault injection: SIGKILL this process right after finishing the planned step (so
        the kill lands at an exact step), once what it published has been acknowledged."""
        from rclpy.duration import Duration

        for pub in (*self._pubs.values(), self._sync_pub):
            pub.wait_for_all_acked(Duration(seconds=5.0))
        os.kill(os.getpid(), signal.SIGKILL)

    def _stall(self, step: int) -> None:
        """Fault injection: a computation that never ends, right after announcing ``step``:
        the main thread spins inside this callback until a signal ends the process
        (aps_common.node_main.StopRequest's grace deadline)."""
        import sys

        print(f"[{self._name}] fault injection: stalled after step {step} (busy loop until "
              "a signal ends the process)", file=sys.stderr, flush=True)
        while True:
            pass

    # ----- inputs -----------------------------------------------------------------------
    def input(self, topic: str, msg_type: type, callback: Callable[[Any], None],
              qos: Any = DATA_QOS, counted: bool = True, raw: bool = False,
              keep_history: bool = False) -> None:
        """Subscribe; counted inputs feed the barrier, then ``callback`` and ``progress``.

        ``raw``: ``callback`` gets the serialized (CDR) bytes instead of a message.
        ``keep_history``: after a restart, messages of steps before the resume step (the
        publishers' history) still reach ``callback`` (they are not counted).
        """
        if counted:
            self.barrier.listening = self.barrier.listening | {topic}

        link = None if raw else self.faults.link_for(topic, self.get_name())
        epoch = self._epoch

        def handler(msg: Any) -> None:
            if epoch != self._epoch:
                return  # released (cleanup)
            if raw:
                callback(msg)
                return
            if self.resume_step is not None and msg.step < self.resume_step:
                if keep_history:
                    callback(msg)
                return  # history from before this process was (re)started
            if link is not None:
                action, delay = self.faults.action(link, msg.step, getattr(msg, "sequence", 0))
                if action != "deliver":
                    # Sent but lost (or late) on the radio link: counted for the barrier.
                    self.faults_seen[f"{link}:{action}"] += 1
                    if counted:
                        self.barrier.on_message(topic)
                    if action == "delay":
                        self._delayed.append((msg.step + delay, callback, msg))
                    if self.run_info is not None:
                        self.progress()
                    return
            # A callback returning False rejected the message as not from its legitimate
            # sender (malformed, stale, unauthenticated): it must not advance the barrier.
            if callback(msg) is not False and counted:
                self.barrier.on_message(topic)
            if self.run_info is not None:
                self.progress()

        self._subs[topic] = self.create_subscription(msg_type, topic, handler, qos, raw=raw,
                                                     event_callbacks=self._sub_events())

    def release_delayed(self, step: int) -> None:
        """Hand over delayed messages whose delay has expired by ``step``."""
        due = [d for d in self._delayed if d[0] <= step]
        self._delayed = [d for d in self._delayed if d[0] > step]
        for _, callback, msg in due:
            callback(msg)

    def persist_extra(self) -> dict:
        """Node state to keep across a restart (override)."""
        return {}

    def _persist(self, step: int) -> None:
        state = {"step": step, "counts": self.counts, **self.persist_extra()}
        tmp = self.state_file.with_suffix(".tmp")
        tmp.write_text(json.dumps(state))
        os.replace(tmp, self.state_file)

    def _on_sync_data(self, data: bytes) -> None:
        sync = decode_sync(data)
        if sync is None:  # not little-endian CDR: rclpy reads it
            from rclpy.serialization import deserialize_message

            try:
                m = deserialize_message(data, StepSync)
            except Exception:  # noqa: BLE001 - whatever rclpy raises on bytes that are no StepSync
                self.sync_auth.rejected += 1
                return
            sync = (m.step, m.node, list(m.topics), list(m.published_counts), m.sequence,
                    bytes(m.auth_tag))
        step, node, topics, counts, seq, tag = sync
        # A forged or replayed sync must not release the barrier (nor start the rogue's
        # steps): signed with the run's sync key, sequence above the node's last.
        if self.sync_auth.check_sync(step, node, topics, counts, seq, tag):
            self._on_sync(step, node, topics, counts)

    def _on_sync(self, step: int, node: str, topics: list[str], counts: list[int]) -> None:
        if step == READY_STEP:
            return
        self.barrier.on_sync(node, step, topics, counts)
        if self.run_info is not None:
            self.progress()

    def _on_run_info(self, msg: RunInfo) -> None:
        if self.run_info is not None or self._pending_info is not None:
            return
        if not self.sync_auth.check_run_info(msg):
            return  # not the harness's: a forged start signal
        self._pending_info = msg
        self._start_if_matched()

    def _start_if_matched(self) -> None:
        """Start the run once the RunInfo is here and (after a restart) every endpoint the
        harness listed in ``ready_matches`` is matched."""
        if self._pending_info is None or self.run_info is not None:
            return
        matched = self._matches()
        want = self.persisted.get("ready_matches", {}) if self.resume_step is not None else {}
        if any(matched.get(k, 0) < n for k, n in want.items()):
            return  # checked again on the next matched event
        self.run_info, self._pending_info = self._pending_info, None
        self._ready_reports = False
        self._drop_event_handlers()
        self.on_start(self.run_info)
        self.progress()

    def _matches(self) -> dict[str, int]:
        """Matched endpoint counts: ``pub:<topic>`` subscribers, ``sub:<topic>`` publishers."""
        pubs = {**self._pubs, sync_topic(self.get_name()): self._sync_pub}
        subs = {**self._subs, **self._sync_subs}
        out = {f"pub:{t}": p.get_subscription_count() for t, p in pubs.items()}
        out.update({f"sub:{t}": s.get_publisher_count() for t, s in subs.items()})
        return out

    def _beat(self) -> None:
        matched = self._matches()
        self._sync_pub.publish(self.sync_message(READY_STEP, list(matched),
                                                 list(matched.values())))
        self._start_if_matched()

    # ----- hooks ------------------------------------------------------------------------
    def on_start(self, info: RunInfo) -> None:
        """Called once when the run starts (RunInfo received)."""

    def progress(self) -> None:
        """Called after every input; act on every step the barrier allows."""
