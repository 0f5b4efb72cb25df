"""Glucose outcome metrics by the international consensus on CGM metrics (Battelino et al.,
Diabetes Care 2019): percentages of samples in range 70-180 mg/dL, below 70 and 54, above
180 and 250, the coefficient of variation and the mean. One implementation for the monitor's
summary, the cohort study and the clinical study.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def consensus_metrics(bg_mg_dl: Sequence[float] | np.ndarray) -> dict[str, float]:
    """``tir_70_180_pct``, ``below_70_pct``, ``below_54_pct``, ``above_180_pct``,
    ``above_250_pct`` (% of samples, bounds inclusive for the range), ``cv_pct`` (100 · σ/μ,
    population σ) and ``mean_bg_mg_dl`` of a glucose trace [mg/dL]; ValueError if empty."""
    bg = np.asarray(bg_mg_dl, dtype=float)
    if bg.size == 0:
        raise ValueError("no glucose samples")
    return {
        "tir_70_180_pct": 100.0 * float(np.mean((bg >= 70) & (bg <= 180))),
        "below_70_pct": 100.0 * float(np.mean(bg < 70)),
        "below_54_pct": 100.0 * float(np.mean(bg < 54)),
        "above_180_pct": 100.0 * float(np.mean(bg > 180)),
        "above_250_pct": 100.0 * float(np.mean(bg > 250)),
        "cv_pct": 100.0 * float(np.std(bg) / np.mean(bg)),
        "mean_bg_mg_dl": float(np.mean(bg)),
    }
