"""The Pareto study of a sleeping CGM: transmissions per day against TIR, time < 70 mg/dL and
hypoglycaemia detection delay, per policy, and whether a policy beats the fixed-K curve.

From the rows of a clinical study (``study.json``, one row per patient and policy):

1. **Points**: per policy the median over patients of ``transmissions_per_day``,
   ``tir_70_180_pct``, ``below_70_pct``, ``detection_delay_median_min`` and
   ``detection_delay_max_min`` (patients with a detected low only), and the number of
   patients meeting the consensus targets (TIR > 70 %, < 70 below 4 %, < 54 below 1 %).
2. **The fixed-K curve**: periodic (K = 1) and every fixed-K of the study, ordered by their
   transmissions per day; TIR and time < 70 interpolated linearly in transmissions per day
   (:func:`numpy.interp`). Below the curve's lowest rate (fewer transmissions than any timer
   of the study) the value of that lowest-rate timer is used (``clamped``): a timer sleeping
   longer could only be compared by running it.
3. **Dominance** of a policy P at its own rate x: TIR(P) >= TIR_fixed(x) and
   below_70(P) <= below_70_fixed(x) — for the cohort medians, and per patient (each patient's
   own fixed-K curve at that patient's rate); reported as the number of patients dominating.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from aps_common.policy import fixed_k

#: The consensus targets (Battelino et al. 2019, adults with type 1 diabetes).
CONSENSUS = {"tir_70_180_pct": (">", 70.0), "below_70_pct": ("<", 4.0),
             "below_54_pct": ("<", 1.0)}
POINT_KEYS = ("transmissions_per_day", "tir_70_180_pct", "below_70_pct", "below_54_pct",
              "detection_delay_median_min", "detection_delay_max_min",
              "unguarded_band_exits", "guard_wakes")


def meets_consensus(row: dict) -> bool:
    """Does one patient's row meet all three consensus targets?"""
    ok = True
    for k, (op, v) in CONSENSUS.items():
        ok &= row[k] > v if op == ">" else row[k] < v
    return bool(ok)


def _median(vals: list) -> float | None:
    v = [x for x in vals if x is not None]
    return float(np.median(v)) if v else None


def points(rows: list[dict], policies: list[str]) -> dict[str, dict]:
    """Step 1 of the module docstring, per policy."""
    out = {}
    for p in policies:
        rs = [r for r in rows if r["policy"] == p]
        if not rs:
            continue
        d = {k: _median([r.get(k) for r in rs]) for k in POINT_KEYS}
        d["consensus_patients"] = sum(meets_consensus(r) for r in rs)
        d["patients"] = len(rs)
        out[p] = d
    return out


def fixed_curve(rows: list[dict], patient: str | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(transmissions/day, TIR, below_70) of the fixed-K policies (periodic included) sorted
    by rate; medians over patients when ``patient`` is None. None with fewer than 2 points."""
    by: dict[int, list[dict]] = {}
    for r in rows:
        try:
            k = fixed_k(r["policy"])
        except ValueError:
            k = None
        if k is not None and (patient is None or r["patient"] == patient):
            by.setdefault(k, []).append(r)
    if len(by) < 2:
        return None
    pts = sorted(([float(np.median([r[c] for r in rs])) for c in
                   ("transmissions_per_day", "tir_70_180_pct", "below_70_pct")]
                  for rs in by.values()), key=lambda v: v[0])
    a = np.array(pts)
    return a[:, 0], a[:, 1], a[:, 2]


def dominance(rows: list[dict], policy: str) -> dict | None:
    """Step 3 for ``policy``: cohort medians against the median curve, and per patient."""
    curve = fixed_curve(rows)
    mine = [r for r in rows if r["policy"] == policy]
    if curve is None or not mine:
        return None
    x, tir, low = curve
    rate = float(np.median([r["transmissions_per_day"] for r in mine]))
    med_tir = float(np.median([r["tir_70_180_pct"] for r in mine]))
    med_low = float(np.median([r["below_70_pct"] for r in mine]))
    f_tir, f_low = float(np.interp(rate, x, tir)), float(np.interp(rate, x, low))
    n_dom = n = 0
    per = {}
    for r in mine:
        c = fixed_curve(rows, r["patient"])
        if c is None:
            continue
        n += 1
        pt = float(np.interp(r["transmissions_per_day"], c[0], c[1]))
        pl = float(np.interp(r["transmissions_per_day"], c[0], c[2]))
        ok = r["tir_70_180_pct"] >= pt and r["below_70_pct"] <= pl
        n_dom += ok
        per[r["patient"]] = {"tir_fixed": pt, "below_70_fixed": pl, "dominates": bool(ok)}
    return {"rate_per_day": rate, "tir": med_tir, "below_70": med_low,
            "tir_fixed_at_rate": f_tir, "below_70_fixed_at_rate": f_low,
            "clamped": bool(rate < x[0]),
            "cohort_dominates": bool(med_tir >= f_tir and med_low <= f_low),
            "patients_dominating": n_dom, "patients": n, "per_patient": per}


def pareto(rows: list[dict], policies: list[str]) -> dict:
    """``{"points", "dominance"}`` of a study (dominance for every policy that is neither
    periodic nor fixed-K nor a reference, when the study has a fixed-K curve)."""
    dom = {}
    for p in policies:
        try:
            k = fixed_k(p)
        except ValueError:
            k = None
        if k is None and p not in ("bb", "basal"):
            d = dominance(rows, p)
            if d is not None:
                dom[p] = d
    return {"points": points(rows, policies), "dominance": dom}


def _fmt(v, spec: str = ".1f") -> str:
    return "-" if v is None else format(v, spec)


def markdown(par: dict) -> list[str]:
    """The Pareto table and the dominance lines (markdown)."""
    L = [("| policy | tx/day | TIR % | < 70 % | < 54 % | delay median min | delay max min | "
          "unguarded band exits | guard wakes | consensus patients |"),
         "|---|---|---|---|---|---|---|---|---|---|"]
    for p, d in sorted(par["points"].items(), key=lambda kv: -(kv[1]["transmissions_per_day"]
                                                                or 0.0)):
        L.append(f"| {p} | {_fmt(d['transmissions_per_day'])} | {_fmt(d['tir_70_180_pct'])} | "
                 f"{_fmt(d['below_70_pct'], '.2f')} | {_fmt(d['below_54_pct'], '.2f')} | "
                 f"{_fmt(d['detection_delay_median_min'], '.0f')} | "
                 f"{_fmt(d['detection_delay_max_min'], '.0f')} | "
                 f"{_fmt(d['unguarded_band_exits'], '.0f')} | {_fmt(d['guard_wakes'], '.0f')} | "
                 f"{d['consensus_patients']} / {d['patients']} |")
    for p, d in par["dominance"].items():
        L += ["", (f"{p} at {d['rate_per_day']:.1f} transmissions/day: TIR {d['tir']:.1f} % vs "
                   f"fixed-K curve {d['tir_fixed_at_rate']:.1f} %, < 70 {d['below_70']:.2f} % vs "
                   f"{d['below_70_fixed_at_rate']:.2f} %"
                   + (" (below the curve's lowest rate: compared with its lowest-rate timer)"
                      if d["clamped"] else "")
                   + f"; cohort {'dominates' if d['cohort_dominates'] else 'does not dominate'}"
                   f", {d['patients_dominating']} of {d['patients']} patients dominate")]
    return L


def figure(path: Path, par: dict) -> None:
    """fig_pareto.png: TIR, time < 70 and median detection delay against transmissions/day."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = par["points"]
    fixed = sorted((p for p in pts if _is_fixed(p)),
                   key=lambda p: pts[p]["transmissions_per_day"])
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, key, lab in zip(axes, ("tir_70_180_pct", "below_70_pct",
                                   "detection_delay_median_min"),
                            ("median TIR 70-180 [%]", "median time < 70 [%]",
                             "median detection delay [min]")):
        fx = [(pts[p]["transmissions_per_day"], pts[p][key]) for p in fixed
              if pts[p][key] is not None]
        if fx:
            ax.plot(*zip(*fx), "o-", color="0.5", label="periodic / fixed-K")
            for p in fixed:
                if pts[p][key] is not None:
                    ax.annotate(p.replace("fixed-", "K"), (pts[p]["transmissions_per_day"],
                                                             pts[p][key]), fontsize=6)
        for p in pts:
            if not _is_fixed(p) and pts[p][key] is not None:
                ax.plot(pts[p]["transmissions_per_day"], pts[p][key], "s", label=p)
        ax.set_xscale("symlog", linthresh=10)
        ax.set_xlabel("transmissions per day (median)")
        ax.set_ylabel(lab)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _is_fixed(p: str) -> bool:
    try:
        return fixed_k(p) is not None
    except ValueError:
        return False
