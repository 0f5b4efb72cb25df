"""Benchmark of the Foxglove bridge (issue 13): a lockstep day with and without it.

Side by side in one run, alternating, ``--repeats`` times each (medians of ``run_s``, the time
from the start signal to the last step):
- ``plain``: the graph alone (with its recorder, as ``aps-run`` runs it);
- ``bridge``: the same with the bridge (aps_viz) and no client connected;
- ``bridge_client``: the bridge with one Foxglove protocol client subscribed to every channel
  (the scene is rebuilt per message only then), connected before the start.
Target: ``bridge_client / plain <= 1.3``.

    .venv/bin/python bench/bench_viz.py [--json] [--repeats 3] [--steps 288]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

from aps_bringup.harness import RunConfig, run
from aps_viz.wsclient import Client

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "offline/configs/paper.yaml"
DAY = ROOT / "scenarios/paper_day.yaml"


def _client(port_file: Path, received: list[int]) -> None:
    """Connect once the bridge has written its port; subscribe to everything; read until the
    bridge closes."""
    deadline = time.monotonic() + 120
    while not port_file.is_file():
        if time.monotonic() > deadline:
            return
        time.sleep(0.05)  # polling a file another process writes (no notification to wait on)

    async def session() -> None:
        c = await Client.connect(f"ws://127.0.0.1:{int(port_file.read_text())}")
        await c.wait_advertised([])
        await c.receive_until(lambda g: len(g.channels) >= 2, timeout_s=30)
        await c.subscribe(sorted(c.got.channels))
        await c.receive_until(lambda g: False, timeout_s=600)
        received.append(sum(len(v) for v in c.got.messages.values()))
    asyncio.run(session())


def one(kind: str, steps: int, tmp: Path, k: int) -> dict:
    out = tmp / f"{kind}_{k}"
    cfg = RunConfig(system_file=str(PAPER), scenario_file=str(DAY), steps=steps,
                    out_dir=str(out), record=True, viz=kind != "plain", viz_port=0,
                    viz_wait_clients=1 if kind == "bridge_client" else 0)
    received: list[int] = []
    t = None
    if kind == "bridge_client":
        t = threading.Thread(target=_client, args=(out / "bridge.port", received), daemon=True)
        t.start()
    s = run(cfg)
    if t is not None:
        t.join(timeout=60)
    return {"run_s": s["run_s"], "client_messages": received[0] if received else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=288)
    args = ap.parse_args()
    kinds = ("plain", "bridge", "bridge_client")
    runs: dict[str, list[dict]] = {k: [] for k in kinds}
    with tempfile.TemporaryDirectory(prefix="bench_viz_") as d:
        for k in range(args.repeats):
            for kind in kinds:
                r = one(kind, args.steps, Path(d), k)
                runs[kind].append(r)
                print(f"[{k + 1}/{args.repeats}] {kind:14s} run_s {r['run_s']:.2f}",
                      file=sys.stderr, flush=True)
    med = {k: statistics.median(r["run_s"] for r in v) for k, v in runs.items()}
    res = {"steps": args.steps, "repeats": args.repeats,
           **{f"{k}_run_s_median": round(v, 3) for k, v in med.items()},
           "ratio_bridge": round(med["bridge"] / med["plain"], 3),
           "ratio_bridge_client": round(med["bridge_client"] / med["plain"], 3),
           "client_messages": [r["client_messages"] for r in runs["bridge_client"]],
           "target_ratio": 1.3}
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res.items():
            print(f"{k:28s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
