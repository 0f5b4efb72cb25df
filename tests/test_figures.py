"""Figures of C∞ and X_j: drawn from finite data whatever uninitialised memory holds.

matplotlib 3.11 pads ragged polygon lists with ``np.empty`` and autoscales over the padding;
CI once failed with "Axis limits cannot be NaN or Inf" (the autoscale margin overflowed).
Filling ``np.empty`` with the largest float (garbage memory can decode to such values) makes
that bug deterministic: the figures must still be written, with finite axis limits.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest
from aps_offline import figures
from aps_offline.polytope import Polytope


def _prism() -> Polytope:
    """A triangular prism: two triangular and three quadrilateral facets (ragged faces)."""
    H = np.array([[-1.0, 0, 0], [0, -1, 0], [1, 1, 0], [0, 0, 1], [0, 0, -1]])
    h = np.array([0.0, 0, 1, 2, 0])
    return Polytope(H, h)


@pytest.fixture
def garbage_empty(monkeypatch: pytest.MonkeyPatch) -> None:
    real = np.empty

    def empty(shape, dtype=float, *args, **kwargs):
        a = real(shape, dtype, *args, **kwargs)
        if np.issubdtype(a.dtype, np.floating):
            a.fill(np.finfo(a.dtype).max)
        return a

    monkeypatch.setattr(np, "empty", empty)


def test_faces_are_one_padded_array_of_closed_polygons() -> None:
    F = figures.faces(_prism())
    assert F.ndim == 3 and F.shape[0] == 5 and F.shape[2] == 3
    assert np.isfinite(F).all()
    # every face lies on one facet plane of the prism (padding repeats a real vertex)
    P = _prism()
    for face in F:
        assert any(np.allclose(face @ Hi, hi) for Hi, hi in zip(P.H, P.h))


def test_figures_written_when_empty_memory_is_huge(garbage_empty: None, tmp_path) -> None:
    P = _prism()
    X = Polytope.from_box(np.array([-1.0, -1, -1]), np.array([2.0, 2, 3]))
    paths = figures.fig_invariant(P, X, tmp_path) + figures.fig_feasible_sets(
        P, X, {1: P, 2: None}, tmp_path)
    assert all(p.exists() and p.stat().st_size > 0 for p in paths)
    plt.close("all")


def test_axis_limits_are_the_state_box(garbage_empty: None) -> None:
    X = Polytope.from_box(np.array([-1.0, -1, -1]), np.array([2.0, 2, 3]))
    ax = plt.figure().add_subplot(projection="3d")
    figures.draw_polytope(ax, _prism(), "tab:blue")
    figures._setup(ax, X)
    lims = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()])
    assert np.isfinite(lims).all()
    assert np.allclose(lims, [[-1, 2], [-1, 2], [-1, 3]])
    plt.close("all")
