"""aps_study.frontend: what the clinical study (aps-study flags) and the cohort (aps-cohort)
share, checked against direct computations."""

from __future__ import annotations

import csv

import numpy as np
from aps_study.frontend import cell, comma_list, medians, runs, trace_name, write_csv


def test_medians_skip_missing_values_and_name_none_when_all_are() -> None:
    rows = [{"patient": f"adult#{i:03d}", "policy": pol, "tir": float(i + k), "delay": d}
            for i in range(5) for k, pol in enumerate(("periodic", "bb"))
            for d in [None if i % 2 else 10.0 * i]]
    rows.append({"patient": "child#001", "policy": "basal", "tir": 1.0, "delay": None})
    got = medians(rows, ["periodic", "bb", "basal"], ["tir", "delay"])
    assert got["periodic"]["tir"] == float(np.median([0, 1, 2, 3, 4]))
    assert got["bb"]["tir"] == float(np.median([1, 2, 3, 4, 5]))
    assert got["periodic"]["delay"] == float(np.median([0.0, 20.0, 40.0]))
    assert got["basal"] == {"tir": 1.0, "delay": None}


def test_csv_and_markdown_cells(tmp_path) -> None:
    f = tmp_path / "t.csv"
    write_csv(f, ["patient", "x", "n"], [{"patient": "adult#001", "x": 1 / 3, "n": 7, "y": 0},
                                         {"patient": "median", "x": None, "n": 2}])
    assert list(csv.reader(f.open())) == [["patient", "x", "n"], ["adult#001", "0.3333", "7"],
                                          ["median", "", "2"]]
    assert [cell(v) for v in (None, 2.25, 3, "bb")] == ["-", "2.2", "3", "bb"]


def test_options_and_runs() -> None:
    assert comma_list(" periodic, ,bb,") == ["periodic", "bb"]
    assert runs(["a#1", "b#2"], ["p", "q"]) == [("a#1", "p"), ("a#1", "q"), ("b#2", "p"),
                                                ("b#2", "q")]
    assert trace_name("adult#001", "self-triggered") == "adult001_self-triggered.json"
