"""The barrier's direct read of StepSync bytes agrees with rclpy's deserialization."""

from __future__ import annotations

import pytest
from aps_common.lockstep import decode_sync
from aps_common.stamp import step_time
from aps_msgs.msg import StepSync
from rclpy.serialization import deserialize_message, serialize_message

CASES = [("plant", ["/clock", "/plant/state", "/meal/announcement", "/diagnostics"], [5, 4, 0, 7]),
         ("cgm", [], []), ("x", ["/a"], [2**64 - 1]), ("controller", ["/bb", "/c"], [0, 3]),
         ("pümp", ["/ä" * 5, "/b" * 6, "/c" * 7], [1, 2, 3]), ("ab", ["/t"], [])]


@pytest.mark.parametrize(("node", "topics", "counts"), CASES)
@pytest.mark.parametrize("step", [-2, -1, 0, 287, 10**12])
@pytest.mark.parametrize(("sequence", "tag"), [(0, b""), (2**64 - 1, bytes(range(32))),
                                               (12345, b"\x01")])
def test_decode_equals_deserialize(node: str, topics: list[str], counts: list[int],
                                   step: int, sequence: int, tag: bytes) -> None:
    msg = StepSync(stamp=step_time(max(step, 0)), step=step, node=node, topics=topics,
                   published_counts=counts, sequence=sequence, auth_tag=list(tag))
    m = deserialize_message(serialize_message(msg), StepSync)
    assert decode_sync(serialize_message(msg)) == (
        m.step, m.node, list(m.topics), list(m.published_counts), m.sequence,
        bytes(m.auth_tag)) == (step, node, topics, counts, sequence, tag)


def test_short_or_big_endian_bytes_are_refused() -> None:
    data = serialize_message(StepSync(step=3, node="plant", topics=["/a", "/b"],
                                      published_counts=[1, 2]))
    assert decode_sync(data[:-8]) is None
    assert decode_sync(data[:20]) is None
    assert decode_sync(b"\x00\x00" + data[2:]) is None  # big-endian: left to rclpy
