"""Memory of a long lockstep run (issue 12, item 4): every node's peak RSS and its growth.

Runs the graph (plant, cgm, controller, pump, recorder; the harness's monitor in this
process) in lockstep for ``--steps`` steps (default 8,640 = 30 days of 5-min steps) and prints
for every process its peak RSS (VmHWM) and its RSS at the first tenth and at the end of the
run, with the growth per 1,000 steps between the two (the harness samples /proc at every tenth
of the run). A process whose RSS grows with the number of steps beyond the data it must keep
shows as a growth well above the size of that data.

    .venv/bin/python bench/bench_memory.py [--steps 8640] [--policy self-triggered] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from aps_bringup.harness import RunConfig, run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "offline/configs/paper.yaml"
DAY = ROOT / "scenarios/paper_day.yaml"


def growth(samples: list[list[float]]) -> dict[str, float]:
    """RSS at the first sample and at the last, the growth per 1,000 steps between, and the
    same over the second half of the run (bounded buffers, such as the publishers' history
    of 1,000 messages per topic, fill up in the first half; what still grows is per step)."""
    (s0, r0), (s1, r1) = samples[0], samples[-1]
    sh, rh = samples[len(samples) // 2]

    def per_k(a: float, b: float, ra: float, rb: float) -> float:
        return round((rb - ra) / (b - a) * 1000, 3) if b > a else 0.0

    return {"first_step": s0, "rss_first_mb": r0, "last_step": s1, "rss_last_mb": r1,
            "growth_mb_per_1000_steps": per_k(s0, s1, r0, r1), "half_step": sh,
            "growth_second_half_mb_per_1000_steps": per_k(sh, s1, rh, r1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=8640)
    ap.add_argument("--policy", default="self-triggered")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--no-bag", action="store_true", help="without the recorder")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="aps_bench_mem_") as tmp:
        s = run(RunConfig(system_file=str(PAPER), scenario_file=str(DAY), policy=args.policy,
                          steps=args.steps, out_dir=str(Path(tmp) / "run"),
                          record=not args.no_bag))
    res = {"steps": args.steps, "policy": args.policy, "run_s": s["run_s"],
           "bag_messages_lost": s.get("bag_messages_lost"),
           "processes": {n: {"peak_rss_mb": m["peak_rss_mb"], **growth(m["rss_mb_by_step"])}
                         for n, m in sorted(s["memory"].items())}}
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"{args.steps} lockstep steps ({args.steps / 288:g} days), policy {args.policy}, "
          f"run {s['run_s']:.0f} s")
    print(f"{'process':12s} {'peak RSS':>10s} {'RSS @':>8s} {'MiB':>8s} {'RSS @':>8s} "
          f"{'MiB':>8s} {'MiB/1000 steps':>15s} {'2nd half':>9s}")
    for n, m in res["processes"].items():
        print(f"{n:12s} {m['peak_rss_mb']:10.1f} {m['first_step']:8d} {m['rss_first_mb']:8.1f} "
              f"{m['last_step']:8d} {m['rss_last_mb']:8.1f} {m['growth_mb_per_1000_steps']:15.3f} "
              f"{m['growth_second_half_mb_per_1000_steps']:9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
