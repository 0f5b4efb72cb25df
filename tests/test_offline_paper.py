"""The paper's computations on ``offline/configs/paper.yaml``, checked independently.

Facts from the paper (Ghosh, Saxena, Kumar, "Self-Triggered Control in Artificial Pancreas"):
the maximal robust control invariant set C∞ exists, its safe time is α = 3 and X_4 = ∅.
Everything else is cross-checked against computations written here from the YAML numbers
(read with PyYAML, not through ``aps_offline.system``) and scipy's ``linprog`` / Qhull,
not through ``aps_offline.lp`` or the polytope module:

- C∞ ⊆ X and C∞ is robust control invariant: sampled states (rejection sampling in the
  state box) and the vertices each admit an input, found by an LP, that keeps the successor
  in C∞ for every disturbance in W;
- C∞ is maximal: sampled states of X clearly outside C∞ admit no such input;
- α = 3 and X_4 = ∅ by LPs over open-loop sequences, and τ(x) with its input sequence,
  simulated under all 2^τ vertex disturbance sequences and random ones, stays in C∞.
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from aps_offline.invariant import certify_invariance, max_rci
from aps_offline.safe_time import feasible_set_empty, safe_time, tau
from aps_offline.system import load_system
from conftest import CONFIGS
from conftest import PAPER_PATH as PAPER
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection

PRINTED = CONFIGS / "paper_as_printed.yaml"
ALPHA_PAPER = 3  # the paper's safe time
TOL = 1e-6  # relative to the state box half-width (30 mg/dL): 3e-5 mg/dL


# ----- the model straight from the YAML file ---------------------------------------------
class Raw:
    """The numbers of a system file, read with PyYAML only."""

    def __init__(self, path: Path) -> None:
        doc = yaml.safe_load(path.read_text())
        self.A = np.array(doc["A"], dtype=float)
        self.B = np.array(doc["B"], dtype=float)
        self.E = np.array(doc["E"], dtype=float)
        self.x_lo = np.array(doc["state"]["lower"], dtype=float)
        self.x_up = np.array(doc["state"]["upper"], dtype=float)
        self.u_lo = np.array(doc["input"]["lower"], dtype=float)
        self.u_up = np.array(doc["input"]["upper"], dtype=float)
        w_lo = np.array(doc["disturbance"]["lower"], dtype=float)
        w_up = np.array(doc["disturbance"]["upper"], dtype=float)
        self.W_vertices = np.array(list(itertools.product(*zip(w_lo, w_up))))
        self.n, self.m = self.B.shape
        self.scale = float(np.max(np.abs(np.r_[self.x_lo, self.x_up])))


@pytest.fixture(scope="module")
def raw() -> Raw:
    return Raw(PAPER)


@pytest.fixture(scope="module")
def system():
    return load_system(PAPER)


@pytest.fixture(scope="module")
def rci(system):
    return max_rci(system)


@pytest.fixture(scope="module")
def C(rci):
    assert rci.converged, rci.reason
    return rci.set


@pytest.fixture(scope="module")
def Cn(C):
    """(H, h) of C∞ with unit rows, computed here."""
    nrm = np.linalg.norm(C.H, axis=1)
    return C.H / nrm[:, None], C.h / nrm


@pytest.fixture(scope="module")
def C_vertices(Cn) -> np.ndarray:
    """Vertices of C∞ from Qhull, with an interior point from a Chebyshev LP solved here."""
    H, h = Cn
    n = H.shape[1]
    res = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.hstack([H, np.ones((len(h), 1))]), b_ub=h,
                  bounds=[(None, None)] * n + [(0, None)], method="highs")
    assert res.status == 0 and res.x[-1] > 1.0  # C∞ is full-dimensional, not a sliver
    V = HalfspaceIntersection(np.hstack([H, -h[:, None]]), res.x[:n]).intersections
    keep = []
    for v in V:  # merge the repeated vertices Qhull reports at degenerate corners
        if not any(np.max(np.abs(v - w)) < 1e-7 for w in keep):
            keep.append(v)
    return np.array(keep)


def sample_in(H: np.ndarray, h: np.ndarray, lo: np.ndarray, up: np.ndarray, k: int,
              rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
    """k points of {H x <= h - margin} by rejection sampling in the box [lo, up]."""
    out = np.zeros((0, lo.size))
    while out.shape[0] < k:
        X = rng.uniform(lo, up, size=(20 * k, lo.size))
        out = np.vstack([out, X[np.all(X @ H.T <= h - margin, axis=1)]])
    return out[:k]


def one_step_slack(raw: Raw, H: np.ndarray, h: np.ndarray, x: np.ndarray) -> float:
    """min over u in U of max_i [H_i (A x + B u) + max_w H_i E w - h_i] (scipy LP)."""
    worst = np.max(H @ raw.E @ raw.W_vertices.T, axis=1)
    m = raw.m
    A_ub = np.hstack([H @ raw.B, -np.ones((len(h), 1))])
    b_ub = h - worst - H @ raw.A @ x
    res = linprog(np.r_[np.zeros(m), 1.0], A_ub=A_ub, b_ub=b_ub,
                  bounds=list(zip(raw.u_lo, raw.u_up)) + [(None, None)], method="highs")
    assert res.status == 0, res.message
    return float(res.x[-1])


def open_loop_slack(raw: Raw, H: np.ndarray, h: np.ndarray, j: int,
                    x0: np.ndarray | None = None) -> float:
    """Least s such that some û in U^j keeps x_1..x_j in {H x <= h + s} for all ŵ in W^j.

    With ``x0=None`` the initial state is a variable constrained to {H x <= h + s} too, so
    the value is > 0 exactly when X_j is empty. Built from scratch with explicit powers of A.
    """
    n, m = raw.n, raw.m
    k = len(h)
    Apow = [np.linalg.matrix_power(raw.A, i) for i in range(j + 1)]
    nx = n if x0 is None else 0
    rows, rhs = [], []
    for t in range(1, j + 1):
        # x_t = A^t x0 + sum_{i<t} A^(t-1-i) (B u_i + E w_i)
        Gu = np.zeros((k, j * m))
        worst = np.zeros(k)
        for i in range(t):
            M = Apow[t - 1 - i]
            Gu[:, i * m:(i + 1) * m] = H @ M @ raw.B
            worst += np.max(H @ M @ raw.E @ raw.W_vertices.T, axis=1)
        Fx = H @ Apow[t]
        if x0 is None:
            rows.append(np.hstack([Fx, Gu, -np.ones((k, 1))]))
            rhs.append(h - worst)
        else:
            rows.append(np.hstack([Gu, -np.ones((k, 1))]))
            rhs.append(h - worst - Fx @ x0)
    if x0 is None:
        rows.append(np.hstack([H, np.zeros((k, j * m)), -np.ones((k, 1))]))
        rhs.append(h)
    bounds = [(None, None)] * nx + list(zip(np.tile(raw.u_lo, j), np.tile(raw.u_up, j)))
    res = linprog(np.r_[np.zeros(nx + j * m), 1.0], A_ub=np.vstack(rows), b_ub=np.concatenate(rhs),
                  bounds=bounds + [(None, None)], method="highs")
    assert res.status == 0, res.message
    return float(res.x[-1])


# ----- the model ------------------------------------------------------------------------
def test_config_is_the_cited_model(raw, system):
    # van Heusden et al.'s control-relevant model: poles 0.98, 0.965, 0.965
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(raw.A))), [0.965, 0.965, 0.98],
                               atol=1e-4)
    np.testing.assert_array_equal(system.A, raw.A)
    np.testing.assert_array_equal(system.B, raw.B)
    np.testing.assert_array_equal(system.E, raw.E)
    # the matrix as printed in the paper is unstable (eigenvalue near 1.955)
    printed = Raw(PRINTED)
    assert np.max(np.abs(np.linalg.eigvals(printed.A))) == pytest.approx(1.955, abs=1e-3)


# ----- C∞ -------------------------------------------------------------------------------
def test_max_rci_converges(rci, raw):
    assert rci.status == "converged", rci.reason
    assert rci.converged
    assert rci.facets[0] == 2 * raw.n  # Omega_0 = X, a box
    assert len(rci.facets) == rci.iterations + 1
    assert rci.set.n_constraints in rci.facets[1:]  # C∞ is one of the iterates
    assert rci.set.is_full_dim() and rci.set.is_bounded()


def test_invariant_set_inside_state_box(raw, system, C, C_vertices):
    assert np.all(C_vertices >= raw.x_lo - TOL * raw.scale)
    assert np.all(C_vertices <= raw.x_up + TOL * raw.scale)
    assert system.X.contains(C)
    # C∞ is strictly smaller than X: some corner of the box is not in it
    corners = np.array(list(itertools.product(*zip(raw.x_lo, raw.x_up))))
    assert not all(C.contains_point(c) for c in corners)


def test_library_vertices_match_qhull(C, C_vertices):
    V = C.vertices()
    assert V.shape == C_vertices.shape
    D = np.max(np.abs(V[:, None, :] - C_vertices[None, :, :]), axis=2)
    assert np.all(D.min(axis=1) < 1e-6) and np.all(D.min(axis=0) < 1e-6)


def test_certificate_passes(system, C):
    cert = certify_invariance(system, C)
    assert cert.passed, cert
    assert cert.max_violation <= cert.tol


def test_invariance_by_sampling(raw, Cn, C_vertices):
    """Every sampled state of C∞ (and every vertex) has u in U with A x + B u + E W ⊆ C∞."""
    H, h = Cn
    rng = np.random.default_rng(2024)
    X = np.vstack([sample_in(H, h, raw.x_lo, raw.x_up, 300, rng), C_vertices])
    slacks = np.array([one_step_slack(raw, H, h, x) for x in X])
    assert np.max(slacks) <= TOL * raw.scale, f"worst state {X[np.argmax(slacks)]}"


def test_maximality_by_sampling(raw, Cn):
    """States of X at distance >= 0.5 mg/dL from C∞ have no input keeping them in C∞.

    If such a state had one, C∞ together with it would be a larger robust control invariant
    set, contradicting maximality.
    """
    H, h = Cn
    rng = np.random.default_rng(7)
    X = rng.uniform(raw.x_lo, raw.x_up, size=(4000, raw.n))
    X = X[np.max(X @ H.T - h, axis=1) >= 0.5][:300]
    assert X.shape[0] == 300
    slacks = np.array([one_step_slack(raw, H, h, x) for x in X])
    assert np.min(slacks) > TOL * raw.scale


# ----- safe time --------------------------------------------------------------------------
def test_alpha_is_3_with_vertex_method(system, C):
    st = safe_time(system, C, "vertex")
    assert st.alpha == ALPHA_PAPER
    assert [r.equals_C for r in st.table] == [True] * ALPHA_PAPER + [False]
    assert [r.empty for r in st.table] == [False] * ALPHA_PAPER + [True]


def test_X4_empty(system, C):
    for j in range(1, ALPHA_PAPER + 1):
        assert not feasible_set_empty(system, C, j)[0], j
    assert feasible_set_empty(system, C, ALPHA_PAPER + 1)[0]


def test_alpha_and_X4_independently(raw, Cn, C_vertices):
    H, h = Cn
    tol = TOL * raw.scale
    # every vertex of C∞ has a robust 3-step open-loop sequence: X_3 ⊇ conv(vertices) = C∞
    worst3 = max(open_loop_slack(raw, H, h, ALPHA_PAPER, v) for v in C_vertices)
    assert worst3 <= tol
    # X_4 is empty: even the best initial state in C∞ violates C∞ by a clear margin
    assert open_loop_slack(raw, H, h, ALPHA_PAPER + 1) > 1.0
    assert open_loop_slack(raw, H, h, ALPHA_PAPER) <= tol


def test_alpha_methods_agree(system, C):
    a = safe_time(system, C, "vertex")
    b = safe_time(system, C, "projection")
    assert a.alpha == b.alpha == ALPHA_PAPER
    assert [(r.j, r.empty, r.equals_C) for r in a.table] == \
        [(r.j, r.empty, r.equals_C) for r in b.table]


def _simulate(raw: Raw, x0: np.ndarray, U: np.ndarray, W: np.ndarray) -> np.ndarray:
    """States x_1..x_T of the open-loop run with inputs U (T, m) and disturbances W (T, p)."""
    xs, x = [], x0
    for u, w in zip(U, W):
        x = raw.A @ x + raw.B @ u + raw.E @ w
        xs.append(x)
    return np.array(xs)


def test_tau_sequences_keep_the_state_in_C(raw, system, C, Cn, C_vertices):
    H, h = Cn
    tol = 10 * TOL * raw.scale
    rng = np.random.default_rng(11)
    X = np.vstack([sample_in(H, h, raw.x_lo, raw.x_up, 12, rng), C_vertices[:4]])
    w_lo, w_up = raw.W_vertices.min(axis=0), raw.W_vertices.max(axis=0)
    for x0 in X:
        t, U = tau(system, C, x0, j_max=6)
        assert t >= ALPHA_PAPER  # X_α = C∞
        assert t == ALPHA_PAPER  # X_4 = ∅
        assert U.shape == (t, raw.m)
        assert np.all(U >= raw.u_lo - tol) and np.all(U <= raw.u_up + tol)
        # all 2^t sequences of vertices of W (exhaustive: constraints are linear in w)
        for ws in itertools.product(raw.W_vertices, repeat=t):
            xs = _simulate(raw, x0, U, np.array(ws))
            assert np.max(xs @ H.T - h) <= tol, (x0, ws)
        for _ in range(20):
            ws = rng.uniform(w_lo, w_up, size=(t, w_lo.size))
            assert np.max(_simulate(raw, x0, U, ws) @ H.T - h) <= tol
    # a state of X outside C∞ (a corner of the box) has τ = 0
    corners = np.array(list(itertools.product(*zip(raw.x_lo, raw.x_up))))
    outside = corners[np.argmax(np.max(corners @ H.T - h, axis=1))]
    assert np.max(H @ outside - h) > 1.0
    assert tau(system, C, outside)[0] == 0


# ----- the matrix as printed ----------------------------------------------------------------
@pytest.fixture(scope="module")
def printed():
    return load_system(PRINTED)


def test_printed_model_hits_facet_budget(printed):
    t0 = time.perf_counter()
    res = max_rci(printed, max_facets=60, time_budget_s=30)
    elapsed = time.perf_counter() - t0
    assert res.status == "not_converged"
    assert not res.converged
    assert all(b >= a for a, b in itertools.pairwise(res.facets)), res.facets
    assert res.facets[-1] > 60 and res.facets[-1] > 3 * res.facets[0]
    assert res.set is not None and printed.X.contains(res.set)  # an outer approximation
    assert elapsed < 30


def test_printed_model_hits_time_budget(printed):
    budget = 2.0
    t0 = time.perf_counter()
    res = max_rci(printed, time_budget_s=budget, max_facets=10**6)
    elapsed = time.perf_counter() - t0
    assert res.status == "not_converged"
    assert "time" in res.reason
    assert all(b >= a for a, b in itertools.pairwise(res.facets)), res.facets
    assert res.facets[-1] > res.facets[0]
    assert budget <= res.elapsed_s and elapsed < budget + 20
