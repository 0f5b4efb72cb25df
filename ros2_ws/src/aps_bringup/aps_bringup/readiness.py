"""The graph's readiness: the matched-endpoint counts each node must reach before the run
starts (from the topology) and those it has not reached yet (from its heartbeats)."""

from __future__ import annotations

from collections import Counter


def expected_matches(graph: dict, extra_subscribers: int) -> dict[str, dict[str, int]]:
    """For every node, the matched-endpoint count each of its endpoints must reach.

    ``extra_subscribers``: processes outside ``graph`` that subscribe to every topic (this
    monitor, a recorder).
    """
    subs = Counter(t for n in graph.values() for t in n["sub"])
    pubs = Counter(t for n in graph.values() for t in n["pub"])
    out = {}
    for name, n in graph.items():
        exp = {f"pub:{t}": subs[t] + (extra_subscribers if t != "/clock" else 0)
               for t in n["pub"]}
        exp.update({f"sub:{t}": pubs[t] for t in n["sub"]})
        out[name] = exp
    return out


def unmatched(heartbeats: dict[str, dict[str, int]], expected: dict[str, dict[str, int]],
              nodes: list[str]) -> dict[str, dict[str, str]]:
    """Endpoints not yet matched, per node (for error messages): ``heartbeats`` are the
    nodes' reported counts, ``expected`` those of :func:`expected_matches`."""
    out = {}
    for n in nodes:
        hb = heartbeats.get(n)
        if hb is None:
            out[n] = {"heartbeat": "none yet"}
            continue
        bad = {k: f"{hb.get(k, 0)}/{v}" for k, v in expected[n].items()
               if hb.get(k, 0) < v}
        if bad:
            out[n] = bad
    return out
