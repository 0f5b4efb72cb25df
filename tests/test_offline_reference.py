"""Speed-ups must not change results: today's outputs on the shipped configs, compared.

``tests/data/offline_reference.json`` was captured from the code before the offline-scale
changes (its ``_about`` names the commit): C∞ of ``paper.yaml`` and ``six_state.yaml`` (H, h,
vertices, facet growth per iteration, volume), α and the per-j tables of both methods, and
the first 7 Pre-set iterates of ``paper_as_printed.yaml`` (which does not converge).

Tolerances (stated, scale-aware; the sets are at the scale s = 30 mg/dL of the state box):
* facet and vertex counts, iteration counts, α and every table entry: exact;
* sets: every reference vertex satisfies the new ``H x <= h + TOL`` and every new vertex the
  reference inequalities, with ``TOL = 10 * rtol * s = 3e-5`` (rtol = 1e-7, the tolerance of
  the vertex tests); checked with numpy only, not with the library's ``contains``;
* vertices: each new vertex within ``TOL`` (max-norm) of a reference vertex and vice versa;
* volume (Qhull of the vertices): relative 1e-8.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from aps_offline.invariant import max_rci
from aps_offline.safe_time import safe_time
from aps_offline.system import load_system
from scipy.spatial import ConvexHull

ROOT = Path(__file__).resolve().parents[1]
REF = json.loads((Path(__file__).parent / "data" / "offline_reference.json").read_text())
SCALE = 30.0
TOL = 10 * 1e-7 * SCALE
VOLUME_RTOL = 1e-8


def _normalized(H: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    nrm = np.linalg.norm(H, axis=1)
    return H / nrm[:, None], h / nrm


def assert_same_set(H1, h1, V1, H2, h2, V2) -> None:
    """Mutual containment of the vertex sets and vertex matching, with TOL."""
    H1, h1 = _normalized(np.asarray(H1), np.asarray(h1))
    H2, h2 = _normalized(np.asarray(H2), np.asarray(h2))
    V1, V2 = np.asarray(V1), np.asarray(V2)
    assert np.max(V1 @ H2.T - h2) <= TOL
    assert np.max(V2 @ H1.T - h1) <= TOL
    d = np.max(np.abs(V1[:, None, :] - V2[None, :, :]), axis=2)
    assert np.max(np.min(d, axis=1)) <= TOL and np.max(np.min(d, axis=0)) <= TOL


@pytest.fixture(scope="module", params=["paper", "six_state"])
def case(request):
    name = request.param
    system = load_system(ROOT / "offline" / "configs" / f"{name}.yaml")
    res = max_rci(system)
    return name, system, res


def test_cinf_identical_to_reference(case):
    name, _, res = case
    ref = REF[name]
    assert res.converged
    assert res.iterations == ref["iterations"]
    assert res.facets == ref["facet_growth"]
    C = res.set
    V = C.vertices()
    assert C.n_constraints == ref["facets"]
    assert V.shape[0] == ref["vertices"]
    assert_same_set(C.H, C.h, V, ref["H"], ref["h"], ref["V"])
    assert ConvexHull(V).volume == pytest.approx(ref["volume"], rel=VOLUME_RTOL)


@pytest.mark.parametrize("method", ["vertex", "projection"])
def test_alpha_identical_to_reference(case, method):
    name, system, res = case
    ref = REF[name]
    st = safe_time(system, res.set, method)
    assert st.alpha == (ref["alpha"] if method == "vertex" else ref["alpha_projection"])
    table = ref["table"] if method == "vertex" else ref["table_proj"]
    got = [r.as_dict() for r in st.table]
    assert [{k: r[k] for k in table[0]} for r in got] == table


def test_printed_model_iterates_identical_to_reference():
    ref = REF["paper_as_printed_7_iterations"]
    system = load_system(ROOT / "offline" / "configs" / "paper_as_printed.yaml")
    res = max_rci(system, max_iter=7)
    assert res.status == "not_converged"
    assert res.facets == ref["facet_growth"]
    P = res.set
    V = P.vertices()
    Vref = _vertices(np.asarray(ref["H"]), np.asarray(ref["h"]))
    assert_same_set(P.H, P.h, V, ref["H"], ref["h"], Vref)


def _vertices(H: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Vertices of {H x <= h} by scipy's Qhull directly (independent of the library)."""
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection

    H, h = _normalized(H, h)
    n = H.shape[1]
    lp = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.hstack([H, np.ones((len(h), 1))]), b_ub=h,
                 bounds=[(None, None)] * n + [(0, None)], method="highs")
    hs = HalfspaceIntersection(np.hstack([H, -h[:, None]]), lp.x[:n])
    V = hs.intersections
    keep = np.unique(np.round(V / TOL), axis=0, return_index=True)[1]
    return V[np.sort(keep)]
