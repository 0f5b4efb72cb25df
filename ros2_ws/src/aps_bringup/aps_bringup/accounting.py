"""The end of a run: waiting for the recorder and the bridge to catch up, draining the last
messages, and what the bag holds against what the nodes published."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from .config import HarnessError
from .monitor import Monitor
from .processes import Graph


def wait_for_recorder(monitor: Monitor, graph: Graph, timeout_s: float = 60.0,
                       done: Callable[[], bool] | None = None) -> None:
    """Spin until the recorder (or ``done``: the bridge) reports every published message
    written (bounded: a recorder that cannot keep up shows as ``bag_messages_lost`` in the
    summary)."""
    done = done or monitor.recorder_caught_up
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        check(graph)
        monitor.spin_once(0.05)


def drain(monitor: Monitor, quiet_s: float = 0.2, max_s: float = 5.0) -> None:
    """Take what the monitor has already been delivered, until nothing arrives for a while."""
    last, t0 = sum(monitor.received.values()), time.monotonic()
    quiet_since = t0
    while time.monotonic() - quiet_since < quiet_s and time.monotonic() - t0 < max_s:
        monitor.spin_once(0.05)
        n = sum(monitor.received.values())
        if n != last:
            last, quiet_since = n, time.monotonic()


def bag_summary(bag: Path, published: dict[str, int]) -> dict:
    """The recorded bag's per-topic counts and how many published messages it lacks
    (``published``: the nodes' counts; ``/run/info`` is published once, by the monitor).

    A run whose recorder was killed and restarted has several bags (``bag``, ``bag_1``, ...):
    a killed bag (no ``metadata.yaml``) is reindexed first, and the messages lost are those
    in none of them (a message both hold, e.g. history the restarted recorder received, is
    counted once: messages are told apart by their serialized bytes, which carry the step).
    """
    from aps_bag.bagfile import BagError, BagReader, load_metadata, reindex
    from aps_common.topics import RUN_INFO

    bags = [bag] + sorted((p for p in bag.parent.glob(f"{bag.name}_*") if p.is_dir()),
                          key=lambda p: int(p.name.rsplit("_", 1)[1]))
    reindexed = []
    for b in bags:
        if not (b / "metadata.yaml").is_file():
            if len(bags) == 1:
                raise HarnessError(f"the recorder did not finish its bag: no {b / 'metadata.yaml'}")
            reindex(b, repair=True)
            reindexed.append(str(b))
    try:  # the one capped reader (metadata.yaml is the recorder's output, read back)
        info = load_metadata(bag)
    except BagError as exc:
        raise HarnessError(f"the run's bag: {exc}") from None
    if info is None:
        raise HarnessError(f"the recorder did not finish its bag: no {bag / 'metadata.yaml'}")
    counts = {t["topic_metadata"]["name"]: int(t["message_count"])
              for t in info["topics_with_message_count"]}
    expected = {**published, RUN_INFO: 1}
    if len(bags) == 1:
        held = counts
    else:
        distinct: dict[str, set[bytes]] = {}
        for b in bags:
            for m in BagReader(b).messages():
                distinct.setdefault(m.topic, set()).add(m.data)
        held = {t: len(v) for t, v in distinct.items()}
    lost = sum(max(0, int(n) - held.get(t, 0)) for t, n in expected.items())
    out = {"bag_dir": str(bag), "bag_counts": counts, "bag_messages_lost": lost}
    if len(bags) > 1:
        out.update(bag_dirs=[str(b) for b in bags], bags_reindexed=reindexed)
    return out


def check(graph: Graph, planned: set[str] = frozenset()) -> None:
    bad = graph.failed(planned)
    if bad is not None:
        name, rc = bad
        raise HarnessError(f"node '{name}' exited with code {rc}: {graph.log_tail(name)}")
