"""The results dataset of a study: a Parquet dataset in ``DIR/results/``, one file per task.

Each finished task's row is written as ``results/<key>.parquet`` (written to a temporary name,
then renamed: a file is either whole or absent), so a study killed at any moment loses only
the tasks in flight, and a task that ran twice (a worker died after finishing it) still has
exactly one row. A failed task's row (``status = failed``, its ``error``) is replaced by the
row of a later successful attempt. Traces go to ``DIR/traces/<key>.json``.

Columns: the task's axes (``key``, ``study``, ``model``, ``graph``, ``policy``, ``patient``,
``days``, ``steps``, ``seed``, ``scenario``, ``fault``, ``loss``, ``opt_<option>``,
``ctl_<controller parameter>``, ``code_version``), the run's metrics, and ``status``,
``error``, ``attempts``, ``run_wall_s``, ``run_worker`` (``run_*``: how it ran, not what it
computed; every ``run_*`` column is such a column).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

#: Columns that describe how a task ran rather than what it computed (they differ between
#: two runs of the same task).
RUN_COLUMNS = ("status", "error", "attempts", "run_wall_s", "run_worker")


class DatasetError(ValueError):
    """A file in ``DIR/results/`` is not a row this code wrote (corrupt, truncated or
    foreign Parquet): one line naming the file; the dataset is never silently partial."""


def _read_row_file(f: Path, columns: list[str] | None = None) -> pa.Table:
    """One row file, its ``key`` and ``status`` columns checked (else DatasetError)."""
    try:
        t = pq.read_table(f, columns=columns)
    except (pa.ArrowException, OSError, ValueError) as exc:
        kind = type(exc).__name__
        raise DatasetError(f"{f}: not a readable results file ({kind}); move it away or "
                           "delete it and rerun to recompute that task") from None
    for col in ("key", "status"):
        if col not in t.column_names or not pa.types.is_string(t.schema.field(col).type):
            raise DatasetError(f"{f}: not a results file of aps-study (no string column "
                               f"{col!r}); move it away or delete it")
    return t


def is_run_column(name: str) -> bool:
    """Whether a column says how a task ran (:data:`RUN_COLUMNS` and every ``run_*``)."""
    return name in RUN_COLUMNS or name.startswith("run_")


def task_columns(task: dict, study: str) -> dict:
    """The axis columns of a task (what identifies it in tables)."""
    cols = {"key": task["key"], "study": study, "model": task["model"], "graph": task["graph"],
            "policy": task["policy"], "patient": task["patient"] or "", "days": task["days"],
            "steps": task["steps"], "seed": task["seed"], "scenario": task["scenario"],
            "fault": task["fault"], "loss": task["loss"], "code_version": task["code_version"]}
    cols.update({f"opt_{k}": v for k, v in sorted(task["options"].items())})
    cols.update({f"ctl_{k}": v for k, v in sorted(task["controller"].items())})
    return cols


class Dataset:
    """``DIR/results/*.parquet`` and ``DIR/traces/``."""

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)
        self.results = self.out / "results"
        self.traces = self.out / "traces"

    def create(self) -> None:
        """Make the directories (an existing dataset is kept: that is the resume)."""
        self.results.mkdir(parents=True, exist_ok=True)

    def status(self) -> dict[str, str]:
        """key -> status of every task with a row."""
        out: dict[str, str] = {}
        if not self.results.is_dir():
            return out
        for f in sorted(self.results.glob("*.parquet")):
            t = _read_row_file(f, ["key", "status"])
            for k, s in zip(t.column("key").to_pylist(), t.column("status").to_pylist()):
                out[k] = s
        return out

    def write(self, row: dict, trace: dict | None = None) -> None:
        """Write one task's row (and trace) atomically."""
        self.create()
        if trace is not None:
            self.traces.mkdir(parents=True, exist_ok=True)
            f = self.traces / f"{row['key']}.json"
            tmp = f.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(trace))
            os.replace(tmp, f)
        f = self.results / f"{row['key']}.parquet"
        tmp = self.results / f".{row['key']}.parquet.tmp"
        pq.write_table(pa.Table.from_pylist([row]), tmp)
        os.replace(tmp, f)

    def read(self) -> pa.Table:
        """All rows as one table (columns missing in some rows are null there)."""
        files = sorted(self.results.glob("*.parquet")) if self.results.is_dir() else []
        if not files:
            return pa.table({"key": pa.array([], pa.string())})
        tables = [_read_row_file(f) for f in files]
        try:
            return pa.concat_tables(tables, promote_options="permissive")
        except pa.ArrowException as exc:
            raise DatasetError(f"{self.results}: row files with incompatible columns "
                               f"({type(exc).__name__})") from None

    def rows(self) -> list[dict]:
        """All rows as dicts, sorted by key."""
        return sorted(self.read().to_pylist(), key=lambda r: r["key"])
