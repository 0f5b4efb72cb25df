"""Figures both study front ends draw (:mod:`aps_study.clinical`, :mod:`aps_study.cohort`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_bar_figures(out: Path, rows: list[dict], policies: list[str]) -> None:
    """fig_tir.png and fig_transmissions.png: one bar per patient and policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    patients = sorted({r["patient"] for r in rows})
    by = {(r["patient"], r["policy"]): r for r in rows}
    x = np.arange(len(patients))
    wbar = 0.8 / len(policies)
    for key, name, ylabel in (("tir_70_180_pct", "fig_tir.png", "time in 70-180 mg/dL [%]"),
                              ("transmissions", "fig_transmissions.png",
                               "CGM transmissions")):
        fig, ax = plt.subplots(figsize=(max(8, 0.45 * len(patients)), 4.5))
        for i, pol in enumerate(policies):
            ax.bar(x + (i - (len(policies) - 1) / 2) * wbar,
                   [by[(p, pol)][key] for p in patients], wbar, label=pol)
        ax.set_xticks(x, patients, rotation=70, fontsize=8)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
