"""Replay a bag: publish its messages on their topics in recorded order, like ``ros2 bag play``.

Messages are published serialized, exactly as recorded (no decoding), with publishers whose
QoS follows the recorded offered QoS (reliability and durability; reliable volatile topics
keep all, transient-local ones keep as many as the bag holds, so late joiners get them like
the original latched publisher's). Pacing follows the log times: message ``i`` goes out
``(t_i - t_first) / rate`` wall seconds after the start (``rate`` 0: as fast as possible).
The simulated clock is the bag's own ``/clock`` topic when it was recorded; ``clock=True``
instead publishes ``/clock`` from the log times (before each message whose time advanced).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from .bagfile import BagError, BagMessage, BagReader
from .msgdefs import message_class

CLOCK = "/clock"


def replay_qos(profiles: list[dict[str, Any]], count: int) -> Any:
    """The publisher QoS for a recorded topic."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    first = profiles[0] if profiles else {}
    best_effort = first.get("reliability") == "best_effort"
    latched = first.get("durability") == "transient_local"
    rel = ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE
    if latched:
        return QoSProfile(reliability=rel, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                          history=HistoryPolicy.KEEP_LAST, depth=max(1, min(count, 1000)))
    if best_effort:
        return QoSProfile(reliability=rel, durability=DurabilityPolicy.VOLATILE,
                          history=HistoryPolicy.KEEP_LAST, depth=1000)
    return QoSProfile(reliability=rel, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_ALL)


class Player:
    """Publishers for a bag's topics and the playback loop (use from an rclpy context)."""

    def __init__(self, bag: str | Path, topics: Iterable[str] | None = None,
                 clock: bool = False, node_name: str = "aps_bag_player",
                 context: Any = None, log: Callable[[str], None] | None = None) -> None:
        import rclpy

        self.reader = BagReader(bag)
        self.log = log or (lambda s: None)
        wanted = list(topics) if topics else None
        if wanted:
            unknown = [t for t in wanted if t not in self.reader.topics]
            if unknown:
                raise BagError(f"topics not in the bag: {', '.join(unknown)} (it has "
                               f"{', '.join(sorted(self.reader.topics))})")
        self.clock = clock
        self.node = rclpy.create_node(node_name, context=context,
                                      start_parameter_services=False)
        self.pubs: dict[str, Any] = {}
        self.skipped: dict[str, str] = {}
        for name, rec in self.reader.topics.items():
            if (wanted is not None and name not in wanted) or rec.count == 0:
                continue
            if clock and name == CLOCK:
                continue  # replaced by the clock from the log times
            try:
                cls = message_class(rec.type)
            except (ImportError, AttributeError, ValueError) as exc:
                self.skipped[name] = f"type {rec.type} not installed ({exc})"
                self.log(f"skipping {name}: {self.skipped[name]}")
                continue
            if not self.reader.schema_is_installed(rec.type):
                # Raw bytes of another definition would be read as garbage by subscribers
                # (e.g. a CgmMeasurement recorded before it carried glucose samples).
                self.skipped[name] = (f"recorded {rec.type} differs from the installed "
                                      "definition (an older format): not replayed")
                self.log(f"skipping {name}: {self.skipped[name]}")
                continue
            self.pubs[name] = self.node.create_publisher(cls, name,
                                                         replay_qos(rec.qos, rec.count))
        self._clock_pub = None
        if clock:
            from rosgraph_msgs.msg import Clock

            self._clock_pub = self.node.create_publisher(Clock, CLOCK, 100)
        self.messages: list[BagMessage] = [m for m in self.reader.messages(list(self.pubs))]

    def wait_for_subscribers(self, timeout_s: float, minimum: int = 1) -> bool:
        """Wait (polling discovery, bounded) until every publisher has ``minimum``
        subscribers."""
        pubs = dict(self.pubs)
        if self._clock_pub is not None:
            pubs[CLOCK] = self._clock_pub
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() >= minimum for p in pubs.values()):
                return True
            time.sleep(0.01)
        missing = [t for t, p in pubs.items() if p.get_subscription_count() < minimum]
        self.log(f"no subscriber after {timeout_s:g} s on: {', '.join(missing)}")
        return False

    def play(self, rate: float = 1.0, start_offset_s: float = 0.0, loops: int = 1,
             stop: Callable[[], bool] | None = None) -> dict[str, int]:
        """Publish the messages (``loops`` times; 0 = until ``stop()``); counts per topic."""
        from builtin_interfaces.msg import Time

        counts = dict.fromkeys(self.pubs, 0)
        if not self.messages:
            return counts
        start = self.reader.time_range()[0] + int(start_offset_s * 1e9)
        msgs = [m for m in self.messages if m.log_time >= start]
        loop = 0
        while msgs and (loops == 0 or loop < loops):
            loop += 1
            wall0, bag0 = time.monotonic(), msgs[0].log_time
            last_clock = None
            for m in msgs:
                if stop is not None and stop():
                    return counts
                if rate > 0:
                    delay = wall0 + (m.log_time - bag0) / 1e9 / rate - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                if self._clock_pub is not None and m.log_time != last_clock:
                    from rosgraph_msgs.msg import Clock

                    self._clock_pub.publish(Clock(clock=Time(
                        sec=m.log_time // 1_000_000_000, nanosec=m.log_time % 1_000_000_000)))
                    last_clock = m.log_time
                self.pubs[m.topic].publish(m.data)
                counts[m.topic] += 1
        return counts

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        """Wait until every reliable subscriber acknowledged everything published."""
        from rclpy.duration import Duration

        ok = True
        for p in [*self.pubs.values(), *([self._clock_pub] if self._clock_pub else [])]:
            ok = p.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9))) and ok
        return ok

    def close(self) -> None:
        """Destroy the node."""
        self.node.destroy_node()


def replay(bag: str | Path, topics: Iterable[str] | None = None, rate: float = 1.0,
           start_offset_s: float = 0.0, loops: int = 1, clock: bool = False,
           wait_for_subscribers: float | None = None, ack_timeout_s: float = 10.0,
           log: Callable[[str], None] | None = None) -> dict[str, int]:
    """Replay ``bag`` in this process (initializes and shuts down rclpy)."""
    import rclpy

    rclpy.init()
    player = None
    try:
        player = Player(bag, topics, clock=clock, log=log)
        if wait_for_subscribers:
            player.wait_for_subscribers(wait_for_subscribers)
        counts = player.play(rate, start_offset_s, loops)
        if ack_timeout_s > 0:
            player.wait_for_all_acked(ack_timeout_s)
        return counts
    finally:
        if player is not None:
            player.close()
        rclpy.try_shutdown()
