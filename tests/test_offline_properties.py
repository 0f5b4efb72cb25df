"""Property tests (hypothesis) of the offline set computations on small random systems and
random polytopes.

Systems: n = 2..3 states, m = 1..2 inputs, p = 1..2 disturbances, A rescaled to a spectral
radius in [0.5, 1.1], B and E random, box constraints with 0 in U and a small box W. Whenever
the Pre-set iteration converges within a small budget, the invariance certificate must pass
and the two safe-time methods (vertex LPs and projection) must give the same table and α.

Polytopes: P and Q are convex hulls of random points (H-form from scipy's ConvexHull), so
"Q ⊆ P" is decided independently by checking Q's generating points against P's inequalities.

Examples are derandomized (fixed by hypothesis from the test source) so the suite is
reproducible; set APS_HYPOTHESIS_RANDOM=1 to explore fresh examples.

``test_converged_set_is_certified`` and ``test_regression_*`` were written against a bug
(max_rci reporting convergence for a set that fails the certificate: near-duplicate rows,
far-away rows setting the tolerance, an unbounded lift in pre_set); they guard its fix.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pytest
from aps_offline.invariant import certify_invariance, max_rci
from aps_offline.polytope import Polytope
from aps_offline.safe_time import feasible_set, safe_time
from aps_offline.system import System
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

DERANDOMIZE = os.environ.get("APS_HYPOTHESIS_RANDOM", "") != "1"
SETTINGS = settings(max_examples=25, deadline=None, derandomize=DERANDOMIZE,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
# Shrinking re-runs the Pre-set iteration hundreds of times: report the failing example as is.
NO_SHRINK = settings(SETTINGS, phases=[Phase.explicit, Phase.reuse, Phase.generate])


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Floats in [lo, hi] on a 1e-3 grid: no subnormal or 1e-200 entries, which no model
    has and which only test HiGHS's handling of tiny coefficients."""
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False).map(lambda x: round(x, 3))


# ----- random systems -------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """A random system and its boxes U = [u_lo, u_up], W = [w_lo, w_up] (for the LPs here)."""

    system: System
    u_lo: np.ndarray
    u_up: np.ndarray
    w_lo: np.ndarray
    w_up: np.ndarray


@st.composite
def systems(draw) -> Case:
    n = draw(st.integers(2, 3))
    m = draw(st.integers(1, 2))
    p = draw(st.integers(1, 2))
    A0 = draw(arrays(float, (n, n), elements=_floats(-1, 1)))
    rho0 = float(np.max(np.abs(np.linalg.eigvals(A0))))
    assume(rho0 > 1e-2)
    A = A0 * draw(_floats(0.5, 1.1)) / rho0
    B = draw(arrays(float, (n, m), elements=_floats(-2, 2)))
    assume(np.linalg.norm(B) > 0.1)
    E = draw(arrays(float, (n, p), elements=_floats(-1, 1)))
    xb = draw(arrays(float, n, elements=_floats(0.5, 5)))
    u_lo = -draw(arrays(float, m, elements=_floats(0.1, 2)))
    u_up = draw(arrays(float, m, elements=_floats(0.1, 2)))
    w_lo = -draw(arrays(float, p, elements=_floats(0.01, 0.3)))
    w_up = draw(arrays(float, p, elements=_floats(0.01, 0.3)))
    system = System("random", 1.0, A, B, E, np.eye(n)[:1], Polytope.from_box(-xb, xb),
                    Polytope.from_box(u_lo, u_up), Polytope.from_box(w_lo, w_up))
    return Case(system, u_lo, u_up, w_lo, w_up)


def _table(st_result) -> list[tuple[int, bool, bool]]:
    return [(r.j, r.empty, r.equals_C) for r in st_result.table]


def _converged(system: System):
    # Budgets by iterations and facets (deterministic); the time budget is only a safety net
    # so that a loaded machine does not change which examples count as converged.
    res = max_rci(system, max_iter=30, time_budget_s=30, max_facets=150)
    assume(res.converged)
    assert system.X.contains(res.set)
    return res.set


def _vertices(H: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Vertices of {H x <= h} (unit rows, bounded): Qhull around a Chebyshev center."""
    n = H.shape[1]
    res = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.hstack([H, np.ones((len(h), 1))]), b_ub=h,
                  bounds=[(None, None)] * n + [(0, None)], method="highs")
    assert res.status == 0
    V = HalfspaceIntersection(np.hstack([H, -h[:, None]]), res.x[:n]).intersections
    out: list[np.ndarray] = []
    for v in V:
        if not any(np.max(np.abs(v - w)) < 1e-9 * max(1.0, np.max(np.abs(h))) for w in out):
            out.append(v)
    return np.array(out)


def _open_loop_slack(case: Case, H: np.ndarray, h: np.ndarray, j: int,
                     x0: np.ndarray | None = None) -> float:
    """Least s with û in U^j keeping x_1..x_j in {H x <= h + s} for every ŵ in W^j.

    ``x0=None``: x0 is a variable in {H x <= h + s} as well (s > 0 iff X_j is empty).
    The worst disturbance of a row g over the box W is sum(max(g * w_lo, g * w_up)).
    """
    sy = case.system
    n, m = sy.n, sy.m
    k = len(h)
    nx = n if x0 is None else 0
    rows, rhs = [], []
    for t in range(1, j + 1):
        Gu = np.zeros((k, j * m))
        worst = np.zeros(k)
        for i in range(t):
            M = np.linalg.matrix_power(sy.A, t - 1 - i)
            Gu[:, i * m:(i + 1) * m] = H @ M @ sy.B
            HME = H @ M @ sy.E
            worst += np.sum(np.maximum(HME * case.w_lo, HME * case.w_up), axis=1)
        F = H @ np.linalg.matrix_power(sy.A, t)
        if x0 is None:
            rows.append(np.hstack([F, Gu, -np.ones((k, 1))]))
            rhs.append(h - worst)
        else:
            rows.append(np.hstack([Gu, -np.ones((k, 1))]))
            rhs.append(h - worst - F @ x0)
    if x0 is None:
        rows.append(np.hstack([H, np.zeros((k, j * m)), -np.ones((k, 1))]))
        rhs.append(h)
    bounds = ([(None, None)] * nx + list(zip(np.tile(case.u_lo, j), np.tile(case.u_up, j)))
              + [(None, None)])
    res = linprog(np.r_[np.zeros(nx + j * m), 1.0], A_ub=np.vstack(rows),
                  b_ub=np.concatenate(rhs), bounds=bounds, method="highs")
    assert res.status == 0, res.message
    return float(res.x[-1])


def _reference_table(case: Case, C: Polytope, j_max: int) -> list[tuple[int, bool, bool]]:
    """(j, X_j empty, X_j = C) computed here; ``assume``s away values near the tolerance.

    The documented tolerance is 10 * rtol * scale(C), scale = max |h_i| of the unit rows.
    A decisive value (the emptiness margin, the worst vertex slack) within a factor 10 below
    or 30 above it is a borderline case on which two methods measuring in different units
    (slack of x_t rows versus distance to X_j's facets) may legitimately differ: skipped.
    """
    nrm = np.linalg.norm(C.H, axis=1)
    H, h = C.H / nrm[:, None], C.h / nrm
    tol = 10 * 1e-7 * np.max(np.abs(h))
    V = _vertices(H, h)

    def clear(x: float) -> bool:
        return not (tol / 10 < x < 30 * tol)

    table = []
    for j in range(1, j_max + 1):
        margin = _open_loop_slack(case, H, h, j)
        assume(clear(margin))
        empty = bool(margin > tol)
        if empty:
            table.append((j, True, False))
            break
        worst = max(_open_loop_slack(case, H, h, j, v) for v in V)
        assume(clear(worst))
        table.append((j, False, bool(worst <= tol)))
    return table


@NO_SHRINK
@given(systems())
def test_converged_set_is_certified(case):
    C = _converged(case.system)
    cert = certify_invariance(case.system, C)
    assert cert.passed, cert


@NO_SHRINK
@given(systems())
def test_alpha_methods_agree(case):
    system = case.system
    C = _converged(system)
    j_max = 4 if system.m == 1 else 3  # the projection method lifts to n + j*m dimensions
    ref = _reference_table(case, C, j_max)
    # The reference is the whole table (up to the first empty X_j): ask both methods for it,
    # since by default safe_time stops at the first j whose X_j differs from C (alpha is known).
    a = safe_time(system, C, "vertex", j_max=j_max, full_table=True)
    b = safe_time(system, C, "projection", j_max=j_max, full_table=True)
    assert _table(a) == ref
    assert _table(b) == ref
    assert a.alpha == b.alpha


def _box_system(A, B, E, xb, u_lo, u_up, w_lo, w_up) -> System:
    A, B, E = (np.array(M, dtype=float) for M in (A, B, E))
    return System("regression", 1.0, A, B, E, np.eye(A.shape[0])[:1],
                  Polytope.from_box(-np.asarray(xb), xb), Polytope.from_box(u_lo, u_up),
                  Polytope.from_box(w_lo, w_up))


REGRESSIONS = {
    # numpy default_rng(0), 24th random system: violation 6.7e-6 against a tolerance of
    # 2.5e-6 (a tighter near-duplicate row of Pre is merged into a looser row of Omega_k)
    "near_duplicate_rows": _box_system(
        [[-1.367575782865924, -2.051765208317153, -0.3337828596414803],
         [0.33655641359235866, 1.5334692639324952, 0.33772906865283997],
         [0.9637616041336188, -1.4657941186767829, -0.02694183796884109]],
        [[0.8622461846199109], [0.11606067343101731], [0.804078958119873]],
        [[-0.504199247777134], [0.35795490621315673], [0.4148664012544231]],
        [4.22867172037396, 1.0904421221875205, 2.4984278869394307],
        [-0.9990875456382807], [0.5114037712859665],
        [-0.11321280366001424], [0.11321280366001424]),
    # x1 barely affects the successor (A[0, 0] = 1e-4): pre_set's lifted (x, u) polytope is
    # ~1e4 long (x is not bounded by S there), the projection loses facets and a set with
    # violation 0.026 is "converged"
    "elongated_lift": _box_system(
        [[1e-4, 0.0], [-9.0, 1.0]], [[-1.8, 0.0], [1.5, 1.4]], [[0.8], [0.0]],
        [1.5, 3.0], [-1.0, -1.0], [1.1, 0.7], [-0.2], [0.15]),
}


@pytest.mark.parametrize("name", sorted(REGRESSIONS))
def test_regression_converged_set_is_certified(name):
    system = REGRESSIONS[name]
    # Both converge within 20 iterations (well under a second of CPU): an answer that
    # does not is a regression too, not a reason to skip the certificate.
    res = max_rci(system, max_iter=60, time_budget_s=300)
    assert res.converged, (res.status, res.reason, res.facets)
    cert = certify_invariance(system, res.set)
    assert cert.passed, cert


# Found by test_alpha_methods_agree: A[0, 0] is small, FM combines two nearly parallel rows of
# C into a row of norm 2e-9 whose normalized offset is 6e8; scale() then makes every tolerance
# of that polytope ~60 and minimal() keeps 3 of 22 rows, so the projection X_1 is unbounded.
FAR_ROW_CASE = Case(
    System("regression", 1.0,
           np.array([[-0.00443779, 0.0, 0.0], [0.83726374, 0.42602819, -0.03402308],
                     [0.0, -0.90087211, 0.41567334]]),
           np.array([[0.0], [-1.664], [-0.022]]),
           np.array([[0.073, 0.286], [0.0, -1.0], [0.111, -0.5]]), np.eye(3)[:1],
           Polytope.from_box([-1, -1.799, -1.075], [1, 1.799, 1.075]),
           Polytope.from_box([-0.572], [1.294]),
           Polytope.from_box([-0.3, -0.153], [0.191, 0.079])),
    np.array([-0.572]), np.array([1.294]), np.array([-0.3, -0.153]), np.array([0.191, 0.079]))


def test_regression_projection_stays_inside_C():
    system = FAR_ROW_CASE.system
    res = max_rci(system, max_iter=30, time_budget_s=10)
    assert res.converged
    C = res.set
    nrm = np.linalg.norm(C.H, axis=1)
    H, h = C.H / nrm[:, None], C.h / nrm
    tol = 10 * 1e-7 * np.max(np.abs(h))
    X1 = feasible_set(system, C, 1)  # X_1 ⊆ C by construction (x0 in C is a constraint)
    assert all(X1.support(Hi) <= hi + tol for Hi, hi in zip(H, h))
    # and the two methods agree on j = 1 (the vertex method's LPs are right here)
    worst = max(_open_loop_slack(FAR_ROW_CASE, H, h, 1, v) for v in _vertices(H, h))
    a = safe_time(system, C, "vertex", j_max=1)
    b = safe_time(system, C, "projection", j_max=1)
    assert a.table[0].equals_C == b.table[0].equals_C == bool(worst <= tol)


# ----- random polytopes -----------------------------------------------------------------
@st.composite
def point_clouds(draw, n: int, scale: float, shift: np.ndarray | None = None,
                 shrink: float = 1.0) -> np.ndarray:
    k = draw(st.integers(n + 2, 3 * n + 2))
    pts = draw(arrays(float, (k, n), elements=_floats(-1, 1), unique=True))
    c = np.zeros(n) if shift is None else shift
    return scale * (c + shrink * pts)


def _hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(H, h, vertices) of conv(points), from scipy; rejects flat clouds."""
    try:
        hull = ConvexHull(points)
    except QhullError:
        assume(False)
    assume(hull.volume > 1e-3 * np.ptp(points) ** points.shape[1])
    eq = hull.equations
    return eq[:, :-1], -eq[:, -1], points[hull.vertices]


@st.composite
def polytope_pairs(draw):
    n = draw(st.integers(2, 3))
    s = draw(st.sampled_from([1e-3, 1.0, 1e3]))
    P_pts = draw(point_clouds(n, s))
    shift = draw(arrays(float, n, elements=_floats(-0.5, 0.5)))
    shrink = draw(_floats(0.1, 1.2))
    Q_pts = draw(point_clouds(n, s, shift, shrink))
    return s, P_pts, Q_pts


@SETTINGS
@given(polytope_pairs(), st.integers(0, 2**32 - 1))
def test_containment_agrees_with_generating_points(pair, seed):
    s, P_pts, Q_pts = pair
    HP, hP, _ = _hull(P_pts)
    HQ, hQ, VQ = _hull(Q_pts)
    P, Q = Polytope(HP, hP), Polytope(HQ, hQ)
    margin = float(np.max(VQ @ HP.T - hP))  # > 0: some vertex of Q is outside P
    assume(abs(margin) > 1e-6 * s)  # skip the ambiguous near-boundary cases
    inside = P.contains(Q)
    assert inside == (margin < 0), margin
    rng = np.random.default_rng(seed)
    samples = rng.dirichlet(np.ones(len(VQ)), size=500) @ VQ  # points of Q
    if inside:
        assert np.all(samples @ HP.T <= hP + 1e-9 * s)
    else:
        # contains() said no: the library must also place a point of Q outside P (the
        # vertex of Q farthest outside, by the independent margin above)
        worst = VQ[np.argmax(np.max(VQ @ HP.T - hP, axis=1))]
        assert not P.contains_point(worst) and P.violation(worst) > 0
    assert Q.contains(Q) and P.contains(P)
    # equality: P versus a redundant, permuted description of P, and versus Q
    perm = rng.permutation(len(hP))
    f = rng.uniform(0.1, 10, size=len(hP))
    P2 = Polytope(np.vstack([HP[perm] * f[:, None], HP[:2]]),
                  np.r_[hP[perm] * f, hP[:2] + 0.5 * s])
    assert P.equals(P2) and P2.equals(P)
    assert P.equals(Q) == (inside and Q.contains(P))
    assert not P.equals(Q)  # generic random clouds never give the same hull


@SETTINGS
@given(st.integers(2, 4).flatmap(lambda n: point_clouds(n, 1.0)),
       st.sampled_from([1e-3, 1.0, 1e3]))
def test_minimal_and_projection_agree_with_hull(pts, s):
    pts = s * pts
    H, h, _ = _hull(pts)
    n = pts.shape[1]
    P = Polytope(H, h)
    M = P.minimal()
    assert M.equals(P)
    assert M.n_constraints <= len(h)
    # support function against the generating points, in random directions
    rng = np.random.default_rng(0)
    for d in rng.normal(size=(5, n)):
        assert P.support(d) == pytest.approx(np.max(pts @ d), rel=1e-7, abs=1e-9 * s)
    if n >= 3:
        keep = list(range(n - 1))
        proj_pts = pts[:, keep]
        Hq, hq, _ = _hull(proj_pts)
        truth = Polytope(Hq, hq)
        for method in ("fm", "vertex"):
            assert P.project(keep, method=method).equals(truth), method
        assert P.eliminate(n - 1).equals(truth)
