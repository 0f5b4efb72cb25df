"""Figures both study front ends draw (:mod:`aps_study.clinical`, :mod:`aps_study.cohort`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def pyplot():
    """matplotlib's pyplot on the Agg back end (files only, no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path) -> None:
    """Lay ``fig`` out, write it to ``path`` (110 dpi) and close it."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)


def write_bar_figures(out: Path, rows: list[dict], policies: list[str]) -> None:
    """fig_tir.png and fig_transmissions.png: one bar per patient and policy."""
    plt = pyplot()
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
        save(fig, out / name)
