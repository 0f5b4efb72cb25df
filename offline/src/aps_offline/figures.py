"""Figures of the paper: Fig. 1 (C∞ in 3-D) and Fig. 2 (X_j against C∞), PNG and SVG."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from .polytope import Polytope

AXIS_LABELS = ("$x_1$ (mg/dL)", "$x_2$ (mg/dL)", "$x_3$ = glucose dev. (mg/dL)")


def faces(P: Polytope) -> np.ndarray:
    """Polygonal facets of a 3-D polytope, vertices ordered around each face.

    Returned as one (faces, k, 3) array, each face padded to the longest by repeating its
    last vertex (a zero-length edge, drawn the same). Why: given a ragged list, matplotlib
    3.11's Poly3DCollection pads with ``np.empty`` and autoscales over the padding, which is
    uninitialised memory and sometimes NaN ("Axis limits cannot be NaN or Inf").
    """
    V = P.vertices()
    Pm = P.minimal()
    faces = []
    for Hi, hi in zip(Pm.H, Pm.h):
        on = V[np.abs(V @ Hi - hi) <= Pm.tol() * 100]
        if len(on) < 3:
            continue
        c = on.mean(axis=0)
        # order by angle in the facet plane
        u = on[0] - c
        u /= np.linalg.norm(u)
        w = np.cross(Hi, u)
        ang = np.arctan2((on - c) @ w, (on - c) @ u)
        faces.append(on[np.argsort(ang)])
    if not faces:
        return np.zeros((0, 3, 3))
    k = max(len(f) for f in faces)
    return np.array([np.vstack([f, np.repeat(f[-1:], k - len(f), axis=0)]) for f in faces])



def draw_polytope(ax: plt.Axes, P: Polytope, color: str, alpha: float = 0.25,
                  label: str | None = None) -> None:
    """Shade a 3-D polytope on a 3-D axis."""
    coll = Poly3DCollection(faces(P), facecolor=color, edgecolor="k", linewidths=0.4,
                            alpha=alpha)
    ax.add_collection3d(coll, autolim=False)  # limits come from X (_setup)
    V = P.vertices()
    ax.scatter(V[:, 0], V[:, 1], V[:, 2], color=color, s=6, label=label)


def _setup(ax: plt.Axes, X: Polytope) -> None:
    V = X.vertices()
    for setter, k in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
        setter(V[:, k].min(), V[:, k].max())
    ax.set_xlabel(AXIS_LABELS[0])
    ax.set_ylabel(AXIS_LABELS[1])
    ax.set_zlabel(AXIS_LABELS[2])


def _save(fig: plt.Figure, out: Path, stem: str) -> list[Path]:
    paths = [out / f"{stem}.png", out / f"{stem}.svg"]
    for p in paths:
        fig.savefig(p, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return paths


def fig_invariant(C: Polytope, X: Polytope, out: Path, title: str = "") -> list[Path]:
    """Fig. 1: the maximal RCI set C∞ inside the state box X."""
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    draw_polytope(ax, C, "tab:blue", 0.35, "C∞ vertices")
    _setup(ax, X)
    ax.set_title(title or f"Maximal robust control invariant set ({C.n_constraints} facets)")
    return _save(fig, out, "fig1_invariant_set")


def fig_feasible_sets(C: Polytope, X: Polytope, sets: dict[int, Polytope | None],
                      out: Path) -> list[Path]:
    """Fig. 2: X_j (orange) against C∞ (blue wireframe) for each j; None marks X_j = ∅."""
    fig = plt.figure(figsize=(5 * len(sets), 4.8))
    for i, (j, Xj) in enumerate(sorted(sets.items())):
        ax = fig.add_subplot(1, len(sets), i + 1, projection="3d")
        coll = Poly3DCollection(faces(C), facecolor="none", edgecolor="tab:blue",
                                linewidths=0.5)
        ax.add_collection3d(coll, autolim=False)
        if Xj is None:
            ax.text2D(0.5, 0.5, f"$X_{j} = \\emptyset$", transform=ax.transAxes, ha="center",
                      fontsize=16, color="tab:red")
            ax.set_title(f"({chr(97 + i)}) j = {j}: empty")
        else:
            draw_polytope(ax, Xj, "tab:orange", 0.4)
            same = "= C∞" if Xj.equals(C) else "⊊ C∞"
            ax.set_title(f"({chr(97 + i)}) j = {j}: $X_{j}$ {same}")
        _setup(ax, X)
    fig.suptitle("Initial states with a robust open-loop j-step sequence (Algorithm 1)")
    return _save(fig, out, "fig2_feasible_sets")


