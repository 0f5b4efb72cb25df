"""Unit tests of :class:`aps_offline.polytope.Polytope`.

Every expected value is computed independently of the code under test: box and simplex facts
in closed form, convex hulls and halfspace intersections straight from scipy.spatial, support
functions as maxima over known point sets, membership by plain numpy on the raw inequalities.

Most tests run at three scales (1e-3, 1, 1e3): the geometry is the same, only the units
change, so a scale-aware tolerance must give the same answers at every scale.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from aps_offline.polytope import Polytope
from scipy.spatial import ConvexHull

SCALES = [1e-3, 1.0, 1e3]


# ----- independent helpers ----------------------------------------------------------------
def box_vertices(lo, up) -> np.ndarray:
    """All 2^n corners of the box [lo, up]."""
    return np.array(list(itertools.product(*zip(lo, up))), dtype=float)


def simplex(n: int, s: float) -> Polytope:
    """{x >= 0, sum x <= s} as raw inequalities."""
    return Polytope(np.vstack([-np.eye(n), np.ones((1, n))]), np.r_[np.zeros(n), s])


def hull_polytope(points: np.ndarray) -> Polytope:
    """H-representation of conv(points) from scipy's ConvexHull (independent of the library)."""
    eq = ConvexHull(points).equations  # a @ x + b <= 0
    return Polytope(eq[:, :-1], -eq[:, -1])


def violation(H: np.ndarray, h: np.ndarray, X: np.ndarray) -> np.ndarray:
    """max_i (H_i x - h_i) / ||H_i|| for each row x of X (<= 0 inside)."""
    H = np.asarray(H, float)
    nrm = np.linalg.norm(H, axis=1)
    return np.max((np.atleast_2d(X) @ H.T - h) / nrm, axis=1)


def same_points(A: np.ndarray, B: np.ndarray, tol: float) -> bool:
    """True if the point sets A and B coincide (every point of each is within tol of the other)."""
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    if A.shape != B.shape:
        return False
    D = np.max(np.abs(A[:, None, :] - B[None, :, :]), axis=2)
    return bool(np.all(D.min(axis=1) <= tol) and np.all(D.min(axis=0) <= tol))


def random_points(rng: np.random.Generator, n: int, k: int, s: float) -> np.ndarray:
    """k points in general position in [-s, s]^n."""
    return rng.uniform(-s, s, size=(k, n))


def n_facets(points: np.ndarray) -> int:
    """Number of distinct facet planes of conv(points) (Qhull triangulates facets)."""
    eq = ConvexHull(points).equations
    eq = eq / np.max(np.abs(eq))
    planes: list[np.ndarray] = []
    for r in eq:
        if not any(np.max(np.abs(r - q)) < 1e-9 for q in planes):
            planes.append(r)
    return len(planes)


def hull_vertices(points: np.ndarray) -> np.ndarray:
    return points[ConvexHull(points).vertices]


# ----- normalization ----------------------------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
def test_normalized_has_unit_rows_and_same_set(s):
    rng = np.random.default_rng(1)
    lo, up = -s * np.array([1.0, 2.0, 0.5]), s * np.array([3.0, 1.0, 2.0])
    box = Polytope.from_box(lo, up)
    factors = rng.uniform(0.01, 100.0, size=box.n_constraints)
    # rows scaled by positive factors, plus a harmless all-zero row 0 @ x <= 1
    P = Polytope(np.vstack([box.H * factors[:, None], np.zeros((1, 3))]),
                 np.r_[box.h * factors, 1.0])
    N = P.normalized()
    assert N.n_constraints == box.n_constraints  # the 0 <= 1 row is dropped
    np.testing.assert_allclose(np.linalg.norm(N.H, axis=1), 1.0, rtol=1e-12)
    X = rng.uniform(-4 * s, 4 * s, size=(2000, 3))
    inside_raw = np.all(X @ P.H.T <= P.h, axis=1)
    inside_box = np.all((X >= lo) & (X <= up), axis=1)
    inside_norm = np.all(X @ N.H.T <= N.h, axis=1)
    np.testing.assert_array_equal(inside_raw, inside_box)
    np.testing.assert_array_equal(inside_norm, inside_box)
    # after normalization every offset is a distance: the box's half-widths
    np.testing.assert_allclose(np.sort(N.h), np.sort(np.r_[up, -lo]), rtol=1e-12)


def test_normalized_zero_row_with_negative_offset_is_empty():
    P = Polytope(np.vstack([np.eye(2), np.zeros((1, 2))]), np.array([1.0, 1.0, -1.0]))
    assert P.normalized().is_empty()
    assert P.is_empty()


# ----- redundancy removal -----------------------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
@pytest.mark.parametrize("n", [2, 3, 4])
def test_minimal_removes_random_redundant_rows_from_box(s, n):
    rng = np.random.default_rng(10 + n)
    lo, up = -s * rng.uniform(0.5, 2, n), s * rng.uniform(0.5, 2, n)
    box = Polytope.from_box(lo, up)
    V = box_vertices(lo, up)
    extra_H, extra_h = [], []
    for _ in range(25):  # random directions, offset = support of the box + positive slack
        a = rng.normal(size=n)
        extra_H.append(a)
        extra_h.append(np.max(V @ a) + s * rng.uniform(1e-3, 1.0) * np.linalg.norm(a))
    for i in rng.choice(2 * n, size=4, replace=False):  # positive multiples of facets
        c = rng.uniform(0.1, 10)
        extra_H.append(c * box.H[i])
        extra_h.append(c * box.h[i])
    H = np.vstack([box.H, extra_H])
    h = np.r_[box.h, extra_h]
    perm = rng.permutation(H.shape[0])
    P = Polytope(H[perm], h[perm])
    M = P.minimal()
    assert M.n_constraints == 2 * n
    # the kept rows are exactly the box's facets (unit normals +-e_i, offsets up / -lo)
    expected = np.hstack([np.vstack([np.eye(n), -np.eye(n)]), np.r_[up, -lo][:, None]])
    got = np.hstack([M.H, M.h[:, None]])
    assert same_points(got, expected, 1e-9 * max(s, 1.0))
    assert M.equals(box)


@pytest.mark.parametrize("s", SCALES)
def test_minimal_simplex_with_redundant_rows(s):
    rng = np.random.default_rng(3)
    n = 3
    S = simplex(n, s)
    extra = rng.normal(size=(15, n))
    V = np.vstack([np.zeros(n), s * np.eye(n)])
    offs = np.max(V @ extra.T, axis=0) + s * 0.05 * np.linalg.norm(extra, axis=1)
    P = Polytope(np.vstack([S.H, extra]), np.r_[S.h, offs])
    M = P.minimal()
    assert M.n_constraints == n + 1
    assert same_points(M.vertices(), V, 1e-6 * s)


@pytest.mark.parametrize(
    "s", [1e-3, 1.0, 1e3])
def test_minimal_keeps_a_thin_corner_cut(s):
    """Box [-s, s]^2 with its corner (s, s) cut by a facet tilted by 4e-4 rad from x1 <= s.

    The cut removes a triangle of legs 0.4e-3 s and s: a genuine facet at every scale (the
    corner violates it by 4e-4 s, far above any tolerance of rtol * s = 1e-7 s).
    """
    a = np.array([1.0, 4e-4])
    a /= np.linalg.norm(a)
    P = Polytope.from_box([-s, -s], [s, s]).intersect(Polytope(a[None, :], np.array([s])))
    corner = np.array([s, s])
    assert a @ corner - s > 1e-4 * s  # independent: the corner is cut off
    M = P.minimal()
    assert M.n_constraints == 5
    assert not M.contains_point(corner)
    assert M.equals(P)


@pytest.mark.parametrize("far", [[0.0, 1e-9], [1e-9, 1e-9]],
                         ids=["parallel", "oblique"])
def test_far_redundant_row_does_not_change_tolerance(far):
    """{-1 <= x1 <= 0.5, |x2| <= 1} plus a redundant row far away: 1e-9 x2 <= 1 (x2 <= 1e9,
    parallel to a facet) or 1e-9 (x1 + x2) <= 1 (oblique, x1 + x2 <= 1e9).

    Fourier-Motzkin produces such rows when it combines nearly parallel facets. The set is
    unchanged, so every answer must be the same as without the row: the tolerance follows
    the set's own magnitude (1), not the far row's offset (which made it 1e9 * rtol = 100).
    """
    base = Polytope.from_box([-1, -1], [0.5, 1])
    P = base.intersect(Polytope(np.array([far]), np.array([1.0])))
    assert P.tol() == pytest.approx(base.tol())
    assert not P.contains_point([0.9, 0.0])  # 0.4 outside x1 <= 0.5
    assert not P.contains(Polytope.from_box([-1, -1], [0.9, 1]))
    M = P.minimal()
    assert M.n_constraints == 4
    assert same_points(np.hstack([M.H, M.h[:, None]]),
                       np.hstack([base.H, base.h[:, None]]), 1e-9)


# ----- emptiness --------------------------------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
def test_emptiness(s):
    a = Polytope.from_box([0, 0], [s, s])
    assert not a.is_empty()
    # disjoint boxes: gap of 1e-3 s
    b = Polytope.from_box([1.001 * s, 0], [2 * s, s])
    assert a.intersect(b).is_empty()
    # touching boxes: the intersection is a segment, not empty but not full-dimensional
    c = Polytope.from_box([s, 0], [2 * s, s])
    touch = a.intersect(c)
    assert not touch.is_empty()
    assert not touch.is_full_dim()
    # a tiny but genuine box (width 1e-4 s) is full-dimensional
    tiny = Polytope.from_box([0, 0], [1e-4 * s, 1e-4 * s])
    assert not tiny.is_empty() and tiny.is_full_dim()
    # lower > upper by a relative 1e-4: empty
    assert Polytope.from_box([0, 0], [s, -1e-4 * s]).is_empty()


def test_full_space_is_not_empty_and_unbounded():
    R = Polytope.full_space(3)
    assert not R.is_empty()
    assert not R.is_bounded()
    assert R.chebyshev()[1] == np.inf


# ----- Chebyshev center ---------------------------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_chebyshev_of_cube(s, n):
    shift = s * np.arange(1, n + 1)
    c, r = Polytope.from_box(shift - s, shift + s).chebyshev()
    assert r == pytest.approx(s, rel=1e-7)
    np.testing.assert_allclose(c, shift, rtol=0, atol=1e-7 * s * n)


@pytest.mark.parametrize("s", SCALES)
@pytest.mark.parametrize("n", [2, 3, 4])
def test_chebyshev_of_simplex(s, n):
    # the inscribed ball of {x >= 0, sum x <= s}: r = s / (n + sqrt(n)), center r * 1
    r_true = s / (n + np.sqrt(n))
    c, r = simplex(n, s).chebyshev()
    assert r == pytest.approx(r_true, rel=1e-7)
    np.testing.assert_allclose(c, r_true * np.ones(n), rtol=0, atol=1e-7 * s)


def test_chebyshev_of_empty_and_flat():
    assert Polytope.from_box([0, 0], [1, -1]).chebyshev() == (None, -np.inf)
    flat = Polytope.from_box([0, 0], [1, 0])  # a segment in R^2
    c, r = flat.chebyshev()
    assert r == pytest.approx(0.0, abs=1e-9)
    assert flat.contains_point(c)


# ----- containment and equality -------------------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
def test_containment_of_boxes(s):
    inner = Polytope.from_box([-s, -s, -s], [s, s, s])
    outer = Polytope.from_box([-2 * s] * 3, [2 * s] * 3)
    assert outer.contains(inner)
    assert not inner.contains(outer)
    # relative perturbations: 1e-9 is round-off (contained both ways), 1e-4 is not
    blur = Polytope.from_box([-(1 + 1e-9) * s] * 3, [(1 + 1e-9) * s] * 3)
    assert inner.contains(blur) and blur.contains(inner) and inner.equals(blur)
    big = Polytope.from_box([-s] * 3, [s, s, (1 + 1e-4) * s])
    assert big.contains(inner)
    assert not inner.contains(big)
    assert not inner.equals(big)


@pytest.mark.parametrize("s", SCALES)
def test_equality_independent_of_representation(s):
    rng = np.random.default_rng(5)
    lo, up = -s * np.array([1.0, 2.0, 3.0]), s * np.array([2.0, 1.0, 0.5])
    box = Polytope.from_box(lo, up)
    perm = rng.permutation(6)
    f = rng.uniform(0.1, 10, 6)
    redundant = Polytope(np.vstack([box.H[perm] * f[:, None], [1.0, 1.0, 1.0]]),
                         np.r_[box.h[perm] * f, 100 * s])
    assert box.equals(redundant) and redundant.equals(box)
    # the hull of the corners, from scipy, is the same set
    assert box.equals(hull_polytope(box_vertices(lo, up)))
    # a box of the same size shifted by 1e-3 s is a different set
    moved = Polytope.from_box(lo + 1e-3 * s, up + 1e-3 * s)
    assert not box.equals(moved)


@pytest.mark.parametrize("s", SCALES)
def test_containment_of_lower_dimensional_sets(s):
    box = Polytope.from_box([-s, -s], [s, s])
    # segment {x2 = 0, -s/2 <= x1 <= s/2}: inside; {x2 = 0, 0 <= x1 <= 2 s}: pokes out
    seg_in = Polytope.from_box([-s / 2, 0], [s / 2, 0])
    seg_out = Polytope.from_box([0, 0], [2 * s, 0])
    assert box.contains(seg_in)
    assert not box.contains(seg_out)
    assert not seg_in.contains(box)


@pytest.mark.parametrize("which", ["halfplane", "strip"])
def test_box_does_not_contain_unbounded_set(which):
    box = Polytope.from_box([-1, -1], [1, 1])
    if which == "halfplane":
        Q = Polytope(np.array([[1.0, 0.0]]), np.array([1.0]))
    else:
        Q = Polytope(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([1.0, 1.0]))
    assert Q.contains(box)
    assert not box.contains(Q)


def test_empty_set_containment():
    box = Polytope.from_box([0, 0], [1, 1])
    empty = Polytope.from_box([0, 0], [1, -1])
    assert box.contains(empty)
    assert not empty.contains(box)
    assert empty.contains(Polytope.from_box([5, 5], [4, 6]))
    assert empty.equals(Polytope.from_box([5, 5], [4, 6]))


# ----- intersection, preimage, linear map ----------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
def test_intersection_of_boxes(s):
    a = Polytope.from_box(s * np.array([0.0, -1.0]), s * np.array([2.0, 1.0]))
    b = Polytope.from_box(s * np.array([1.0, 0.0]), s * np.array([3.0, 5.0]))
    ab = a.intersect(b)
    assert ab.equals(Polytope.from_box(s * np.array([1.0, 0.0]), s * np.array([2.0, 1.0])))
    assert same_points(ab.vertices(), box_vertices(s * np.array([1.0, 0.0]),
                                                   s * np.array([2.0, 1.0])), 1e-9 * s)
    with pytest.raises(ValueError):
        a.intersect(Polytope.from_box([0, 0, 0], [1, 1, 1]))


@pytest.mark.parametrize("s", SCALES)
def test_preimage_matches_pointwise_membership(s):
    rng = np.random.default_rng(7)
    lo, up = -s * np.ones(3), s * np.array([1.0, 2.0, 0.5])
    box = Polytope.from_box(lo, up)
    for M in (rng.normal(size=(3, 3)), rng.normal(size=(3, 2))):
        t = s * rng.normal(size=3) * 0.2
        pre = box.preimage(M, t)
        X = rng.uniform(-3 * s, 3 * s, size=(4000, M.shape[1]))
        Y = X @ M.T + t
        viol = np.max(np.hstack([Y - up, lo - Y]), axis=1)
        clear = np.abs(viol) > 1e-6 * s  # skip points on the boundary
        inside = viol <= 0
        got = np.array([pre.contains_point(x) for x in X])
        np.testing.assert_array_equal(got[clear], inside[clear])


@pytest.mark.parametrize("s", SCALES)
def test_linear_map_invertible(s):
    rng = np.random.default_rng(8)
    pts = random_points(rng, 3, 12, s)
    P = hull_polytope(pts)
    Vp = hull_vertices(pts)
    M = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    t = s * rng.normal(size=3)
    img = P.linear_map(M, t)
    expected = Vp @ M.T + t
    assert same_points(img.vertices(), expected, 1e-7 * s * np.abs(M).sum())
    assert img.equals(hull_polytope(expected))


@pytest.mark.parametrize("s", SCALES)
def test_linear_map_rank_deficient_square(s):
    # [[1, 1], [1, 1]] maps the box [-s, s] x [-2s, 2s] onto the segment y1 = y2 in [-3s, 3s]
    box = Polytope.from_box([-s, -2 * s], [s, 2 * s])
    M = np.array([[1.0, 1.0], [1.0, 1.0]])
    img = box.linear_map(M)
    V = box_vertices([-s, -2 * s], [s, 2 * s]) @ M.T
    rng = np.random.default_rng(9)
    for d in rng.normal(size=(20, 2)):
        assert img.support(d) == pytest.approx(np.max(V @ d), rel=1e-7, abs=1e-9 * s)
    assert img.contains_point([3 * s, 3 * s]) and img.contains_point([-3 * s, -3 * s])
    assert not img.contains_point([3 * s, 2.9 * s])
    assert not img.is_full_dim()


@pytest.mark.parametrize("s", SCALES)
@pytest.mark.parametrize("q", [1, 2])
def test_linear_map_projection(s, q):
    rng = np.random.default_rng(11 + q)
    pts = random_points(rng, 3, 15, s)
    P = hull_polytope(pts)
    M = rng.normal(size=(q, 3))
    img = P.linear_map(M)
    Y = pts @ M.T
    for d in rng.normal(size=(20, q)):
        assert img.support(d) == pytest.approx(np.max(Y @ d), rel=1e-7, abs=1e-9 * s)
    if q == 2:
        assert img.equals(hull_polytope(Y))
    else:
        assert same_points(img.vertices(), np.array([[Y.min()], [Y.max()]]), 1e-7 * s)


# ----- support function ---------------------------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
@pytest.mark.parametrize("n", [2, 3, 4])
def test_support_equals_max_over_vertices(s, n):
    rng = np.random.default_rng(20 + n)
    pts = random_points(rng, n, 4 * n + 4, s)
    P = hull_polytope(pts)
    for d in rng.normal(size=(30, n)):
        assert P.support(d) == pytest.approx(np.max(pts @ d), rel=1e-7, abs=1e-9 * s)


def test_support_of_empty_and_unbounded():
    assert Polytope.from_box([0, 0], [1, -1]).support(np.array([1.0, 0.0])) == -np.inf
    half = Polytope(np.array([[1.0, 0.0]]), np.array([1.0]))
    assert half.support(np.array([1.0, 0.0])) == pytest.approx(1.0)
    assert half.support(np.array([0.0, 1.0])) == np.inf


# ----- Pontryagin difference ----------------------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
def test_pontryagin_difference_of_boxes(s):
    lo, up = s * np.array([-2.0, -1.0, 0.0]), s * np.array([2.0, 3.0, 1.0])
    wl, wu = s * np.array([-0.5, 0.0, 0.1]), s * np.array([1.0, 0.5, 0.2])
    D = Polytope.from_box(lo, up).pontryagin_difference(Polytope.from_box(wl, wu))
    # [lo, up] ⊖ [wl, wu] = [lo - wl, up - wu]
    assert D.equals(Polytope.from_box(lo - wl, up - wu))
    # definition check: every vertex of D plus every vertex of W stays in P
    pts = (D.vertices()[:, None, :] + box_vertices(wl, wu)[None, :, :]).reshape(-1, 3)
    assert np.all(pts >= lo - 1e-9 * s) and np.all(pts <= up + 1e-9 * s)
    # W wider than P in one coordinate: the difference is empty
    wide = Polytope.from_box(s * np.array([-3.0, 0, 0]), s * np.array([3.0, 0.1, 0.1]))
    assert Polytope.from_box(lo, up).pontryagin_difference(wide).is_empty()


def test_support_rows_and_pontryagin_with_flat_set():
    # W = [0, 1] x {0}: a segment in R^2 (e.g. a disturbance channel fixed at 0)
    W = Polytope.from_box([0.0, 0.0], [1.0, 0.0])
    D = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0], [1.0, 1.0]])
    expected = np.max(D @ np.array([[0.0, 0.0], [1.0, 0.0]]).T, axis=1)
    np.testing.assert_allclose([W.support(d) for d in D], expected, atol=1e-12)
    np.testing.assert_allclose(W.support_rows(D), expected, atol=1e-12)
    P = Polytope.from_box([-2.0, -2.0], [2.0, 2.0])
    assert P.pontryagin_difference(W).equals(Polytope.from_box([-2.0, -2.0], [1.0, 2.0]))


# ----- vertices ----------------------------------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_vertices_of_box(s, n):
    rng = np.random.default_rng(30 + n)
    lo = -s * rng.uniform(0.5, 2, n)
    up = s * rng.uniform(0.5, 2, n)
    V = Polytope.from_box(lo, up).vertices()
    assert same_points(V, box_vertices(lo, up), 1e-9 * s)


@pytest.mark.parametrize("s", SCALES)
@pytest.mark.parametrize("n", [2, 3, 4])
def test_vertices_of_simplex(s, n):
    V = simplex(n, s).vertices()
    assert same_points(V, np.vstack([np.zeros(n), s * np.eye(n)]), 1e-9 * s)


def test_vertices_of_degenerate_vertex_merged():
    # a square pyramid: the apex lies on 4 facets (Qhull reports it several times)
    base = box_vertices([-1, -1], [1, 1])
    pts = np.vstack([np.hstack([base, np.zeros((4, 1))]), [[0, 0, 1]]])
    V = hull_polytope(pts).vertices()
    assert same_points(V, pts, 1e-9)


def test_vertices_raise_for_unbounded_and_flat():
    with pytest.raises(ValueError):
        Polytope(np.array([[1.0, 0.0]]), np.array([1.0])).vertices()
    with pytest.raises(ValueError):
        Polytope.from_box([0, 0], [1, 0]).vertices()


# ----- projection -------------------------------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
@pytest.mark.parametrize("n", [3, 4])
def test_eliminate_and_project_methods_agree(s, n):
    rng = np.random.default_rng(40 + n)
    pts = random_points(rng, n, 3 * n + 3, s)
    P = hull_polytope(pts)
    for k in range(n):
        keep = [i for i in range(n) if i != k]
        truth = hull_polytope(pts[:, keep])  # projection of the hull = hull of the projection
        fm1 = P.eliminate(k)
        fm = P.project(keep, method="fm")
        vx = P.project(keep, method="vertex")
        auto = P.project(keep)
        for Q in (fm1, fm, vx, auto):
            assert Q.dim == n - 1
            assert Q.equals(truth)
        # FM may keep a row that is redundant only within the tolerance; the hull-based
        # projection has exactly the facets of the hull of the projected points
        assert vx.n_constraints == n_facets(pts[:, keep])
        assert fm.n_constraints >= vx.n_constraints


@pytest.mark.parametrize("s", SCALES)
def test_project_several_coordinates_in_given_order(s):
    rng = np.random.default_rng(50)
    pts = random_points(rng, 4, 16, s)
    P = hull_polytope(pts)
    keep = [3, 1]
    truth = hull_polytope(pts[:, keep])
    for method in ("fm", "vertex", "auto"):
        Q = P.project(keep, method=method)
        assert Q.equals(truth), method
    # to one coordinate: the interval [min, max]
    for method in ("fm", "vertex", "auto"):
        Q = P.project([2], method=method)
        assert same_points(Q.vertices(), [[pts[:, 2].min()], [pts[:, 2].max()]], 1e-7 * s)


def test_project_flat_polytope_falls_back_to_fm():
    # a square in the plane x3 = 0 (flat in R^3): its projection onto (x1, x2) is the square
    flat = Polytope.from_box([-1, -2, 0], [1, 2, 0])
    Q = flat.project([0, 1], method="vertex")
    assert Q.equals(Polytope.from_box([-1, -2], [1, 2]))


# ----- 1-D polytopes ----------------------------------------------------------------------
@pytest.mark.parametrize("s", SCALES)
def test_one_dimensional_polytopes(s):
    # 2 x <= 6 s, -x <= s, x <= 5 s (redundant), 0.5 x <= 10 s (redundant): [-s, 3 s]
    P = Polytope(np.array([[2.0], [-1.0], [1.0], [0.5]]), s * np.array([6.0, 1.0, 5.0, 10.0]))
    M = P.minimal()
    assert M.n_constraints == 2
    assert same_points(P.vertices(), [[-s], [3 * s]], 1e-9 * s)
    c, r = P.chebyshev()
    assert c[0] == pytest.approx(s, rel=1e-7) and r == pytest.approx(2 * s, rel=1e-7)
    assert P.support(np.array([1.0])) == pytest.approx(3 * s)
    assert P.support(np.array([-1.0])) == pytest.approx(s)
    inner = Polytope.from_box([-s / 2], [s])
    assert P.contains(inner) and not inner.contains(P)
    assert P.equals(Polytope.from_box([-s], [3 * s]))
    img = P.linear_map(np.array([[-2.0]]), np.array([s]))  # [-5 s, 3 s]
    assert img.equals(Polytope.from_box([-5 * s], [3 * s]))
    D = P.pontryagin_difference(Polytope.from_box([-s / 2], [s / 2]))
    assert D.equals(Polytope.from_box([-s / 2], [2.5 * s]))
    assert Polytope.from_box([s], [-s]).is_empty()


@pytest.mark.parametrize("s", SCALES)
def test_projection_to_one_dimension(s):
    # triangle with vertices (0, 0), (2s, s), (-s, 3s): projections [-s, 2s] and [0, 3s]
    tri = hull_polytope(s * np.array([[0.0, 0.0], [2.0, 1.0], [-1.0, 3.0]]))
    for k, (a, b) in ((1, (-s, 2 * s)), (0, (0.0, 3 * s))):
        Q = tri.eliminate(k)
        assert Q.equals(Polytope.from_box([a], [b]))
        for method in ("fm", "vertex"):
            R = tri.project([1 - k], method=method)
            assert same_points(R.vertices(), [[a], [b]], 1e-9 * s)


# ----- empty polytopes --------------------------------------------------------------------
def test_operations_on_empty_polytopes():
    a = Polytope.from_box([0, 0, 0], [1, 1, 1])
    E = a.intersect(Polytope.from_box([2, 0, 0], [3, 1, 1]))
    assert E.is_empty()
    assert not E.is_full_dim()
    assert E.vertices().shape == (0, 3)
    assert E.support(np.array([1.0, 0.0, 0.0])) == -np.inf
    assert E.chebyshev() == (None, -np.inf)
    assert E.minimal().is_empty()
    for k in range(3):  # Fourier-Motzkin is exact: the shadow of nothing is nothing
        assert E.eliminate(k).is_empty()
    for method in ("fm", "vertex", "auto"):
        assert E.project([0, 2], method=method).is_empty()
    assert E.linear_map(np.array([[1.0, 2.0, 3.0]])).is_empty()
    assert E.linear_map(np.diag([1.0, 2.0, 3.0])).is_empty()
    assert E.preimage(np.eye(3)).is_empty()
    assert E.pontryagin_difference(Polytope.from_box([0, 0, 0], [0.1, 0.1, 0.1])).is_empty()
    assert E.is_bounded()
