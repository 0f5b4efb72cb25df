"""Metrics that judge a sleeping CGM: how late a low is seen, and whether a glucose outside the
band went unseen. One implementation for the clinical study's rows and the graph's run
summary (:mod:`aps_common.glycemia` holds the consensus metrics themselves).

All traces are per 5-min step t = 0 .. n-1: ``bg[t]`` true blood glucose, ``cgm[t]`` the CGM
sample of step t, ``tx`` the steps at which the CGM transmitted (a transmission at t carries
the samples since the previous one, backfilled, up to and including step t).

* **Hypoglycaemia detection delay**: an excursion starts at a step s with bg[s] < 70 mg/dL and
  bg[s-1] >= 70 (or s = 0) and ends at the first later step with bg >= 70. It is *detected*
  by the first transmission t >= s that carries a sample k in [s, t] with cgm[k] < 70,
  searched up to DETECT_WINDOW_STEPS steps after the excursion's end (a CGM reading above
  the true glucose may miss a short low altogether: counted as ``undetected``). The delay
  is 5 (t - s) minutes.
* **Unguarded band exits**: steps t with bg[t] outside the band (default 70-250 mg/dL, the
  design's) and no transmission at t or t + 1 (nobody learnt of it within one step).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

STEP_MIN = 5.0
LOW_MG_DL = 70.0
#: How long after a low excursion's end its detection is still searched for [steps].
DETECT_WINDOW_STEPS = 6


def low_excursions(bg: Sequence[float] | np.ndarray,
                   level: float = LOW_MG_DL) -> list[tuple[int, int]]:
    """(start, end) steps of the excursions below ``level`` (end exclusive)."""
    low = np.asarray(bg, dtype=float) < level
    out: list[tuple[int, int]] = []
    t, n = 0, low.size
    while t < n:
        if low[t]:
            s = t
            while t < n and low[t]:
                t += 1
            out.append((s, t))
        else:
            t += 1
    return out


def detection_delays(bg: Sequence[float] | np.ndarray, cgm: Sequence[float] | np.ndarray,
                     tx: Sequence[int], level: float = LOW_MG_DL,
                     window: int = DETECT_WINDOW_STEPS) -> tuple[list[float], int]:
    """(delays in minutes of the detected low excursions, number undetected); see the module
    docstring."""
    cgm = np.asarray(cgm, dtype=float)
    txs = np.asarray(sorted({int(t) for t in tx}), dtype=int)
    delays: list[float] = []
    undetected = 0
    for s, e in low_excursions(bg, level):
        found = None
        prev = -1  # the transmission before s: its samples end before s
        i0 = int(np.searchsorted(txs, s))
        if i0 > 0:
            prev = int(txs[i0 - 1])
        for t in txs[i0:]:
            if t > e + window:
                break
            lo = max(s, prev + 1)
            if lo <= t and bool(np.any(cgm[lo:t + 1] < level)):  # NaN (no sample): False
                found = int(t)
                break
            prev = int(t)
        if found is None:
            undetected += 1
        else:
            delays.append(STEP_MIN * (found - s))
    return delays, undetected


def unguarded_band_exits(bg: Sequence[float] | np.ndarray, tx: Sequence[int],
                         band: tuple[float, float] = (70.0, 250.0)) -> int:
    """Steps with BG outside ``band`` and no transmission at that step or the next."""
    bg = np.asarray(bg, dtype=float)
    seen = np.zeros(bg.size + 1, dtype=bool)
    for t in tx:
        if 0 <= t < seen.size:
            seen[int(t)] = True
    out = (bg < band[0]) | (bg > band[1])
    return int(np.sum(out & ~seen[:bg.size] & ~seen[1:bg.size + 1]))


def sleep_metrics(bg: Sequence[float] | np.ndarray, cgm: Sequence[float] | np.ndarray,
                  tx: Sequence[int], band: tuple[float, float] = (70.0, 250.0)) -> dict:
    """The sleeping-CGM metrics of one run: ``detection_delay_median_min`` and
    ``detection_delay_max_min`` (None without a detected low excursion),
    ``low_excursions``, ``undetected_lows``, ``unguarded_band_exits``, and the time below
    70 / 54 mg/dL on the CGM (``cgm_below_70_pct``, ``cgm_below_54_pct``; the consensus
    metrics' ``below_70_pct`` / ``below_54_pct`` are on BG)."""
    cg = np.asarray(cgm, dtype=float)
    cg = cg[~np.isnan(cg)]  # steps without a sample (a run's summary) do not count
    delays, undetected = detection_delays(bg, cgm, tx)
    return {
        "detection_delay_median_min": float(np.median(delays)) if delays else None,
        "detection_delay_max_min": float(np.max(delays)) if delays else None,
        "low_excursions": len(delays) + undetected,
        "undetected_lows": undetected,
        "unguarded_band_exits": unguarded_band_exits(bg, tx, band),
        "cgm_below_70_pct": 100.0 * float(np.mean(cg < 70)) if cg.size else None,
        "cgm_below_54_pct": 100.0 * float(np.mean(cg < 54)) if cg.size else None,
    }
