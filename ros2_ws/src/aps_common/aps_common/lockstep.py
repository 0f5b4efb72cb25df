"""The lockstep barrier: deterministic step-by-step progress without wall-clock sleeps.

Each node, once it has finished step t, publishes a StepSync carrying how many messages it has
published so far on each of its output topics. A downstream node may act on step t when it
has the upstream's StepSync for t *and* has received as many messages on each link as were
announced. DDS delivers each topic reliably and in order, but not in order across topics;
counting closes that gap. A message that fault injection drops is never published and never
counted, so a lost message cannot deadlock the barrier.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field


def decode_sync(data: bytes) -> tuple[int, str, list[str], list[int], int, bytes] | None:
    """(step, node, topics, published_counts, sequence, auth_tag) of a StepSync's CDR bytes,
    read directly: the
    StepSyncs are most of a lockstep step's messages, and rclpy's deserialization into a
    message object cost more than the barrier's own work on them. Layout (XCDR1
    little-endian, offsets from the 4-byte encapsulation header): stamp 0..8, int64 step
    8..16, then string node, string[] topics, uint64[] published_counts, uint64 sequence,
    uint8[] auth_tag (strings and lengths 4-aligned, the uint64s 8-aligned). None if
    ``data`` is not little-endian CDR or is too short (the caller deserializes it then)."""
    if len(data) < 24 or data[0] != 0 or data[1] != 1:
        return None
    try:
        unpack = struct.unpack_from
        step = unpack("<q", data, 12)[0]
        n = unpack("<I", data, 20)[0]
        node = data[24:23 + n].decode()
        pos = 24 + n
        pos += -pos % 4  # the header is 4 bytes: buffer and payload offsets align alike
        k = unpack("<I", data, pos)[0]
        pos += 4
        topics = []
        for _ in range(k):
            pos += -pos % 4
            n = unpack("<I", data, pos)[0]
            topics.append(data[pos + 4:pos + 3 + n].decode())
            pos += 4 + n
        pos += -pos % 4
        c = unpack("<I", data, pos)[0]
        pos += 4
        pos += -(pos - 4) % 8
        counts = list(unpack(f"<{c}Q", data, pos))
        pos += 8 * c
        pos += -(pos - 4) % 8
        sequence = unpack("<Q", data, pos)[0]
        pos += 8
        n = unpack("<I", data, pos)[0]
        tag = bytes(data[pos + 4:pos + 4 + n])
        if len(tag) != n:
            return None
    except (struct.error, UnicodeDecodeError):
        return None
    return step, node, topics, counts, sequence, tag


@dataclass
class Barrier:
    """Upstream StepSyncs and received message counts per topic (plain Python, no ROS).

    ``upstream``: the nodes whose steps this node waits for; ``listening``: the topics this
    node subscribes to (only their announced counts are waited for).
    """

    upstream: tuple[str, ...]
    listening: frozenset[str]
    received: dict[str, int] = field(default_factory=dict)
    announced: dict[tuple[str, int], dict[str, int]] = field(default_factory=dict)
    #: Per-topic count of messages sent before this process existed (a restarted node):
    #: taken from the upstream's StepSync of ``resume_step - 1``.
    base: dict[str, int] = field(default_factory=dict)
    resume_step: int | None = None

    def on_message(self, topic: str) -> None:
        """Count one message received on ``topic``."""
        self.received[topic] = self.received.get(topic, 0) + 1

    def on_sync(self, node: str, step: int, topics: list[str], counts: list[int]) -> None:
        """Record an upstream node's StepSync (other nodes' syncs are ignored)."""
        if node in self.upstream:
            self.announced[(node, step)] = dict(zip(topics, counts))
            if self.resume_step is not None and step == self.resume_step - 1:
                for t, n in zip(topics, counts):
                    if t in self.listening:
                        self.base[t] = n

    def ready(self, step: int, nodes: tuple[str, ...] | None = None) -> bool:
        """True once every upstream node (or just ``nodes``) has finished ``step`` and all
        the messages it announced on topics this node listens to have arrived."""
        for node in self.upstream if nodes is None else nodes:
            ann = self.announced.get((node, step))
            if ann is None:
                return False
            if self.resume_step is not None and (node, self.resume_step - 1) not in (
                    self.announced):
                return False  # a restarted node first needs the upstream's earlier counts
            for topic, n in ann.items():
                if topic in self.listening and (
                        self.base.get(topic, 0) + self.received.get(topic, 0) < n):
                    return False
        return True

    def forget_before(self, step: int) -> None:
        """Drop bookkeeping of steps older than ``step`` (bounded memory on long runs)."""
        keep = (self.resume_step or 0) - 1
        for key in [k for k in self.announced if k[1] < step and k[1] != keep]:
            del self.announced[key]
