"""What the two flag-form front ends share (``aps-study`` flags: :mod:`aps_study.clinical`;
``aps-cohort``: :mod:`aps_study.cohort`): their comma-list options, the (patient, policy)
runs, the per-policy medians of the rows, the CSV and Markdown cells of a table, the trace
file names and the versions a result records.

Each front end keeps its own columns, rows and printed lines; this module only holds the
handling that was written twice.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np


def comma_list(text: str) -> list[str]:
    """The non-empty items of a comma-separated option, stripped, in order."""
    return [s.strip() for s in text.split(",") if s.strip()]


def runs(patients: Sequence[str], policies: Sequence[str]) -> list[tuple[str, str]]:
    """Every (patient, policy) pair, patient-major: the order of the rows and tables."""
    return [(p, pol) for p in patients for pol in policies]


def command_line(prog: str, argv: list[str] | None, sys_argv: list[str]) -> str:
    """The command a result says reproduces it (``argv`` as given, else the process's)."""
    return prog + " " + " ".join(argv if argv is not None else sys_argv[1:])


def file_stem(patient: str) -> str:
    """A patient's name in file names (``adult#001`` -> ``adult001``)."""
    return patient.replace("#", "")


def trace_name(patient: str, policy: str) -> str:
    """The file of one run's trace under ``traces/``."""
    return f"{file_stem(patient)}_{policy}.json"


def medians(rows: list[dict], policies: Iterable[str], columns: Sequence[str]) -> dict:
    """Per policy, the median over its rows of each of ``columns``, over the rows that have
    a value (None if none has: e.g. a detection delay without a low)."""
    out: dict = {}
    for pol in policies:
        out[pol] = {}
        for c in columns:
            v = [r[c] for r in rows if r["policy"] == pol and r.get(c) is not None]
            out[pol][c] = float(np.median(v)) if v else None
    return out


def write_csv(path: Path, columns: Sequence[str], rows: Iterable[dict]) -> None:
    """A table as CSV: the header, then one line a row (floats to 4 decimals, None empty)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([f"{r[c]:.4f}" if isinstance(r[c], float) else
                        ("" if r[c] is None else r[c]) for c in columns])


def cell(v: object) -> str:
    """A Markdown table cell: a float to 1 decimal, None as ``-``."""
    if v is None:
        return "-"
    return f"{v:.1f}" if isinstance(v, float) else str(v)


def versions(packages: Iterable[str]) -> dict[str, str]:
    """The installed version of each of ``packages`` (``?`` where one is not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in packages:
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "?"
    return out
