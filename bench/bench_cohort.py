"""Benchmark of the virtual-patient cohort (issue 6): simulated patient-days per wall minute.

Runs ``aps-cohort`` (all 30 simglucose patients x periodic, self-triggered, loss-tolerant, one
simulated day each by default: 90 patient-days) once per entry of ``--workers`` and prints:

- ``patient_days_per_wall_min``: patient-days / wall minutes of the parallel part (from the
  submission of the first run to the last result, worker start-up included);
- ``patient_days_per_wall_min_total``: the same over the whole command (imports, the offline
  design in the parent, tables; no figures);
- ``s_per_patient_day_cpu``: wall seconds per patient-day times the number of workers.

The machine's load average is recorded: other processes on the 2 cores slow every figure.

    .venv/bin/python bench/bench_cohort.py [--json] [--workers 2] [--patients all] [--steps 288]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from aps_study.cohort import main as cohort_main

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--workers", default="2", help="comma-separated worker counts, e.g. 1,2")
    ap.add_argument("--patients", default="all")
    ap.add_argument("--policies", default="periodic,self-triggered,loss-tolerant")
    ap.add_argument("--steps", type=int, default=288)
    args = ap.parse_args()
    res: dict = {"patients": args.patients, "policies": args.policies, "steps": args.steps,
                 "cpu_count": os.cpu_count(), "load_average_before": os.getloadavg(),
                 "runs": []}
    for w in [int(x) for x in args.workers.split(",") if x.strip()]:
        with tempfile.TemporaryDirectory(prefix="bench_cohort_") as tmp:
            t0 = time.monotonic()
            with contextlib.redirect_stdout(sys.stderr):  # the cohort's own summary
                rc = cohort_main(["--config", str(ROOT / "offline/configs/paper.yaml"),
                                  "--scenario", str(ROOT / "scenarios/patient_day.yaml"),
                                  "--patients", args.patients, "--policies", args.policies,
                                  "--steps", str(args.steps), "--workers", str(w),
                                  "--out", tmp, "--quiet", "--no-figures"])
            total = time.monotonic() - t0
            if rc != 0:
                print(f"bench_cohort: aps-cohort exited with {rc}", file=sys.stderr)
                return 1
            meta = json.loads((Path(tmp) / "cohort.json").read_text())["meta"]
        days = meta["patient_days"]
        res["runs"].append({
            "workers": w, "patient_days": days, "pool_wall_s": meta["wall_s"],
            "total_wall_s": round(total, 3),
            "patient_days_per_wall_min": round(days / meta["wall_s"] * 60.0, 2),
            "patient_days_per_wall_min_total": round(days / total * 60.0, 2),
            "s_per_patient_day_cpu": round(meta["wall_s"] * w / days, 3),
            "load_average_after": os.getloadavg()})
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    print(f"cohort: patients={args.patients} policies={args.policies} steps={args.steps} "
          f"(cpu_count {res['cpu_count']}, load before "
          f"{' '.join(f'{x:.1f}' for x in res['load_average_before'])})")
    for r in res["runs"]:
        print(f"  workers {r['workers']}: {r['patient_days']:g} patient-days in "
              f"{r['pool_wall_s']:.1f} s -> {r['patient_days_per_wall_min']:.1f} patient-days "
              f"per wall minute ({r['patient_days_per_wall_min_total']:.1f} including start-up; "
              f"{r['s_per_patient_day_cpu']:.2f} worker-s per patient-day)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
