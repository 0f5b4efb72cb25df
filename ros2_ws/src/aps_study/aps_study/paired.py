"""Paired differences between two policies run on the same patients and days.

For each matched pair (a row of the policy, the row of the baseline with the same patient,
seed, scenario...), the difference d = policy - baseline of an outcome; over the pairs:

1. ``median_diff``: the median of d (the study's unit is the patient, so the median over
   patients, not a pooled mean);
2. ``worse`` / ``better``: how many pairs got worse / better, for an outcome with a
   direction (:data:`WORSE`: +1 when a higher value is worse, -1 when lower is worse); an
   outcome without one (transmissions, mean glucose) has ``None`` for both;
3. a tie (d = 0) counts as neither.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

#: Direction of the outcomes whose paired difference counts worse/better: +1 higher is worse.
WORSE = {"tir_70_180_pct": -1, "below_70_pct": 1, "below_54_pct": 1, "above_180_pct": 1,
         "above_250_pct": 1, "outside_cinf_steps": 1, "fallback_steps": 1,
         "outside_unexplained_steps": 1, "guaranteed_percent": -1, "inside_w_guaranteed": 1}


def difference(diff: Iterable[float], metric: str) -> dict:
    """``{"median_diff", "worse", "better"}`` of the paired differences ``diff`` of
    ``metric`` (see the module docstring)."""
    d = np.asarray(list(diff), dtype=float)
    direction = WORSE.get(metric)
    return {"median_diff": float(np.median(d)),
            "worse": None if direction is None else int(np.sum(direction * d > 0)),
            "better": None if direction is None else int(np.sum(direction * d < 0))}


def by_patient(rows: list[dict], policies: Sequence[str], base: str,
               metrics: Sequence[str]) -> dict:
    """Per policy other than ``base``: :func:`difference` of each metric over the patients
    (one row per patient and policy). Empty if ``base`` is not among ``policies``."""
    if base not in policies:
        return {}
    by = {(r["patient"], r["policy"]): r for r in rows}
    patients = list(dict.fromkeys(r["patient"] for r in rows))
    return {pol: {m: difference((by[(p, pol)][m] - by[(p, base)][m] for p in patients), m)
                  for m in metrics}
            for pol in policies if pol != base}


#: How a cell shows the worse/better counts (``str.format`` of a :func:`difference` result).
COUNTS_WORDS = " ({worse} worse, {better} better)"


def cell(v: dict, digits: int = 1, counts: str = COUNTS_WORDS) -> str:
    """One Markdown cell of a paired difference: the median difference with its sign, then
    the worse/better counts for an outcome with a direction."""
    return f"{v['median_diff']:+.{digits}f}" + (counts.format(**v) if v["worse"] is not None
                                                 else "")


def table(pair: dict[str, dict[str, dict]], digits: int = 1,
          counts: str = COUNTS_WORDS) -> list[str]:
    """The Markdown table (header, rule, one row per policy) of :func:`by_patient`'s result."""
    keys = list(next(iter(pair.values())))
    return (["| policy | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
            + [f"| {pol} | " + " | ".join(cell(v, digits, counts) for v in d.values()) + " |"
               for pol, d in pair.items()])

