"""``aps-study``: studies on Dask.

    aps-study run STUDY.yaml --out DIR [--scheduler tcp://HOST:PORT] [--workers N]
                                       [--retries N] [--dashboard] [--quiet]
    aps-study report DIR [--baseline POLICY] [--no-figures] [--into DOC.md]
    aps-study --days 7 --out DIR ...     # the issue-10 clinical study (aps_study.clinical)

``run`` expands the study file (:mod:`aps_study.spec`) into tasks, skips those DIR already
holds, runs the rest on an embedded LocalCluster or the given scheduler
(:mod:`aps_study.engine`) and appends each result to DIR's Parquet dataset
(:mod:`aps_study.store`); rerunning it on the same DIR resumes. ``report`` writes the tables,
figures and a self-contained HTML page from the dataset (:mod:`aps_study.report`).
Exit codes: 0 ok, 1 some tasks failed, 2 bad input, 130 interrupted (rerun to resume).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

SUBCOMMANDS = ("run", "report")


def build_parser() -> argparse.ArgumentParser:
    """The ``aps-study run|report`` argument parser."""
    p = argparse.ArgumentParser(
        prog="aps-study", description=__doc__.splitlines()[0],
        epilog="Without a sub-command, aps-study takes the issue-10 clinical study's flags "
               "(aps-study --days 7 --out DIR; aps-study --days 1 --help lists them).")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run (or resume) a study file into DIR")
    r.add_argument("study", help="study YAML file")
    r.add_argument("--out", required=True, help="dataset directory (created; resumed if it "
                   "exists)")
    r.add_argument("--scheduler", default=None,
                   help="tcp://HOST:PORT of an existing Dask scheduler (default: an embedded "
                        "LocalCluster)")
    r.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: one per core)")
    r.add_argument("--retries", type=int, default=2, help="retries of a task that raised")
    r.add_argument("--window", type=int, default=None,
                   help="tasks in flight (default: 2 per worker thread)")
    r.add_argument("--dashboard", action="store_true", help="LocalCluster dashboard on :8787")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--max-tasks", type=int, default=None, metavar="N",
                   help="refuse a grid of more than N tasks before expanding it (default "
                        "100000)")
    g = sub.add_parser("report", help="tables, figures and report.html from DIR")
    g.add_argument("dir", help="dataset directory written by 'aps-study run'")
    g.add_argument("--baseline", default=None, help="policy of the paired differences "
                   "(default: the study's)")
    g.add_argument("--no-figures", action="store_true")
    g.add_argument("--into", default=None, metavar="DOC.md",
                   help="also replace DOC.md's <!-- study:NAME:begin/end --> block")
    return p


def _err(msg: str) -> int:
    print(f"aps-study: error: {msg}", file=sys.stderr)
    return 2


def cmd_run(args: argparse.Namespace) -> int:
    """``aps-study run``."""
    from .client import close, open_client
    from .engine import run_study
    from .spec import StudyError, load_study
    from .store import Dataset, DatasetError

    if args.retries < 0:
        return _err("--retries: must be >= 0")
    if args.workers is not None and args.workers < 1:
        return _err("--workers: must be >= 1")
    if args.window is not None and args.window < 1:
        return _err("--window: must be >= 1")
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://", "inproc://",
                                                         "ucx://")):
        return _err(f"--scheduler: must be an address like tcp://HOST:PORT, got "
                    f"{args.scheduler!r}")
    from .spec import MAX_TASKS

    if args.max_tasks is not None and args.max_tasks < 1:
        return _err("--max-tasks: must be >= 1")
    try:
        study = load_study(args.study, args.max_tasks or MAX_TASKS)
    except StudyError as exc:
        return _err(str(exc))
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return _err(f"--out: {out} exists and is not a directory")
    data = Dataset(out)
    try:
        data.create()
    except OSError as exc:
        return _err(f"--out: cannot create {out} ({exc.strerror})")
    shutil.copyfile(args.study, out / "study.yaml")
    (out / "study.json").write_text(json.dumps(
        {"name": study.name, "model": study.model, "graph": study.graph,
         "baseline": study.baseline, "tasks": len(study.tasks),
         "policies": list(dict.fromkeys(t["policy"] for t in study.tasks)),
         "command": "aps-study " + " ".join(sys.argv[1:]),
         # the report keeps to these: rows of an older study file or code version stay in
         # the dataset (a rerun of that version skips them) but are not this study's
         "keys": [t["key"] for t in study.tasks]}, indent=1))
    try:
        status = data.status()
    except DatasetError as exc:
        return _err(str(exc))
    left = sum(status.get(t["key"]) != "ok" for t in study.tasks)
    if left == 0:  # nothing to run: no cluster needed
        print(f"{study.name}: {len(study.tasks)} tasks: {len(study.tasks)} already in {out}, "
              "0 run, 0 failed")
        return 0
    try:
        client, cluster = open_client(args.scheduler, args.workers, args.dashboard)
    except OSError as exc:  # no scheduler at that address (distributed raises OSError)
        return _err(f"--scheduler: cannot connect to {args.scheduler} ({exc})")
    try:
        res = run_study(study, data, client, retries=args.retries, window=args.window,
                        progress=not args.quiet)
    except KeyboardInterrupt:
        res = None
    finally:
        try:
            close(client, cluster)
        except (KeyboardInterrupt, Exception) as exc:  # noqa: BLE001 - after an interrupt
            print(f"aps-study: warning: closing the Dask client: {exc!r}", file=sys.stderr)
    if res is None or res.interrupted:
        n = len(data.status())
        print(f"aps-study: interrupted: {n} of {len(study.tasks)} tasks in {out}; rerun the "
              "same command to resume", file=sys.stderr)
        return 130
    print(f"{study.name}: {res.total} tasks: {res.skipped} already in {out}, {res.done} run, "
          f"{res.failed} failed; {res.wall_s:.1f} s wall, {res.task_wall_s:.1f} s in tasks")
    return 1 if res.failed else 0


def cmd_report(args: argparse.Namespace) -> int:
    """``aps-study report``."""
    from .report import ReportError, write_report

    try:
        files = write_report(Path(args.dir), baseline=args.baseline,
                             figures=not args.no_figures,
                             into=Path(args.into) if args.into else None)
    except ReportError as exc:
        return _err(str(exc))
    print("report: " + ", ".join(str(f) for f in files))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aps-study``: ``run``/``report``, else the clinical study's flags."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in SUBCOMMANDS + ("-h", "--help"):
        from .clinical import main as clinical_main

        return clinical_main(argv)
    args = build_parser().parse_args(argv)
    return cmd_run(args) if args.cmd == "run" else cmd_report(args)


if __name__ == "__main__":
    sys.exit(main())
