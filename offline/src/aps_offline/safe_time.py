"""Safe time α of an invariant set: the paper's Algorithm 1 and eq. (8), two ways.

With a transmission at t = 0 and none after, ``x_t = A^t x0 + sum_i A^{t-1-i} (B u_i + E w_i)``.

    X_j = {x0 in C : exists u_0..u_{j-1} in U with x_t in C for t = 1..j, for all w_i in W}
    α   = max {j : X_j = C}

Robustness: each row of ``H x_t <= h`` is tightened by ``sum_i max_{w in W} H A^{t-1-i} E w``,
exact for open-loop sequences because the disturbance sequence ranges over the product W^j.
The stacked robust constraints are ``F x0 + G û <= g`` (:func:`open_loop_constraints`).

(a) ``projection``: project the stacked polyhedron in (x0, û) onto x0 and compare with C.
(b) ``vertex`` (default): C ⊆ X_j exactly when every vertex of C admits a feasible û, since
    the feasible (x0, û) set is convex. One block LP per j covers all vertices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import sparse

from . import budget
from .lp import solve_lp, solve_lp_family
from .polytope import DEFAULT_RTOL, Polytope
from .prediction import prediction_matrices
from .system import System


@dataclass(frozen=True)
class OpenLoopConstraints:
    """Robust open-loop constraints over horizon j: ``F x0 + G û <= g``.

    ``û = [u_0; ...; u_{j-1}]`` (length j*m). Rows come in blocks: the state constraint
    ``x_t in C`` for t = 1..j (k rows each, tightened for the worst disturbance), then the
    input constraints ``u_i in U``. ``n_state_rows = j*k``.
    """

    j: int
    F: np.ndarray
    G: np.ndarray
    g: np.ndarray
    n_state_rows: int


def open_loop_constraints(system: System, C: Polytope, j: int) -> OpenLoopConstraints:
    """Stack eq. (8) of the paper for horizon ``j`` against the set ``C``."""
    if j < 1:
        raise ValueError("horizon j must be >= 1")
    C = C.normalized()
    H, h, k = C.H, C.h, C.n_constraints
    pred = prediction_matrices(system, j)
    Hbig = np.kron(np.eye(j), H)  # H applied to every x_t
    F = Hbig @ pred.Phi
    G = Hbig @ pred.Gamma
    # Worst disturbance per row: sum over i of max_{w in W} (H Psi_{t,i}) w.
    HPsi = Hbig @ pred.Psi
    p = system.p
    worst = sum(system.W.support_rows(HPsi[:, i * p:(i + 1) * p]) for i in range(j))
    g = np.tile(h, j) - worst
    U = system.U.normalized()
    FU = np.zeros((j * U.n_constraints, system.n))
    GU = np.kron(np.eye(j), U.H)
    gU = np.tile(U.h, j)
    return OpenLoopConstraints(j, np.vstack([F, FU]), np.vstack([G, GU]),
                               np.concatenate([g, gU]), j * k)


def _min_slack(olc: OpenLoopConstraints, X0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each row x0 of X0: the smallest s with ``F x0 + G û <= g + s`` on state rows.

    Returns ``(s, U)`` with the minimizing input sequences as rows of U (length j*m).
    The problems are independent: one x0 is one LP with the same matrix ``[G, -1]``. A
    single x0 is solved as one LP; several, one after another from the previous optimal
    basis (:func:`aps_offline.lp.solve_lp_family`, measured much faster than one block LP
    over all of them, whose simplex iterations grow with the number of blocks). Either way
    each slack is its LP's optimum, within HiGHS's 1e-9 feasibility tolerances.
    """
    nv, q = X0.shape[0], olc.G.shape[1]
    ns = olc.n_state_rows
    slack_col = np.zeros((olc.G.shape[0], 1))
    slack_col[:ns] = -1.0
    if nv > 1:
        c = np.r_[np.zeros(q), 1.0]
        _, X = solve_lp_family(c, np.hstack([olc.G, slack_col]),
                               olc.g[None, :] - X0 @ olc.F.T)
        return X[:, -1], X[:, :-1]
    blk = sparse.csr_matrix(np.hstack([olc.G, slack_col]))
    A_ub = sparse.kron(sparse.identity(nv, format="csr"), blk, format="csr")
    b_ub = (olc.g[None, :] - X0 @ olc.F.T).ravel()
    c = np.tile(np.r_[np.zeros(q), 1.0], nv)
    res = solve_lp(c, A_ub, b_ub)
    if res.status != "optimal":
        raise RuntimeError(f"safe-time LP is {res.status}")
    sol = res.x.reshape(nv, q + 1)
    return sol[:, -1], sol[:, :-1]


#: Inputs may exceed U's rows by this much in a witness sequence (HiGHS's own feasibility
#: tolerance, which the LP's sequences satisfy).
WITNESS_INPUT_TOL = 1e-9


def _witness(olc: OpenLoopConstraints, U: Polytope, X0: np.ndarray, prev: np.ndarray,
             tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices that pass at horizon j without an LP: a candidate sequence already works.

    Candidates for x0: its feasible sequence at horizon j - 1 (``prev``, a row of
    length (j-1) m) followed by one more input, each vertex of U and its Chebyshev centre.
    A candidate whose largest state-row violation ``max(F x0 + G û - g) <= tol`` (and input
    rows ``<= WITNESS_INPUT_TOL``) proves that the least slack is ``<= tol``: the vertex
    passes, exactly as the LP would decide. Returns ``(ok, sequences)``.
    """
    j, m = olc.j, U.dim
    ns = olc.n_state_rows
    Un = U.normalized()
    cands = [c for c in (*U.vertices(), U.chebyshev()[0]) if c is not None]
    ok = np.zeros(X0.shape[0], dtype=bool)
    best = np.zeros((X0.shape[0], j * m))
    Fs, Gs, gs = olc.F[:ns], olc.G[:ns], olc.g[:ns]
    step = budget.chunk_rows(X0.shape[0], 8 * 2 * ns)
    for c0 in range(0, X0.shape[0], step):
        sl = slice(c0, c0 + step)
        base = X0[sl] @ Fs.T - gs
        for u in cands:
            if np.max(Un.H @ u - Un.h) > WITNESS_INPUT_TOL:
                continue
            seq = np.hstack([prev[sl], np.tile(u, (base.shape[0], 1))])
            viol = np.max(base + seq @ Gs.T, axis=1)
            hit = (viol <= tol) & ~ok[sl]
            ok[sl] |= hit
            best[sl][hit] = seq[hit]
    return ok, best


def feasible_set_empty(system: System, C: Polytope, j: int,
                       rtol: float = DEFAULT_RTOL) -> tuple[bool, float]:
    """Is X_j empty? Returns ``(empty, margin)``: margin is the least violation achievable."""
    olc = open_loop_constraints(system, C, j)
    Cn = C.normalized()
    n, q = system.n, olc.G.shape[1]
    k = Cn.n_constraints
    ns = olc.n_state_rows
    A = np.vstack([np.hstack([Cn.H, np.zeros((k, q)), -np.ones((k, 1))]),
                   np.hstack([olc.F, olc.G, np.r_[-np.ones(ns), np.zeros(len(olc.g) - ns)][:, None]])])
    b = np.concatenate([Cn.h, olc.g])
    c = np.r_[np.zeros(n + q), 1.0]
    res = solve_lp(c, A, b)
    margin = res.value
    return bool(margin > Cn.tol(rtol) * 10), float(margin)


def feasible_set(system: System, C: Polytope, j: int,
                 method: Literal["auto", "fm", "vertex"] = "auto") -> Polytope:
    """X_j as a polytope, the paper's way: project ``{(x0, û)}`` onto x0 (then ∩ C)."""
    olc = open_loop_constraints(system, C, j)
    Cn = C.normalized()
    q = olc.G.shape[1]
    H = np.vstack([np.hstack([Cn.H, np.zeros((Cn.n_constraints, q))]),
                   np.hstack([olc.F, olc.G])])
    lifted = Polytope(H, np.concatenate([Cn.h, olc.g]))
    return lifted.project(list(range(system.n)), method=method)


@dataclass
class SafeTimeRow:
    """One row of the safe-time table for horizon j."""

    j: int
    vertices_pass: int
    n_vertices: int
    empty: bool
    equals_C: bool

    def as_dict(self) -> dict:
        """Plain-dict form for JSON."""
        return {"j": self.j, "vertices_pass": self.vertices_pass, "n_vertices": self.n_vertices,
                    "empty": self.empty, "equals_C": self.equals_C}


@dataclass
class SafeTimeResult:
    """α and the per-j table: rows up to the first j with X_j != C (which fixes α), or with
    ``full_table`` up to the first empty X_j; at most ``j_max`` rows.

    ``capped``: X_j = C still held at the last horizon examined, ``j_max``, so α is only
    known to be ``>= alpha`` (``alpha == j_max``). ``complete`` is False when a budget
    stopped the computation (then ``reason`` says which, and ``table`` ends at the last
    horizon finished).
    """

    alpha: int
    table: list[SafeTimeRow]
    method: str
    capped: bool = False
    complete: bool = True
    reason: str = ""

    @property
    def last_j(self) -> int:
        """The largest horizon in the table (0 if none)."""
        return self.table[-1].j if self.table else 0


def safe_time(system: System, C: Polytope, method: Literal["vertex", "projection"] = "vertex",
              j_max: int = 20, rtol: float = DEFAULT_RTOL,
              on_row: Callable[[SafeTimeRow], None] | None = None,
              full_table: bool = False) -> SafeTimeResult:
    """α = max{j : X_j = C}, with the table of X_j for j = 1, 2, ...

    The table stops at the first j with X_j != C: then α = j - 1 is known, since
    X_{j+1} ⊆ X_j. With ``full_table`` it goes on until X_j is empty (the paper's Fig. 3
    and Table I: how X_j shrinks past α).

    ``vertex``: a vertex v passes when its least slack is ``<= 10 * rtol * scale(C)``
    (tested at horizon j only if it passed at j - 1).
    ``projection``: X_j computed by projection and compared with C by vertex containment.
    A vertex count for the projection method is the number of C's vertices inside X_j.
    Stops at ``j_max >= 1``; when X_j = C still holds there, the result is ``capped`` (α is
    a lower bound). The budget of :func:`aps_offline.budget.limits` is checked before each
    horizon (and inside the projection); ``on_row`` sees each row as it is finished.
    """
    if isinstance(j_max, bool) or not isinstance(j_max, (int, np.integer)) or j_max < 1:
        raise ValueError(f"j_max must be an integer >= 1, got {j_max!r}")
    C = C.minimal()
    V = C.vertices()
    tol = C.tol(rtol) * 10
    rows: list[SafeTimeRow] = []
    alpha = 0
    # Vertices still in X_j. X_{j+1} ⊆ X_j (one more constraint block), so a vertex that
    # failed at j fails at every larger j: the LP of the next horizon covers only the
    # vertices that passed (its least slack is monotone in j, up to HiGHS's 1e-9).
    alive = np.ones(len(V), dtype=bool)
    seqs = np.zeros((len(V), 0))  # each vertex's feasible sequence at the last horizon
    for j in range(1, j_max + 1):
        budget.check(f"safe time, horizon j = {j}")
        if method == "vertex":
            # X_j = C when every vertex passes, so X_j is not empty then: the emptiness LP
            # is needed only at a horizon where some vertex fails.
            if alive.any():
                olc = open_loop_constraints(system, C, j)
                idx = np.flatnonzero(alive)
                ok, new = _witness(olc, system.U, V[idx], seqs[idx], tol)
                need = idx[~ok]
                nxt = np.zeros((len(V), j * system.m))
                nxt[idx[ok]] = new[ok]
                if need.size:
                    s, sol = _min_slack(olc, V[need])
                    alive[need[s > tol]] = False
                    nxt[need] = sol
                seqs = nxt
            passed = int(alive.sum())
            empty = False
            if passed < len(V):
                empty, _ = feasible_set_empty(system, C, j, rtol)
                passed = 0 if empty else passed
        elif method == "projection":
            empty, _ = feasible_set_empty(system, C, j, rtol)
            if empty:
                passed = 0
            else:
                Xj = feasible_set(system, C, j)
                passed = int(sum(Xj.contains_point(v, rtol * 10) for v in V))
        else:
            raise ValueError(f"unknown method {method!r}")
        eq = passed == len(V)
        rows.append(SafeTimeRow(j, passed, len(V), empty, eq))
        if on_row is not None:
            on_row(rows[-1])
        if eq and alpha == j - 1:
            alpha = j
        if empty or (not eq and not full_table):
            break
    return SafeTimeResult(alpha, rows, method, capped=alpha == j_max)


def _safe_time_in_worker(system: System, C: Polytope, method: str, j_max: int, rtol: float,
                         full_table: bool, progress: Callable[[object], None]) -> SafeTimeResult:
    return safe_time(system, C, method, j_max, rtol, on_row=progress,  # type: ignore[arg-type]
                     full_table=full_table)


def safe_time_bounded(system: System, C: Polytope,
                      method: Literal["vertex", "projection"], j_max: int, time_budget_s: float,
                      memory_budget_bytes: float = budget.DEFAULT_MEMORY_BYTES,
                      rtol: float = DEFAULT_RTOL, full_table: bool = False) -> SafeTimeResult:
    """:func:`safe_time` in a forked worker killed after ``time_budget_s`` seconds.

    The projection method's Qhull calls cannot be interrupted in-process; here the answer
    comes within ``time_budget_s + 0.5`` s. If the budget runs out the result has
    ``complete=False``, the rows finished so far, and α computed from them (a lower bound
    unless a row already failed).
    """
    run = budget.run_bounded(_safe_time_in_worker, (system, C, method, j_max, rtol, full_table),
                             time_budget_s, memory_budget_bytes)
    if run.status == "done":
        return run.result
    rows: list[SafeTimeRow] = list(run.progress)
    alpha = 0
    for r in rows:
        if r.equals_C and alpha == r.j - 1:
            alpha = r.j
    return SafeTimeResult(alpha, rows, method, capped=False, complete=False, reason=run.reason)


def tau(system: System, C: Polytope, x: np.ndarray, j_max: int = 20,
        rtol: float = DEFAULT_RTOL) -> tuple[int, np.ndarray]:
    """τ(x) = max{j : x in X_j} and a robust open-loop input sequence for it.

    Returns ``(0, empty array)`` when x is not in C. The sequence has shape ``(τ, m)``;
    applied open loop it keeps x_t in C for t = 1..τ whatever the disturbances in W do.
    """
    x = np.asarray(x, dtype=float).reshape(1, -1)
    if not C.contains_point(x[0], rtol):
        return 0, np.zeros((0, system.m))
    tol = C.tol(rtol) * 10
    best, seq = 0, np.zeros((0, system.m))
    for j in range(1, j_max + 1):
        s, U = _min_slack(open_loop_constraints(system, C, j), x)
        if s[0] > tol:
            break
        best, seq = j, U[0].reshape(j, system.m)
    return best, seq
