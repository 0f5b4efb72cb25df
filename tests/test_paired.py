"""Paired differences (aps_study.paired): the one implementation the clinical study, the
cohort and the study report use."""

from __future__ import annotations

import numpy as np
from aps_study import clinical, cohort
from aps_study.paired import WORSE, by_patient, difference


def _rows(seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(7):
        for pol in ("periodic", "self-triggered", "bb"):
            rows.append({"patient": f"adult#{i:03d}", "policy": pol,
                         "tir_70_180_pct": float(rng.integers(60, 90)),
                         "below_54_pct": float(rng.integers(0, 3)),
                         "transmissions": int(rng.integers(50, 288))})
    return rows


def test_difference_counts_by_direction() -> None:
    d = [-2.0, 0.0, 1.0, 3.0]
    tir = difference(d, "tir_70_180_pct")  # lower TIR is worse
    assert tir == {"median_diff": 0.5, "worse": 1, "better": 2}
    hypo = difference(d, "below_54_pct")  # higher time below 54 is worse
    assert (hypo["worse"], hypo["better"]) == (2, 1)
    assert difference(d, "transmissions")["worse"] is None  # no direction
    assert WORSE["tir_70_180_pct"] == -1 and WORSE["below_54_pct"] == 1


def test_by_patient_matches_a_direct_computation() -> None:
    rows = _rows(3)
    got = by_patient(rows, ["periodic", "self-triggered", "bb"], "periodic",
                     ["tir_70_180_pct", "below_54_pct"])
    assert set(got) == {"self-triggered", "bb"}
    for pol in ("self-triggered", "bb"):
        for m in ("tir_70_180_pct", "below_54_pct"):
            mine = {r["patient"]: r[m] for r in rows if r["policy"] == pol}
            base = {r["patient"]: r[m] for r in rows if r["policy"] == "periodic"}
            diffs = [mine[p] - base[p] for p in base]
            assert got[pol][m]["median_diff"] == float(np.median(diffs))
            worse = sum(x < 0 for x in diffs) if m.startswith("tir") else sum(x > 0 for x in diffs)
            assert got[pol][m]["worse"] == worse
    assert by_patient(rows, ["self-triggered", "bb"], "periodic", ["tir_70_180_pct"]) == {}


def test_clinical_and_cohort_tables_use_it() -> None:
    rows = _rows(4)
    pols = ["periodic", "self-triggered", "bb"]
    for r in rows:
        r.update(below_70_pct=0.0, above_250_pct=0.0, mean_bg_mg_dl=120.0)
    assert clinical.paired(rows, pols, "bb")["periodic"]["tir_70_180_pct"] == difference(
        [a["tir_70_180_pct"] - b["tir_70_180_pct"] for a, b in zip(
            [r for r in rows if r["policy"] == "periodic"],
            [r for r in rows if r["policy"] == "bb"])], "tir_70_180_pct")
    assert cohort.paired(rows, pols)["bb"]["transmissions"]["worse"] is None
