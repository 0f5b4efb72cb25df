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

The reference was captured from this library, so a bug present then would be in it too:
:func:`test_reference_is_invariant_and_alpha_exact_by_independent_lps` checks the reference
sets themselves from the YAML numbers with scipy's ``linprog`` (HiGHS through scipy, not the
library's highspy model): every vertex has an input in U that keeps its successor in the set
for every vertex of W (robust invariance), and the stacked open-loop LP of eq. (8) is feasible
for every vertex at j = α and infeasible for some vertex at j = α + 1, within ``TOL``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from aps_offline.invariant import max_rci
from aps_offline.safe_time import safe_time
from aps_offline.system import load_system
from conftest import ROOT
from scipy.spatial import ConvexHull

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
    st = safe_time(system, res.set, method, full_table=True)  # the reference's full table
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


def _box(doc: dict, key: str) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(doc[key]["lower"], float), np.asarray(doc[key]["upper"], float)


def _least_slack(doc: dict, H: np.ndarray, h: np.ndarray, v: np.ndarray, j: int) -> float:
    """min over u_0..u_{j-1} in U of the largest robust violation of x_t in {H x <= h},
    t = 1..j, from x_0 = v (eq. (8) built here from the YAML numbers; W by its corners)."""
    from scipy.optimize import linprog

    A, B, E = (np.asarray(doc[k], float) for k in ("A", "B", "E"))
    n, m = B.shape
    u_lo, u_up = _box(doc, "input")
    w_lo, w_up = _box(doc, "disturbance")
    corners = np.array(np.meshgrid(*zip(w_lo, w_up))).reshape(len(w_lo), -1).T
    rows, rhs = [], []
    Ap = [np.eye(n)]
    for _ in range(j):
        Ap.append(A @ Ap[-1])
    for t in range(1, j + 1):
        G = np.zeros((len(h), j * m))
        g = h - H @ Ap[t] @ v
        for i in range(t):
            M = H @ Ap[t - 1 - i]
            G[:, i * m:(i + 1) * m] = M @ B
            g = g - np.max(M @ E @ corners.T, axis=1)
        rows.append(np.hstack([G, -np.ones((len(h), 1))]))
        rhs.append(g)
    res = linprog(np.r_[np.zeros(j * m), 1.0], A_ub=np.vstack(rows), b_ub=np.concatenate(rhs),
                  bounds=[(lo, up) for lo, up in zip(np.tile(u_lo, j), np.tile(u_up, j))]
                  + [(None, None)], method="highs")
    assert res.status == 0, res.message
    return float(res.fun)


@pytest.mark.parametrize("name", ["paper", "six_state"])
def test_reference_is_invariant_and_alpha_exact_by_independent_lps(name):
    import yaml

    doc = yaml.safe_load((ROOT / "offline" / "configs" / f"{name}.yaml").read_text())
    ref = REF[name]
    H, h = _normalized(np.asarray(ref["H"], float), np.asarray(ref["h"], float))
    V = np.asarray(ref["V"], float)
    x_lo, x_up = _box(doc, "state")
    assert np.all(V >= x_lo - TOL) and np.all(V <= x_up + TOL)  # inside X
    alpha = ref["alpha"]
    assert alpha >= 1
    # j = 1 is robust control invariance (the certificate); j = alpha every vertex passes
    for j in sorted({1, alpha}):
        worst = max(_least_slack(doc, H, h, v, j) for v in V)
        assert worst <= TOL, (j, worst)
    worst = max(_least_slack(doc, H, h, v, alpha + 1) for v in V)
    assert worst > TOL, worst  # alpha is not larger
