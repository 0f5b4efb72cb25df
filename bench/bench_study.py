"""Benchmark of the clinical study (issue 10): patient-days per wall minute, and where the time
goes (the patient ODE, the decision QP, the estimators, set-up), plus the decision latency.

Runs ``aps-study`` (default: 6 patients x 1 day x the 5 policies = 30 patient-days, 2 workers)
and reads the per-run timings the study records. Prints medians where there are repeats
(``--repeat``). The machine's load average is recorded: other processes on the 2 cores slow
every figure, so compare the shares, not only the absolute times.

    .venv/bin/python bench/bench_study.py [--json] [--patients LIST] [--days 1] [--repeat 1]
    .venv/bin/python bench/bench_study.py --from runs/study/study.json   # a finished study
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import statistics
import tempfile
from pathlib import Path

DEFAULT_PATIENTS = "adolescent#001,adolescent#006,adult#001,adult#006,child#001,child#006"


def summarize(meta: dict) -> dict:
    """Throughput and time shares from a study.json ``meta``."""
    w = meta["worker_time_s"]
    total = sum(w.values())
    return {
        "patient_days": meta["patient_days"], "wall_s": meta["wall_s"],
        "patient_days_per_min": round(meta["patient_days_per_min"], 1),
        "worker_s_per_patient_day": round(total / meta["patient_days"], 3),
        "share_pct": {k.replace("_s", ""): round(100 * v / total, 1) for k, v in w.items()},
        "decision_ms": {k: round(v, 3) if isinstance(v, float) else v
                        for k, v in meta["decision_ms"].items()},  # by_policy if recorded
        "workers": meta["workers"],
        # CPU seconds of the workers per patient-day, and what 2 dedicated cores would give.
        "cpu_s_per_patient_day": (round(meta["worker_cpu_s"] / meta["patient_days"], 3)
                                  if "worker_cpu_s" in meta else None),
        "projected_patient_days_per_min_2_cores": (
            round(2 * 60 * meta["patient_days"] / meta["worker_cpu_s"], 1)
            if meta.get("worker_cpu_s") else None),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--patients", default=DEFAULT_PATIENTS)
    ap.add_argument("--policies", default="periodic,self-triggered,adaptive,bb,basal")
    ap.add_argument("--days", type=float, default=1.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--from", dest="from_file", default=None,
                    help="summarize an existing study.json instead of running")
    args = ap.parse_args()
    if args.from_file:
        runs = [summarize(json.loads(Path(args.from_file).read_text())["meta"])]
    else:
        from aps_study.clinical import main as study_main

        runs = []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()):
                study_main(["--patients", args.patients, "--policies", args.policies,
                            "--days", str(args.days), "--workers", str(args.workers),
                            "--out", d, "--quiet", "--no-figures"])
                runs.append(summarize(json.loads((Path(d) / "study.json").read_text())["meta"]))
    out = {"runs": runs,
           "median_patient_days_per_min": statistics.median(r["patient_days_per_min"]
                                                            for r in runs),
           "median_decision_p99_ms": statistics.median(r["decision_ms"]["p99"] for r in runs),
           "load_average": os.getloadavg(), "cpu_count": os.cpu_count()}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        r = runs[-1]
        print(f"patient-days per wall minute (median of {len(runs)}): "
              f"{out['median_patient_days_per_min']:.1f} ({r['workers']} workers; target >= 130)")
        print(f"worker seconds per patient-day: {r['worker_s_per_patient_day']:.3f}; shares: "
              + ", ".join(f"{k} {v:.1f} %" for k, v in r["share_pct"].items()))
        if r["cpu_s_per_patient_day"] is not None:
            print(f"worker CPU seconds per patient-day: {r['cpu_s_per_patient_day']:.3f} -> "
                  f"{r['projected_patient_days_per_min_2_cores']:.1f} patient-days/min on 2 "
                  "dedicated cores")
        print(f"decision latency: median {r['decision_ms']['median']:.3f} ms, p99 "
              f"{r['decision_ms']['p99']:.3f} ms over {r['decision_ms']['n']} decisions "
              "(target p99 <= 2 ms)")
        for pol, d in r["decision_ms"].get("by_policy", {}).items():
            print(f"  {pol:>15s}: {d['n']} decisions, wall median {d['wall_median_ms']:.3f} ms "
                  f"p99 {d['wall_p99_ms']:.3f} ms; CPU median {d['cpu_median_ms']:.3f} ms "
                  f"p99 {d['cpu_p99_ms']:.3f} ms")
        print(f"load average {out['load_average'][0]:.2f} on {out['cpu_count']} cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
