"""Benchmark of the Foxglove bridge (issue 13): a lockstep day with and without it.

Side by side in one run, alternating, ``--repeats`` times each: medians of ``run_s`` (wall
time from the start signal to the last step) and of the CPU seconds of every process of the
run (the harness and the nodes; the viewer's own excluded), the robust figure on a shared
machine:
- ``plain``: the graph alone (with its recorder, as ``aps-run`` runs it);
- ``bridge``: the same with the bridge (aps_viz) and no client connected;
- ``bridge_client``: the bridge with one Foxglove protocol client (``aps_viz.wsclient``, its
  own process, as a viewer) subscribed to every channel, connected before the start.
Target: ``bridge_client / plain <= 1.3``.

    .venv/bin/python bench/bench_viz.py [--json] [--repeats 3] [--steps 288]
    .venv/bin/python bench/bench_viz.py --render bench/results/bench_viz.json --readme docs/bags_and_foxglove.md

``--readme`` replaces the table between the README's ``bench-viz`` markers with the figures
(of this run, or of the results file ``--render`` names).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from aps_bringup.harness import RunConfig, run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "offline/configs/paper.yaml"
DAY = ROOT / "scenarios/paper_day.yaml"


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process and of its children that have exited
    (every node process of a finished run is one)."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def _client(port_file: Path, received: list[dict]) -> None:
    """A Foxglove protocol client in its own process (as a viewer would be): connect once the
    bridge has written its port, subscribe to everything, read until the bridge closes."""
    deadline = time.monotonic() + 120
    while not port_file.is_file():
        if time.monotonic() > deadline:
            return
        time.sleep(0.05)  # polling a file another process writes (no notification to wait on)
    p = subprocess.run([sys.executable, "-m", "aps_viz.wsclient",
                        f"ws://127.0.0.1:{int(port_file.read_text())}"],
                       capture_output=True, text=True, timeout=900, check=False)
    if p.returncode == 0:
        received.append(json.loads(p.stdout))


def one(kind: str, steps: int, tmp: Path, k: int) -> dict:
    out = tmp / f"{kind}_{k}"
    cfg = RunConfig(system_file=str(PAPER), scenario_file=str(DAY), steps=steps,
                    out_dir=str(out), record=True, viz=kind != "plain", viz_port=0,
                    viz_wait_clients=1 if kind == "bridge_client" else 0)
    received: list[dict] = []
    t = None
    cpu0 = _cpu_s()
    if kind == "bridge_client":
        t = threading.Thread(target=_client, args=(out / "bridge.port", received), daemon=True)
        t.start()
    s = run(cfg)
    if t is not None:
        t.join(timeout=60)
    cpu = _cpu_s() - cpu0 - (received[0]["cpu_s"] if received else 0.0)  # not the viewer's
    return {"run_s": s["run_s"], "cpu_s": cpu,
            "client_messages": sum(received[0]["messages"].values()) if received else None}


BEGIN, END = "<!-- bench-viz:begin -->", "<!-- bench-viz:end -->"


def table(res: dict) -> str:
    """The README table of a result."""
    rows = [("graph alone (with recorder)", "plain", 1.0, 1.0),
            ("+ bridge, no client", "bridge", res["ratio_bridge"], res["cpu_ratio_bridge"]),
            ("+ bridge, one client subscribed to every channel", "bridge_client",
             res["ratio_bridge_client"], res["cpu_ratio_bridge_client"])]
    out = [(f"| lockstep day ({res['steps']} steps), median of {res['repeats']} | wall run_s | "
           "ratio | CPU s (all processes) | ratio |"), "|---|---|---|---|---|"]
    out += [f"| {name} | {res[k + '_run_s_median']:.2f} | {r:.2f} | "
            f"{res[k + '_cpu_s_median']:.2f} | {c:.2f} |" for name, k, r, c in rows]
    out.append(f"\n(1-minute load average at the end: {res['load_average_1min']} on 2 cores)")
    return "\n".join(out) + "\n"


def replace_block(readme: Path, block: str) -> None:
    """Replace the text between the bench-viz markers of ``readme`` with ``block``."""
    from bench_loss import replace_block as replace

    replace(readme, block, BEGIN, END)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=288)
    ap.add_argument("--render", default=None, help="a results file to render (no runs)")
    ap.add_argument("--readme", default=None, help="README whose bench-viz block to replace")
    args = ap.parse_args()
    if args.render:
        res = json.loads(Path(args.render).read_text())
        if args.readme:
            replace_block(Path(args.readme), table(res))
        print(table(res), end="")
        return 0
    kinds = ("plain", "bridge", "bridge_client")
    runs: dict[str, list[dict]] = {k: [] for k in kinds}
    with tempfile.TemporaryDirectory(prefix="bench_viz_") as d:
        for k in range(args.repeats):
            for kind in kinds:
                r = one(kind, args.steps, Path(d), k)
                runs[kind].append(r)
                print(f"[{k + 1}/{args.repeats}] {kind:14s} run_s {r['run_s']:.2f} "
                      f"cpu_s {r['cpu_s']:.2f}", file=sys.stderr, flush=True)
    med = {k: statistics.median(r["run_s"] for r in v) for k, v in runs.items()}
    cpu = {k: statistics.median(r["cpu_s"] for r in v) for k, v in runs.items()}
    res = {"steps": args.steps, "repeats": args.repeats,
           **{f"{k}_run_s_median": round(v, 3) for k, v in med.items()},
           **{f"{k}_cpu_s_median": round(v, 3) for k, v in cpu.items()},
           "ratio_bridge": round(med["bridge"] / med["plain"], 3),
           "ratio_bridge_client": round(med["bridge_client"] / med["plain"], 3),
           "cpu_ratio_bridge": round(cpu["bridge"] / cpu["plain"], 3),
           "cpu_ratio_bridge_client": round(cpu["bridge_client"] / cpu["plain"], 3),
           "load_average_1min": round(os.getloadavg()[0], 2),
           "client_messages": [r["client_messages"] for r in runs["bridge_client"]],
           "target_ratio": 1.3}
    if args.readme:
        replace_block(Path(args.readme), table(res))
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res.items():
            print(f"{k:28s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
