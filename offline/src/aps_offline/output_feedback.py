"""The safe time when the controller knows only an estimate: a bounded CGM error |v| <= v_max.

With output feedback the controller plans from x̂(t), not x(t). Let e = x - x̂ be the
estimation error and Ê a set with e(t) in Ê at every transmission. The true state j steps
after a transmission is

    x(t+k) = A^k (x̂ + e) + Σ_{i<k} A^(k-1-i) (B u_i + E w_i),

so keeping x(t+1..t+j) in C∞ for every e in Ê and w in W is the paper's eq. (8) with each
row of block k tightened by the support of H A^k over Ê. The estimates that can occur while
the true state is in C∞ are C∞ ⊕ (-Ê); the safe time is

    α(v_max) = max { j : every x̂ in C∞ ⊕ (-Ê) admits such a j-step sequence },

checked at the vertices of C∞ ⊕ (-Ê) (the feasible set is convex), one block LP per j (HiGHS).
If it holds for j, the true state stays in C∞ between transmissions and is in C∞ at the next
one: the paper's guarantee, for the true state.

Ê for a linear observer x̂⁺ = p + L (y⁺ - C p), p = A x̂ + B u + E w̄: the error obeys
e⁺ = F e + (I - L C) E (w - w̄) - L v⁺ with F = (I - L C) A. For a stable F the box
r = Σ_{k>=0} |F^k| (|(I - L C) E| r_w + |L| v_max) bounds every reachable e (r_w the half
width of W around w̄ = its centre); the sum is truncated once ||F^k||_∞ < 1e-12 and the tail is
bounded by the geometric remainder. The ``exact`` observer (L = E(CE)^-1, the measured state
overwritten) has F = (I - EC)A with the disturbance channel's zeros as eigenvalues; for the
paper's model they have modulus 1.68: with v_max > 0 its error is unbounded, and with
v_max = 0 it is zero (Ê = {0}).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from .polytope import Polytope
from .safe_time import _min_slack, open_loop_constraints
from .system import System

#: Truncation of the error-set series: stop once ||F^k||_inf is below this.
SERIES_TOL = 1e-12
#: Slack accepted in the vertex LPs, relative to C∞'s scale (as the α vertex test).
VERTEX_RTOL = 1e-6


@dataclass(frozen=True)
class OutputFeedbackResult:
    """α(v_max) with the error set it assumes."""

    v_max: float
    estimator: str
    alpha: int
    error_box: np.ndarray  # half widths r of Ê = {e : |e_i| <= r_i} [mg/dL]
    spectral_radius: float
    estimate_set_facets: int  # facets of C∞ ⊕ (-Ê)
    rows: list[dict]

    def as_dict(self) -> dict:
        """JSON-ready."""
        return {"v_max_mg_dl": self.v_max, "estimator": self.estimator, "alpha": self.alpha,
                "error_box_mg_dl": [float(r) for r in self.error_box],
                "spectral_radius": self.spectral_radius,
                "estimate_set_facets": self.estimate_set_facets, "rows": self.rows}


def kalman_gain(system: System, v_max: float) -> np.ndarray:
    """Steady-state Kalman gain (current-estimate form) for w uniform on W and v uniform on
    [-v_max, v_max] (variances (width)²/12); n x 1."""
    width_w = np.ptp(system.W.vertices(), axis=0)
    Q = system.E @ np.diag(np.maximum(width_w, 1e-9) ** 2 / 12.0) @ system.E.T
    R = np.atleast_2d(max(v_max, 1e-6) ** 2 / 3.0)
    P = solve_discrete_are(system.A.T, system.C.T, Q, R)
    return P @ system.C.T @ np.linalg.inv(system.C @ P @ system.C.T + R)


def error_box(system: System, L: np.ndarray, v_max: float,
              max_terms: int = 100_000) -> tuple[np.ndarray, float]:
    """Half widths of a box containing every reachable estimation error, and ρ(F).
    Infinite where F is not stable and the error is driven (v_max > 0 or W not a point)."""
    n = system.n
    IL = np.eye(n) - L @ system.C
    F = IL @ system.A
    rho = float(np.max(np.abs(np.linalg.eigvals(F))))
    Wv = system.W.vertices()
    r_w = (Wv.max(axis=0) - Wv.min(axis=0)) / 2.0
    drive = np.abs(IL @ system.E) @ r_w + np.abs(L[:, 0]) * v_max
    if not np.any(drive > 0):
        return np.zeros(n), rho
    if rho >= 1.0:
        return np.full(n, np.inf), rho
    r, Fk, S = np.zeros(n), np.eye(n), 0.0
    norm = 1.0
    for _ in range(max_terms):
        r += np.abs(Fk) @ drive
        S += np.linalg.norm(Fk, np.inf)
        Fk = Fk @ F
        norm = np.linalg.norm(Fk, np.inf)
        if norm < SERIES_TOL:
            break
    # Tail: Σ_{k>=K} |F^k| d <= ||F^K|| Σ_{i>=0} ||F^i|| ||d|| and Σ_{i>=0} ||F^i|| <=
    # S / (1 - ||F^K||) with S = Σ_{i<K} ||F^i|| (all norms ∞-norms): a rigorous bound.
    if norm >= 1.0:
        return np.full(n, np.inf), rho
    r += norm * S / (1.0 - norm) * float(np.max(drive))
    return r, rho


def estimate_set(C: Polytope, r: np.ndarray) -> Polytope:
    """C∞ ⊕ (-Ê) for the box Ê of half widths r (a Minkowski sum: hull of vertex sums)."""
    V = C.vertices()
    corners = np.array(np.meshgrid(*[[-x, x] for x in r])).reshape(len(r), -1).T
    pts = (V[:, None, :] + corners[None, :, :]).reshape(-1, len(r))
    from .polytope import _hull

    return _hull(pts, C.tol() * 10).minimal()


def safe_time_with_error(system: System, C: Polytope, v_max: float,
                         estimator: str = "auto", j_max: int = 20) -> OutputFeedbackResult:
    """α(v_max) (module docstring). ``estimator``: ``exact`` (L = E(CE)^-1), ``kalman``, or
    ``auto`` (exact for v_max = 0, else Kalman)."""
    if not (np.isfinite(v_max) and v_max >= 0):
        raise ValueError(f"sensor error bound must be finite and >= 0, got {v_max}")
    if estimator == "auto":
        estimator = "exact" if v_max == 0 else "kalman"
    if estimator == "exact":
        L = system.E @ np.linalg.inv(system.C @ system.E)
    elif estimator == "kalman":
        L = kalman_gain(system, v_max)
    else:
        raise ValueError(f"unknown estimator {estimator!r}")
    r, rho = error_box(system, L, v_max)
    Cn = C.normalized()
    if not np.all(np.isfinite(r)):
        return OutputFeedbackResult(v_max, estimator, 0, r, rho, 0, [
            {"j": 1, "feasible": False, "reason": "estimation error unbounded "
             f"(observer spectral radius {rho:.3f})"}])
    X0 = estimate_set(Cn, r) if np.any(r > 0) else Cn.minimal()
    V = X0.vertices()
    rows, alpha = [], 0
    H = Cn.H
    for j in range(1, j_max + 1):
        olc = open_loop_constraints(system, Cn, j)
        # Block k (x_k) of the state rows is tightened by |H A^k| r (support of a box).
        tight = np.concatenate([np.abs(H @ np.linalg.matrix_power(system.A, k)) @ r
                                for k in range(1, j + 1)])
        g = olc.g.copy()
        g[:olc.n_state_rows] -= tight
        from dataclasses import replace

        olc = replace(olc, g=g)
        try:
            slack, _ = _min_slack(olc, V)
            ok = bool(np.max(slack) <= VERTEX_RTOL * Cn.scale())
            worst = float(np.max(slack))
        except RuntimeError:
            ok, worst = False, float("inf")
        rows.append({"j": j, "feasible": ok, "worst_slack_mg_dl": worst})
        if not ok:
            break
        alpha = j
    return OutputFeedbackResult(v_max, estimator, alpha, r, rho, X0.n_constraints, rows)
