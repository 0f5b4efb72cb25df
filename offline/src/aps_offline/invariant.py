"""Maximal robust control invariant set by the Pre-set iteration.

Borrelli, Bemporad and Morari (2017), Alg. 10.2 with disturbances:

    Omega_0 = X,   Omega_{k+1} = Omega_k ∩ Pre(Omega_k),
    Pre(S) = {x : exists u in U, A x + B u + E w in S for all w in W},

stopped when ``Omega_{k+1} ⊇ Omega_k`` (then Omega_k is C∞), when it becomes empty (no
robust control invariant set exists in X), or when the iteration or time budget runs out.
Also provides the independent invariance certificate of a candidate set.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from . import budget
from .lp import solve_lp_family
from .polytope import DEFAULT_RTOL, Polytope, SupportBound
from .system import System


def robust_tightening(S: Polytope, E: np.ndarray, W: Polytope) -> np.ndarray:
    """``max_{w in W} H_i E w`` for every row of ``S``: what the disturbance can add."""
    return W.support_rows(S.H @ E)


def pre_set(system: System, S: Polytope, within: Polytope | None = None) -> Polytope:
    """Robust one-step predecessor set of ``S`` (irredundant), for any number of inputs.

    Builds ``{(x, u) : H (A x + B u) <= h - max_w H E w, u in U}`` and projects out ``u``:
    Fourier-Motzkin elimination for m <= 2 (measured much faster than vertex projection for
    m = 2), the general projection for m > 2. With
    ``within``, returns ``Pre(S) ∩ within``; bounding x in the lifted polytope keeps it at
    the scale of ``within`` (without it, x is bounded only through A and can be huge).

    With ``within`` bounded and full-dimensional, Fourier-Motzkin drops every combined row
    that ``within × U`` already implies (its support over the vertices of ``within`` and
    of U, below the offset by more than ``rtol * s``) as soon as it is built, before any
    redundancy removal: the rows of ``within`` are in the lifted polytope, and so are U's
    rows (for a box U; with another U only the last elimination, onto x alone, is
    filtered), so a dropped row is implied by rows that stay and the result is the same
    set. In a Pre-set iteration most combined rows do not cut ``within``.
    """
    S = S.minimal()
    h_tight = S.h - robust_tightening(S, system.E, system.W)
    n, m = system.n, system.m
    HU = system.U.normalized()
    H = np.vstack([np.hstack([S.H @ system.A, S.H @ system.B]),
                   np.hstack([np.zeros((HU.n_constraints, n)), HU.H])])
    h = np.concatenate([h_tight, HU.h])
    if within is not None:
        Wn = within.normalized()
        H = np.vstack([H, np.hstack([Wn.H, np.zeros((Wn.n_constraints, m))])])
        h = np.concatenate([h, Wn.h])
    bounds = None
    Vx = None
    if within is not None and m <= 2:
        try:
            # Raises for an unbounded or flat `within` (and when Qhull fails on it); an
            # iterate's vertices are already known from its redundancy removal.
            Vx = within.minimal().vertices()
        except ValueError:
            Vx = None  # no filter: slower, same result
    if Vx is not None and Vx.shape[0]:
        Vu = system.U.vertices() if m > 1 else np.zeros((0, m))
        box_u = system.U.box() is not None

        def bounds(r: int) -> SupportBound | None:
            # r inputs remain after this elimination: T ⊆ within × proj_{u_1..u_r} U.
            if r == 0:
                return SupportBound(Vx)
            return SupportBound(Vx, Vu[:, :r]) if box_u else None

    lifted = Polytope(H, h)
    if within is not None and within.is_bounded():
        # lifted ⊆ within × U: the magnitude of its coordinates, known without the 2(n + m)
        # bounding-box LPs that scale() would solve
        lifted._cache["scale"] = max(within.scale(), system.U.scale())
    return lifted.project(list(range(n)), method="fm" if m <= 2 else "auto", bounds=bounds)


@dataclass
class InvariantResult:
    """Outcome of :func:`max_rci`.

    ``status`` is ``converged`` (``set`` is C∞), ``empty`` (no robust control invariant set
    exists) or ``not_converged`` (budget exhausted; ``set`` is the last iterate, an outer
    approximation). ``facets`` holds the facet count of each iterate Omega_0, Omega_1, ...
    """

    status: Literal["converged", "empty", "not_converged"]
    set: Polytope | None
    iterations: int
    facets: list[int] = field(default_factory=list)
    elapsed_s: float = 0.0
    reason: str = ""

    @property
    def converged(self) -> bool:
        """True when ``set`` is the maximal RCI set."""
        return self.status == "converged"


def max_rci(
    system: System,
    max_iter: int = 200,
    time_budget_s: float = 60.0,
    max_facets: int = 2000,
    rtol: float = DEFAULT_RTOL,
    on_iteration: Callable[[int, int, float], None] | None = None,
    memory_budget_bytes: float = budget.DEFAULT_MEMORY_BYTES,
    isolate: bool = False,
) -> InvariantResult:
    """Maximal robust control invariant set C∞ ⊆ X by the Pre-set iteration.

    Convergence test ``Omega_k ⊆ Omega_{k+1}`` with tolerance ``rtol * scale`` (vertices of
    Omega_k checked against the facets of Omega_{k+1}). The iteration stops with
    ``not_converged`` after ``max_iter`` iterations, when an iterate has more than
    ``max_facets`` facets, or when ``time_budget_s`` seconds or ``memory_budget_bytes``
    (largest dense array) run out: both budgets are checked inside the expensive steps
    (:mod:`aps_offline.budget`), so it never hangs. ``isolate=True`` runs the iteration in
    a forked worker killed at the deadline (:func:`aps_offline.budget.run_bounded`), which
    also stops a single long Qhull call: the answer then comes within ``time_budget_s +
    0.5`` s, with the last finished iterate. ``on_iteration(k, facets, elapsed_s)`` is
    called after each iteration (progress display).
    """
    time_budget_s = budget.validate_budget(time_budget_s, "time budget")
    memory_budget_bytes = budget.validate_budget(memory_budget_bytes, "memory budget")
    if max_facets < 1 or max_iter < 1:
        raise ValueError("max_facets and max_iter must be >= 1")
    if isolate:
        return _max_rci_isolated(system, max_iter, time_budget_s, max_facets, rtol,
                                 on_iteration, memory_budget_bytes)
    last: dict = {}
    t0 = time.perf_counter()

    def keep(omega: Polytope, k: int, facets: list[int]) -> None:
        last.update(omega=omega, k=k, facets=list(facets))

    try:
        with budget.limits(time_budget_s, memory_budget_bytes):
            return _iterate(system, max_iter, max_facets, rtol, on_iteration, keep, t0)
    except budget.BudgetExceeded as exc:
        return InvariantResult("not_converged", last.get("omega"), last.get("k", 0),
                               last.get("facets", []), time.perf_counter() - t0, str(exc))


def _iterate(system: System, max_iter: int, max_facets: int, rtol: float,
             on_iteration: Callable[[int, int, float], None] | None,
             keep: Callable[[Polytope, int, list[int]], None], t0: float) -> InvariantResult:
    """The Pre-set iteration; ``keep(omega, k, facets)`` sees every finished iterate (what
    a budget that stops the iteration returns)."""
    omega = system.X.minimal()
    facets = [omega.n_constraints]
    keep(omega, 0, facets)
    for k in range(1, max_iter + 1):
        # Pre(Ω) is computed within Ω, so it already is Ω ∩ Pre(Ω), irredundant.
        nxt = pre_set(system, omega, within=omega)
        if nxt.is_empty(rtol):
            return InvariantResult("empty", None, k, facets, time.perf_counter() - t0,
                                   "an iterate became empty: no robust control invariant set")
        if not nxt.is_full_dim(rtol):
            return InvariantResult("empty", None, k, facets, time.perf_counter() - t0,
                                   "an iterate became lower-dimensional (flat): no "
                                   "full-dimensional robust control invariant set")
        facets.append(nxt.n_constraints)
        if on_iteration is not None:
            on_iteration(k, nxt.n_constraints, time.perf_counter() - t0)
        if nxt.contains(omega, rtol):
            return InvariantResult("converged", omega, k, facets, time.perf_counter() - t0)
        omega = nxt
        keep(omega, k, facets)
        if omega.n_constraints > max_facets:
            return InvariantResult("not_converged", omega, k, facets, time.perf_counter() - t0,
                                   f"facet count {omega.n_constraints} exceeds {max_facets}")
        budget.check(f"after iteration {k}")
    return InvariantResult("not_converged", omega, max_iter, facets, time.perf_counter() - t0,
                           f"no convergence within {max_iter} iterations")


def _iterate_in_worker(system: System, max_iter: int, max_facets: int, rtol: float,
                       progress: Callable[[object], None]) -> dict:
    """Worker side of :func:`_max_rci_isolated`: every iterate is sent as it is found."""
    t0 = time.perf_counter()

    def keep(omega: Polytope, k: int, facets: list[int]) -> None:
        progress({"k": k, "H": omega.H, "h": omega.h, "facets": list(facets),
                  "elapsed_s": time.perf_counter() - t0})

    res = _iterate(system, max_iter, max_facets, rtol, None, keep, t0)
    return {"status": res.status, "H": None if res.set is None else res.set.H,
            "h": None if res.set is None else res.set.h, "iterations": res.iterations,
            "facets": res.facets, "reason": res.reason}


def _max_rci_isolated(system: System, max_iter: int, time_budget_s: float, max_facets: int,
                      rtol: float, on_iteration: Callable[[int, int, float], None] | None,
                      memory_budget_bytes: float) -> InvariantResult:
    """:func:`max_rci` in a forked worker with a hard deadline (see ``isolate``)."""
    def shown(msg: dict) -> None:
        if on_iteration is not None and msg["k"] > 0:
            on_iteration(msg["k"], msg["facets"][-1], msg["elapsed_s"])

    run = budget.run_bounded(_iterate_in_worker, (system, max_iter, max_facets, rtol),
                             time_budget_s, memory_budget_bytes, on_progress=shown)
    def irredundant(H: np.ndarray, h: np.ndarray) -> Polytope:
        # The worker's iterates are already minimal: mark them so (no second reduction,
        # so the set is row for row the one found in-process).
        P = Polytope(H, h)
        P._cache[("minimal", rtol)] = P
        return P

    if run.status == "done":
        r = run.result
        S = None if r["H"] is None else irredundant(r["H"], r["h"])
        return InvariantResult(r["status"], S, r["iterations"], r["facets"], run.elapsed_s,
                               r["reason"])
    last = run.progress[-1] if run.progress else None
    S = None if last is None else irredundant(last["H"], last["h"])
    return InvariantResult("not_converged", S, 0 if last is None else last["k"],
                           [] if last is None else last["facets"], run.elapsed_s, run.reason)


@dataclass
class Certificate:
    """Result of :func:`certify_invariance`.

    ``max_violation`` is the largest, over vertices v of C, of
    ``min_{u in U} max_i [H_i (A v + B u) + max_w H_i E w - h_i]`` in the units of the
    normalized rows (mg/dL for the paper); the set is certified when it is ``<= tol``.
    """

    passed: bool
    max_violation: float
    tol: float
    n_vertices: int
    worst_vertex: np.ndarray | None


def certify_invariance(system: System, C: Polytope, rtol: float = DEFAULT_RTOL) -> Certificate:
    """Independent check that ``C`` is robust control invariant.

    For every vertex v of C some admissible u must keep ``A v + B u + E w`` in C for every
    w in W. By convexity of C and linearity, checking the vertices suffices. Per vertex one
    LP in (u_v, s_v): minimize s_v subject to ``H (A v + B u_v) + t <= h + s_v``,
    ``u_v in U``; the vertices' LPs share their matrix and are solved one after another
    from the previous basis (:func:`aps_offline.lp.solve_lp_family`).
    """
    C = C.minimal()
    V = C.vertices()
    t = robust_tightening(C, system.E, system.W)
    U = system.U.normalized()
    nv, m, k = V.shape[0], system.m, C.n_constraints
    HB = C.H @ system.B
    blk = np.vstack([np.hstack([HB, -np.ones((k, 1))]),
                     np.hstack([U.H, np.zeros((U.n_constraints, 1))])])
    rhs = np.hstack([C.h - t - V @ (C.H @ system.A).T, np.tile(U.h, (nv, 1))])
    c = np.r_[np.zeros(m), 1.0]
    try:
        _, X = solve_lp_family(c, blk, rhs)
    except RuntimeError as exc:
        raise RuntimeError(f"certificate LP failed: {exc}") from None
    s = X[:, -1]
    worst = int(np.argmax(s))
    tol = C.tol(rtol) * 10
    return Certificate(bool(s[worst] <= tol), float(s[worst]), tol, nv, V[worst])
