"""Benchmarks of the study engine (issue 11) and of the clinical study (issue 10).

Default (issue 11): the same study (``--patients`` x periodic, self-triggered x ``--days``
on the patient model, aps-cohort's loop) through the Dask engine three ways: an embedded
LocalCluster with 1 worker, with 2 workers, and an external ``dask scheduler`` with 2
``dask worker`` processes started here on 127.0.0.1. Per way: patient-days per wall minute
(from connecting to the last row written, cluster start-up excluded); the scheduler overhead
per task, the median gap on a worker between the end of one task and the start of its next
(worker clock: dispatch and result hand-off); and the idle time per task, (wall x workers -
sum of the tasks' own wall times) / tasks, which adds the tail (workers idle at the end while
the last tasks finish) and start-up of the first task. Parallel
efficiency = 2-worker rate / (2 x 1-worker rate), measured side by side in one run; medians
over ``--repeat``. The load average is recorded: other processes on the 2 cores lower it.

    .venv/bin/python bench/bench_study.py [--json] [--patients LIST] [--days 1] [--repeat 1]
        [--doc docs/studies.md]        # also the table in docs/studies.md
    .venv/bin/python bench/bench_study.py --render results/studies/bench_engine.json \
        --doc docs/studies.md          # redraw the table from a result file

``--clinical`` (issue 10): patient-days per wall minute of the clinical study and where the
time goes (the patient ODE, the decision QP, the estimators, set-up), plus the decision
latency. Runs ``aps-study`` flag form (default: 6 patients x 1 day x the 5 policies = 30
patient-days, 2 workers) and reads the per-run timings the study records.

    .venv/bin/python bench/bench_study.py --clinical [--json] [--patients LIST] [--days 1]
    .venv/bin/python bench/bench_study.py --clinical --from runs/study/study.json
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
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


ENGINE_PATIENTS = ("adolescent#001,adolescent#002,adult#001,adult#002,adult#003,child#001,"
                   "child#002,child#003")


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def external_cluster(n_workers: int):
    """``dask scheduler`` + ``n_workers`` single-threaded ``dask worker`` processes on
    127.0.0.1; yields the scheduler address; stops them all."""
    import subprocess
    import sys

    from distributed import Client

    bindir = Path(sys.executable).parent
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = []
    try:
        procs.append(subprocess.Popen([str(bindir / "dask"), "scheduler", "--host", "127.0.0.1",
                                       "--port", str(port), "--no-dashboard"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        for _ in range(n_workers):
            procs.append(subprocess.Popen(
                [str(bindir / "dask"), "worker", address, "--nthreads", "1", "--no-dashboard",
                 "--host", "127.0.0.1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(address, timeout="60s") as c:
            c.wait_for_workers(n_workers, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=20)


def engine_run(study_file: Path, workers: int, scheduler: str | None) -> dict:
    """One run of the study into a fresh dataset: rate and overhead per task."""
    from aps_study.client import close, open_client
    from aps_study.engine import run_study
    from aps_study.spec import load_study
    from aps_study.store import Dataset

    study = load_study(study_file)
    with tempfile.TemporaryDirectory() as d:
        client, cluster = open_client(scheduler, workers)
        try:
            n = sum(client.nthreads().values())
            res = run_study(study, Dataset(d), client, retries=0, progress=False)
        finally:
            close(client, cluster)
        rows = Dataset(d).rows()
    # Scheduler overhead: on each worker, the gap between one task's end and the next one's
    # start (the worker's own clock), i.e. dispatch + result hand-off, not the idle tail.
    gaps = []
    for w in {r["run_worker"] for r in rows}:
        mine = sorted((r["run_started"], r["run_finished"]) for r in rows if r["run_worker"] == w)
        gaps += [b[0] - a[1] for a, b in itertools.pairwise(mine)]
    if res.failed:
        raise RuntimeError(f"{res.failed} tasks failed")
    pdays = sum(t["days"] for t in study.tasks)
    return {"workers": n, "scheduler": "external" if scheduler else "LocalCluster",
            "tasks": res.total, "patient_days": pdays, "wall_s": round(res.wall_s, 3),
            "task_wall_s": round(res.task_wall_s, 3),
            "patient_days_per_min": round(pdays / res.wall_s * 60.0, 2),
            "overhead_ms_per_task": round(1e3 * statistics.median(gaps), 1) if gaps else None,
            "overhead_max_ms": round(1e3 * max(gaps), 1) if gaps else None,
            # every second a worker was not running a task, per task (incl. the idle tail)
            "idle_ms_per_task": round(1e3 * (res.wall_s * n - res.task_wall_s) / res.total, 1)}


def engine_bench(args: argparse.Namespace) -> dict:
    """1 and 2 local workers and 2 external workers, side by side, ``--repeat`` times."""
    import yaml

    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "bench.yaml"
        f.write_text(yaml.safe_dump({
            "name": "bench", "model": "patient",
            "system": str(root / "offline/configs/paper.yaml"),
            "scenario": str(root / "scenarios/patient_day.yaml"),
            "patients": args.patients.split(","), "policies": ["periodic", "self-triggered"],
            "days": args.days, "seeds": [1], "traces": False}))
        runs: dict[str, list[dict]] = {"local_1": [], "local_2": [], "external_2": []}
        for _ in range(args.repeat):
            runs["local_1"].append(engine_run(f, 1, None))
            runs["local_2"].append(engine_run(f, 2, None))
            with external_cluster(2) as address:
                runs["external_2"].append(engine_run(f, 2, address))
    med = {k: {m: statistics.median(r[m] for r in v)
               for m in ("patient_days_per_min", "overhead_ms_per_task", "idle_ms_per_task",
                         "wall_s")}
           for k, v in runs.items()}
    eff = [r2["patient_days_per_min"] / (2 * r1["patient_days_per_min"])
           for r1, r2 in zip(runs["local_1"], runs["local_2"])]
    return {"study": {"patients": args.patients, "policies": ["periodic", "self-triggered"],
                      "days": args.days, "model": "patient"},
            "runs": runs, "medians": med,
            "parallel_efficiency": round(statistics.median(eff), 3),
            "max_overhead_ms_per_task": max(m["overhead_ms_per_task"] for m in med.values()),
            "targets": {"parallel_efficiency": ">= 0.8", "overhead_ms_per_task": "<= 50"},
            "load_average": os.getloadavg(), "cpu_count": os.cpu_count()}


BEGIN, END = "<!-- bench-engine:begin -->", "<!-- bench-engine:end -->"


def render(out: dict) -> str:
    """The Markdown table of an engine benchmark result."""
    names = {"local_1": "LocalCluster, 1 worker", "local_2": "LocalCluster, 2 workers",
             "external_2": "external scheduler, 2 workers"}
    L = [("| engine | patient-days / min | scheduler overhead per task [ms] | "
         "idle per task incl. tail [ms] | wall [s] |"), "|---|---|---|---|---|"]
    for k, m in out["medians"].items():
        L.append(f"| {names.get(k, k)} | {m['patient_days_per_min']:.1f} | "
                 f"{m['overhead_ms_per_task']:.1f} | {m['idle_ms_per_task']:.1f} | "
                 f"{m['wall_s']:.1f} |")
    n = len(out["runs"]["local_1"])
    L += ["", (f"Parallel efficiency (2-worker rate / (2 x 1-worker rate)): "
          f"**{out['parallel_efficiency']:.2f}** (target >= 0.8); largest overhead per task "
          f"**{out['max_overhead_ms_per_task']:.1f} ms** (target <= 50); medians of {n} "
          f"repeat(s), {out['study']['patients'].count(',') + 1} patients x 2 policies x "
          f"{out['study']['days']:g} day; load average {out['load_average'][0]:.1f} on "
          f"{out['cpu_count']} cores at the end (other jobs share the machine).")]
    return "\n".join(L)


def write_doc(doc: Path, out: dict) -> None:
    """Replace the bench-engine block of ``doc`` with :func:`render`."""
    text = doc.read_text()
    head, rest = text.split(BEGIN, 1)
    doc.write_text(head + BEGIN + "\n" + render(out) + "\n" + END + rest.split(END, 1)[1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--doc", default=None, help="engine: write the table into this file's "
                    "bench-engine block")
    ap.add_argument("--render", default=None, help="engine: a result JSON to render "
                    "(with --doc) instead of running")
    ap.add_argument("--clinical", action="store_true",
                    help="the issue-10 clinical study benchmark instead of the engine's")
    ap.add_argument("--patients", default=DEFAULT_PATIENTS)
    ap.add_argument("--policies", default="periodic,self-triggered,adaptive,bb,basal")
    ap.add_argument("--days", type=float, default=1.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--from", dest="from_file", default=None,
                    help="summarize an existing study.json instead of running")
    args = ap.parse_args()
    if not args.clinical:
        if args.patients == DEFAULT_PATIENTS:
            args.patients = ENGINE_PATIENTS
        out = (json.loads(Path(args.render).read_text()) if args.render
               else engine_bench(args))
        if args.doc:
            write_doc(Path(args.doc), out)
        if args.json:
            print(json.dumps(out, indent=1))
        else:
            for k, m in out["medians"].items():
                print(f"{k:>11s}: {m['patient_days_per_min']:.1f} patient-days/min, overhead "
                      f"{m['overhead_ms_per_task']:.1f} ms per task ({m['wall_s']:.1f} s)")
            print(f"parallel efficiency (2 local / 2 x 1 local): {out['parallel_efficiency']:.2f}"
                  f" (target >= 0.8); load average {out['load_average'][0]:.2f} on "
                  f"{out['cpu_count']} cores")
        return 0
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
