"""Benchmark of the per-patient design (issue 10): C∞ and α for all 30 design files.

For every ``designs/*.yaml`` (written by ``aps-design identify``): ``max_rci`` (Pre-set
iteration, HiGHS LPs) and ``safe_time`` (vertex test, j <= the file's α cap), timed with
``time.perf_counter``; prints the total for the 30 patients, median of ``--repeat`` runs
(target: <= 30 s on this machine), and the per-patient median. The identification experiments
(simglucose days) are not part of this figure; ``aps-design identify`` prints their wall time.

    .venv/bin/python bench/bench_design.py [--json] [--repeat 5] [--designs designs]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

from aps_offline.invariant import max_rci
from aps_offline.safe_time import safe_time
from aps_offline.system import load_system

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--designs", default=str(ROOT / "designs"))
    args = ap.parse_args()
    files = sorted(Path(args.designs).glob("*.yaml"))
    if not files:
        print(f"bench_design: no design files in {args.designs}")
        return 2
    systems = [load_system(f) for f in files]
    totals, per = [], []
    for _ in range(args.repeat):
        t_all = time.perf_counter()
        for s in systems:
            t0 = time.perf_counter()
            C = max_rci(s).set
            safe_time(s, C, j_max=6)
            per.append(time.perf_counter() - t0)
        totals.append(time.perf_counter() - t_all)
    out = {"patients": len(files), "repeat": args.repeat,
           "total_s_median": statistics.median(totals),
           "per_patient_ms_median": 1e3 * statistics.median(per),
           "per_patient_ms_max": 1e3 * max(per), "load_average": os.getloadavg()}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"C∞ + α for {len(files)} patients: {out['total_s_median']:.3f} s (median of "
              f"{args.repeat}; target <= 30 s); per patient median "
              f"{out['per_patient_ms_median']:.1f} ms, max {out['per_patient_ms_max']:.1f} ms; "
              f"load average {out['load_average'][0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
