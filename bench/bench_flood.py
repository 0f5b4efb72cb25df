"""Issue 19's flood target: a rogue process floods every input topic of the loop with
forgeries while a realtime run goes on; what did it do to the loop?

Two realtime runs of the paper's model at ``--rate`` (default 300: a 5-min step a wall
second) with the same seed: a clean one, then one with the rogue of kind ``flood``
(:mod:`aps_bringup.injector`: ``rate_hz`` messages a second on each of the 10 input topics
for ``duration_s`` wall seconds, from ``from_step``; fresh steps and sequences, random tags,
pre-serialized). Prints per run: fallback steps, steps outside C∞ (state violations),
deliveries the plant did not get in time, messages rejected (the nodes' safety events and the
monitor's sync check), the loop latency as the monitor sees it (a CGM transmission's arrival
to the controller's schedule for its step) and, for the flood, the rate the rogue achieved
(its own log) against the rate asked. Target (issue 19): 2 kHz x 10 s, 0 fallback steps and
0 steps outside C∞.

    .venv/bin/python bench/bench_flood.py [--rate-hz 2000] [--duration 10] [--steps 30]
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "offline" / "configs" / "paper.yaml"


def aps_run(out: Path, args: list[str]) -> dict:
    """One ``aps-run`` (its own processes); its summary."""
    p = subprocess.run([sys.executable, "-m", "aps_bringup.run", "--config", str(PAPER),
                        *args, "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                       check=False)
    if p.returncode != 0:
        sys.exit(f"bench_flood: aps-run failed ({p.returncode}): {p.stderr[-2000:]}")
    return json.loads((out / "summary.json").read_text())


def flood_rate(out: Path) -> str:
    """The rogue's own account of the flood (its log's ``rogue flood:`` line)."""
    log = (out / "rogue.log").read_text(errors="replace") if (out / "rogue.log").exists() \
        else ""
    m = re.findall(r"rogue flood: .*", log)
    return m[-1] if m else "no flood line in rogue.log"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate-hz", type=float, default=2000.0,
                    help="flood messages a second on each topic")
    ap.add_argument("--duration", type=float, default=10.0, help="flood wall seconds")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--from-step", type=int, default=5)
    ap.add_argument("--rate", type=float, default=300.0, help="aps-run --rate")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--out", default=None, help="keep the runs here (default: temporary)")
    a = ap.parse_args()
    base = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_flood_"))
    args = ["--mode", "realtime", "--rate", str(a.rate), "--steps", str(a.steps),
            "--seed", str(a.seed), "--no-bag"]
    faults = base / "flood.yaml"
    base.mkdir(parents=True, exist_ok=True)
    faults.write_text(f"name: flood\nrogue: {{kind: flood, from_step: {a.from_step}, "
                      f"rate_hz: {a.rate_hz:g}, duration_s: {a.duration:g}}}\n")
    runs = {"clean": aps_run(base / "clean", args),
            "flood": aps_run(base / "flood", [*args, "--faults", str(faults)])}
    print(f"realtime --rate {a.rate:g}, {a.steps} steps, seed {a.seed}; flood "
          f"{a.rate_hz:g} Hz per topic for {a.duration:g} s from step {a.from_step}")
    keys = ("steps_completed", "fallback_steps", "state_violations_total",
            "deliveries_not_applied", "transmissions", "messages_rejected_total",
            "sync_messages_rejected")
    print(f"{'':28s}{'clean':>14s}{'flood':>14s}")
    for k in keys:
        print(f"{k:28s}" + "".join(f"{runs[n].get(k)!s:>14s}" for n in runs))
    # what the refusals cost downstream: events published (aggregates stand for many)
    print(f"{'safety events published':28s}" + "".join(
        f"{runs[n].get('published', {}).get('/safety/events')!s:>14s}" for n in runs))
    for n, summary in runs.items():
        lat = summary.get("loop_latency_ms") or {}
        print(f"loop latency [ms] ({n}): median {lat.get('median')}, p95 {lat.get('p95')}, "
              f"max {lat.get('max')} over {lat.get('n')} transmissions")
    print(f"rejected by kind (flood): {runs['flood'].get('rejected_messages')}")
    injected = {k: v for k, v in runs["flood"]["faults_injected_by_kind"].items()
                if k.startswith("rogue_flood:")}
    print(f"published by the rogue: {sum(injected.values())} on {len(injected)} topics")
    print(f"flood achieved: {flood_rate(base / 'flood')}")
    print(f"runs: {base}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
