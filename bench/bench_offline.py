"""Benchmark of the offline set computations: ours (``aps_offline``) against a peer.

Usage::

    .venv/bin/python bench/bench_offline.py [--json] [--repeats N] [--peer-time-limit S]
                                            [--cases paper,six_state] [--profile]

For each system file (``offline/configs/paper.yaml`` at the top level of the JSON object,
``offline/configs/six_state.yaml`` under the key ``"six_state"``) it times, as the MEDIAN of
``--repeats`` runs in one process after one untimed warm-up run:

* ``rci_s``: :func:`aps_offline.invariant.max_rci` (C∞ by the Pre-set iteration);
* ``alpha_vertex_s`` / ``alpha_projection_s``: :func:`aps_offline.safe_time.safe_time` with
  the vertex and the projection method, and ``ratio`` = projection / vertex;
* ``per_j``: one horizon j at a time, the vertex test (``open_loop_constraints`` +
  ``_min_slack`` over the vertices of C∞ + comparison with the tolerance) against the
  projection (``feasible_set`` + the vertices-of-C∞-in-X_j comparison), for every j with
  X_j non-empty.
  Per-system work that does not depend on j (C∞'s vertices, which both methods need, and
  W's vertices) is done before the timing, and the X_j emptiness LP that ``safe_time``
  also runs is not included. ``vertex_j3_s``,
  ``projection_j3_s`` and ``ratio_j3`` are the j = 3 entries;
* the peer, the ``polytope`` package (tulip-control), written the way a Python user would:
  ``peer_rci_s`` is Ω_{k+1} = Ω_k ∩ Pre(Ω_k) with ``polytope.Polytope``, Pre by
  ``polytope.projection`` of the lifted (x, u) polytope (its automatic choice of method),
  intersection by ``Polytope.intersect`` (which calls ``polytope.reduce``), convergence by
  ``Ω_k <= Ω_{k+1}`` (``polytope.is_subset``) and the robust tightening from the vertices of
  W given by ``polytope.extreme``; ``peer_alpha_s`` is the paper's Algorithm 1: for
  j = 1, 2, ... project the stacked (x0, û) polytope of eq. (8) onto x0 with
  ``polytope.projection`` until it is empty, and compare with C∞ by ``==``. The peer's
  safe time uses the peer's own C∞. Each peer task runs in a forked child process with a
  per-run time limit; a task that fails or runs out of time is reported as ``null`` with
  the reason in ``peer_*_error``.

Every timed run gets freshly built inputs (system reloaded from YAML, C∞ copied) so that no
cached vertices or normalizations carry over from the previous run. With ``--json`` exactly
one JSON object is printed on stdout; progress goes to stderr. ``--profile`` instead prints a
cProfile of ``max_rci`` + ``safe_time`` (vertex) on paper.yaml, top 15 by cumulative time,
and the number of LP and Qhull calls.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import logging
import multiprocessing as mp
import os
import platform
import pstats
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
import scipy
from aps_offline.invariant import certify_invariance, max_rci
from aps_offline.lp import SOLVER_NAME
from aps_offline.polytope import DEFAULT_RTOL, Polytope
from aps_offline.safe_time import (
    _min_slack,
    feasible_set,
    open_loop_constraints,
    safe_time,
    safe_time_bounded,
)
from aps_offline.system import System, load_system
from scipy.spatial import ConvexHull, QhullError

REPO = Path(__file__).resolve().parents[1]
CONFIGS = {
    "paper": REPO / "offline" / "configs" / "paper.yaml",
    "six_state": REPO / "offline" / "configs" / "six_state.yaml",
    "chain6": REPO / "offline" / "configs" / "chain6.yaml",
    "chain8": REPO / "offline" / "configs" / "chain8.yaml",
}
#: The larger scaling cases (issue 14): C∞ + α time targets (seconds, ours) and the speed-up
#: over the peer required where the peer finishes. The projection method is only run as
#: the bounded cross-check (``safe_time_bounded``, ``--projection-budget`` seconds) and
#: the per-horizon comparison is skipped: it enumerates vertices in 6 + j*m dimensions.
LARGE_TARGETS_S = {"chain6": 10.0, "chain8": 60.0}
LARGE_SPEEDUP = 4.0
#: Relative volume difference below which the peer's C∞ counts as the same set as ours.
VOLUME_RTOL = 1e-6
#: Longest horizon the peer's Algorithm 1 tries (ours: safe_time's j_max default).
PEER_J_MAX = 20
#: ``polytope.projection`` solvers tried in turn for the peer's Algorithm 1 (None = auto).
#: "esp" needs cvxopt.glpk (not installed); "exthull"/"iterhull" are what auto picks.
PEER_PROJECTIONS: tuple[str | None, ...] = (None, "fm")
#: For the large cases only Fourier-Motzkin: the automatic choice (vertex/iterated hulls in
#: 6 + j dimensions) never finished a warm-up run there, and waiting for its time limit
#: was a third of the bench's time.
PEER_PROJECTIONS_LARGE: tuple[str | None, ...] = ("fm",)

logging.getLogger("polytope").setLevel(logging.ERROR)  # "failed to import cvxopt.glpk"

#: The clock of all timings: wall time by default, this process's CPU time with --clock cpu.
CLOCKS: dict[str, Callable[[], float]] = {"wall": time.perf_counter, "cpu": time.process_time}
_clock: list[Callable[[], float]] = [time.perf_counter]


def clock() -> float:
    """The selected clock (``--clock``), in seconds."""
    return _clock[0]()


def log(msg: str) -> None:
    """Progress line on stderr."""
    print(msg, file=sys.stderr, flush=True)


# ----- timing -----------------------------------------------------------------------------
@dataclass
class Timing:
    """Median of the timed runs, all timed runs, and the result of the last run."""

    median_s: float
    runs_s: list[float]
    result: Any


def time_median(setup: Callable[[], tuple], fn: Callable[..., Any], repeats: int) -> Timing:
    """One untimed warm-up run, then ``repeats`` timed runs of ``fn(*setup())``.

    ``setup`` runs outside the timed region before every run and builds fresh inputs.
    """
    fn(*setup())
    runs: list[float] = []
    result: Any = None
    for _ in range(repeats):
        args = setup()
        t0 = clock()
        result = fn(*args)
        runs.append(clock() - t0)
    return Timing(statistics.median(runs), runs, result)


def fresh(P: Polytope) -> Polytope:
    """A copy of ``P`` with empty caches."""
    return Polytope(P.H.copy(), P.h.copy())


def qhull_volume(V: np.ndarray) -> float | None:
    """Volume of the convex hull of the points V (rows): exact, or with Qhull's joggle
    ("QJ", relative perturbation ~1e-11) when the exact hull hits a precision error, as it
    can for thousands of nearly degenerate vertices in 6-8 dimensions; None if both fail."""
    for opts in (None, "QJ"):
        try:
            return float(ConvexHull(V, qhull_options=opts).volume)
        except QhullError:
            continue
    return None


# ----- ours -------------------------------------------------------------------------------
def vertex_test(system: System, C: Polytope, V: np.ndarray, j: int, tol: float) -> bool:
    """Vertex method at one horizon: does every vertex of C admit a robust û of length j?"""
    s, _ = _min_slack(open_loop_constraints(system, C, j), V)
    return bool(np.all(s <= tol))


def projection_test(system: System, C: Polytope, V: np.ndarray, j: int, rtol: float) -> bool:
    """Projection method at one horizon: X_j by projection, then C's vertices in X_j."""
    Xj = feasible_set(system, C, j)
    return all(Xj.contains_point(v, rtol * 10) for v in V)


def bench_ours_large(path: Path, repeats: int, projection_budget_s: float) -> tuple[dict, Polytope]:
    """Our timings for a large case: C∞, α (vertex), the certificate, a bounded cross-check."""
    rci = time_median(lambda: (load_system(path),), max_rci, repeats)
    res = rci.result
    if not res.converged:
        raise RuntimeError(f"{path.name}: max_rci did not converge ({res.reason})")
    C = res.set
    V = C.vertices()
    out: dict = {
        "n": None, "m": None, "p": None,
        "rci_s": rci.median_s, "rci_runs_s": rci.runs_s,
        "rci_iterations": res.iterations, "facets": C.n_constraints,
        # No volume: a convex hull of ~10^4 vertices in 8 dimensions takes Qhull minutes;
        # the peer's set, if it has one, is compared with ours by set equality instead.
        "facet_growth": res.facets, "vertices": int(V.shape[0]), "volume": None,
    }

    def st_setup() -> tuple:
        return load_system(path), fresh(C)

    vx = time_median(st_setup, lambda s, c: safe_time(s, c, "vertex"), repeats)
    out.update(alpha=vx.result.alpha, alpha_capped=vx.result.capped,
               alpha_vertex_s=vx.median_s, alpha_vertex_runs_s=vx.runs_s,
               safe_time_table=[r.as_dict() for r in vx.result.table])
    cert = time_median(st_setup, certify_invariance, 1)
    out.update(certificate_passed=cert.result.passed,
               certificate_max_violation=cert.result.max_violation,
               certificate_tol=cert.result.tol, certificate_s=cert.median_s)
    t0 = time.perf_counter()
    pj = safe_time_bounded(load_system(path), fresh(C), "projection", 20, projection_budget_s)
    out.update(alpha_projection=pj.alpha if pj.complete else None,
               projection_complete=pj.complete, projection_reason=pj.reason,
               projection_cross_checked_up_to_j=pj.last_j,
               projection_wall_s=time.perf_counter() - t0,
               projection_agrees_where_done=all(
                   a.empty == b.empty and a.equals_C == b.equals_C
                   for a, b in zip(vx.result.table, pj.table)))
    out.update(alpha_projection_s=None, ratio=None, per_j=[], vertex_j3_s=None,
               projection_j3_s=None, ratio_j3=None)
    return out, C


def bench_ours(path: Path, repeats: int) -> tuple[dict, Polytope]:
    """Our timings and results for one system file; also returns C∞."""
    rci = time_median(lambda: (load_system(path),), max_rci, repeats)
    res = rci.result
    if not res.converged:
        raise RuntimeError(f"{path.name}: max_rci did not converge ({res.reason})")
    C = res.set
    V = C.vertices()
    out: dict = {
        "n": None, "m": None, "p": None,
        "rci_s": rci.median_s, "rci_runs_s": rci.runs_s,
        "rci_iterations": res.iterations, "facets": C.n_constraints,
        "vertices": int(V.shape[0]), "volume": qhull_volume(V),
    }

    def st_setup() -> tuple:
        return load_system(path), fresh(C)

    vx = time_median(st_setup, lambda s, c: safe_time(s, c, "vertex"), repeats)
    pj = time_median(st_setup, lambda s, c: safe_time(s, c, "projection"), repeats)
    out.update(alpha=vx.result.alpha, alpha_projection=pj.result.alpha,
               alpha_vertex_s=vx.median_s, alpha_projection_s=pj.median_s,
               ratio=pj.median_s / vx.median_s)
    if vx.result.alpha != pj.result.alpha:
        log(f"  WARNING: alpha differs: vertex {vx.result.alpha}, projection "
            f"{pj.result.alpha}")

    def j_setup() -> tuple:
        # Per-system work that does not depend on j (C's vertices and normalization, W's
        # vertices) is done here, untimed: safe_time also does it once for all horizons.
        s, c = load_system(path), fresh(C)
        V = c.vertices()
        open_loop_constraints(s, c, 1)
        return s, c, V, c.tol(DEFAULT_RTOL) * 10

    per_j = []
    for row in vx.result.table:
        if row.empty:
            break
        j = row.j
        tv = time_median(j_setup, lambda s, c, v, tol, j=j: vertex_test(s, c, v, j, tol),
                         repeats)
        tp = time_median(j_setup, lambda s, c, v, _, j=j: projection_test(
            s, c, v, j, DEFAULT_RTOL), repeats)
        per_j.append({"j": j, "vertex_s": tv.median_s, "projection_s": tp.median_s,
                      "ratio": tp.median_s / tv.median_s,
                      "equals_C_vertex": tv.result, "equals_C_projection": tp.result})
        log(f"  j={j}: vertex {tv.median_s * 1e3:.2f} ms, projection "
            f"{tp.median_s * 1e3:.2f} ms")
    out["per_j"] = per_j
    j3 = next((r for r in per_j if r["j"] == 3), None)
    out["vertex_j3_s"] = j3["vertex_s"] if j3 else None
    out["projection_j3_s"] = j3["projection_s"] if j3 else None
    out["ratio_j3"] = j3["ratio"] if j3 else None
    return out, C


# ----- the peer: tulip-control's `polytope` -------------------------------------------------
def _pc() -> Any:
    """The ``polytope`` package, imported on first use."""
    import polytope

    return polytope


def peer_polytope(P: Polytope) -> Any:
    """Our H-polytope as a ``polytope.Polytope``."""
    return _pc().Polytope(np.array(P.H, dtype=float), np.array(P.h, dtype=float))


def peer_max_rci(system: System, max_iter: int = 200) -> dict:
    """C∞ with the ``polytope`` package: Ω_{k+1} = Ω_k ∩ Pre(Ω_k) until Ω_k ⊆ Ω_{k+1}."""
    pc = _pc()
    n = system.n
    X, U, W = (peer_polytope(S) for S in (system.X, system.U, system.W))
    Wv = pc.extreme(W)  # W's vertices: max_w H E w over them is the robust tightening
    ZU = np.zeros((U.A.shape[0], n))
    omega = pc.reduce(X)
    for k in range(1, max_iter + 1):
        tight = np.max(omega.A @ system.E @ Wv.T, axis=1)
        lifted = pc.Polytope(
            np.vstack([np.hstack([omega.A @ system.A, omega.A @ system.B]),
                       np.hstack([ZU, U.A])]),
            np.concatenate([omega.b - tight, U.b]))
        pre = pc.projection(lifted, list(range(1, n + 1)))  # 1-based dimensions
        nxt = omega.intersect(pre)
        if not pc.is_fulldim(nxt):
            return {"status": "empty", "set": None, "iterations": k}
        if omega <= nxt:
            return {"status": "converged", "set": omega, "iterations": k}
        omega = nxt
    return {"status": "not_converged", "set": omega, "iterations": max_iter}


def peer_lifted(system: System, C: Any, j: int) -> Any:
    """Eq. (8): the (x0, û) polytope ``x0 in C``, ``x_t in C`` robustly for t = 1..j, û in U^j.

    Built here independently of ``aps_offline.safe_time`` (numpy only), the disturbance
    worst case from the vertices of W given by ``polytope.extreme``.
    """
    pc = _pc()
    n, m = system.n, system.m
    U = peer_polytope(system.U)
    Wv = pc.extreme(peer_polytope(system.W))
    H, h = C.A, C.b
    k, q = H.shape[0], j * m
    Apow = [np.eye(n)]
    for _ in range(j):
        Apow.append(system.A @ Apow[-1])
    rows, rhs = [np.hstack([H, np.zeros((k, q))])], [h]
    for t in range(1, j + 1):
        G = np.zeros((k, q))
        g = h.copy()
        for i in range(t):
            M = H @ Apow[t - 1 - i]
            G[:, i * m:(i + 1) * m] = M @ system.B
            g = g - np.max(M @ system.E @ Wv.T, axis=1)
        rows.append(np.hstack([H @ Apow[t], G]))
        rhs.append(g)
    for i in range(j):
        R = np.zeros((U.A.shape[0], n + q))
        R[:, n + i * m:n + (i + 1) * m] = U.A
        rows.append(R)
        rhs.append(U.b)
    return pc.Polytope(np.vstack(rows), np.concatenate(rhs))


def peer_method(n_total: int, n_keep: int) -> str:
    """The method ``polytope.projection`` picks when no solver is given (its own rule)."""
    if n_total - n_keep <= 2:
        return "fm"
    return "exthull" if n_total <= 4 else "iterhull"


def peer_safe_time(system: System, C: Any, solver: str | None = None,
                   j_max: int = PEER_J_MAX) -> dict:
    """Algorithm 1 with the ``polytope`` package: X_j by projection, X_j == C, until empty.

    ``solver`` is passed to ``polytope.projection`` (None: its automatic choice).
    """
    pc = _pc()
    n = system.n
    alpha, table = 0, []
    for j in range(1, j_max + 1):
        t0 = clock()
        lifted = peer_lifted(system, C, j)
        Xj = pc.projection(lifted, list(range(1, n + 1)), solver=solver)
        empty = not pc.is_fulldim(Xj)
        eq = (not empty) and bool(Xj == C)
        table.append({"j": j, "empty": empty, "equals_C": eq,
                      "method": solver or peer_method(n + j * system.m, n),
                      "facets": None if empty else int(Xj.A.shape[0]),
                      "s": clock() - t0})
        if eq and alpha == j - 1:
            alpha = j
        if empty:
            break
    return {"alpha": alpha, "table": table}


def _peer_child(conn: Connection, task: str, path: str, C_HH: Any, solver: str | None,
                repeats: int, budget_s: float) -> None:
    """Child process: warm-up + timed runs of one peer task, each result sent on ``conn``."""
    try:
        np.random.seed(0)  # iterhull draws random directions from numpy's global generator
        pc = _pc()

        def run() -> Any:
            s = load_system(path)
            if task == "rci":
                return peer_max_rci(s)
            return peer_safe_time(s, pc.Polytope(C_HH[0].copy(), C_HH[1].copy()), solver)

        t_start = time.perf_counter()
        for i in range(repeats + 1):  # i = 0 is the warm-up
            t0 = clock()
            res = run()
            dt = clock() - t0
            summary: dict = {}
            if task == "rci":
                summary = {"status": res["status"], "iterations": res["iterations"]}
                if res["set"] is not None:
                    S = res["set"]
                    V = pc.extreme(S)
                    summary.update(H=S.A, h=S.b, facets=int(S.A.shape[0]),
                                   vertices=int(V.shape[0]), volume=qhull_volume(V))
            else:
                summary = res
            conn.send(("run", i, dt, summary))
            elapsed = time.perf_counter() - t_start
            if i < repeats and elapsed + dt > budget_s:
                note = f"peer budget of {budget_s:g} s: stopped after {i} timed run(s)"
                conn.send(("stop", note))
                break
        conn.send(("done",))
    except Exception as exc:  # noqa: BLE001 - any failure of the peer goes to the parent
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


@dataclass
class PeerTiming:
    """Peer result: median over the completed timed runs, or ``None`` with ``error``."""

    median_s: float | None
    runs_s: list[float]
    summary: dict | None
    error: str | None
    note: str | None


def run_peer(task: str, path: Path, C_HH: tuple[np.ndarray, np.ndarray] | None,
             solver: str | None, repeats: int, limit_s: float, budget_s: float) -> PeerTiming:
    """Run a peer task in a forked child, ``limit_s`` per run, ``budget_s`` overall."""
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_peer_child,
                       args=(child, task, str(path), C_HH, solver, repeats, budget_s),
                       daemon=True)
    proc.start()
    child.close()
    runs: list[float] = []
    summary: dict | None = None
    error: str | None = None
    note: str | None = None
    try:
        while True:
            if not parent.poll(limit_s):
                which = "warm-up run" if not runs and summary is None else "a timed run"
                error = f"time limit: {which} exceeded {limit_s:g} s"
                break
            try:
                msg = parent.recv()
            except EOFError:
                error = f"peer process died (exit code {proc.exitcode})"
                break
            if msg[0] == "run":
                _, i, dt, summary = msg
                log(f"  peer {task}: {'warm-up' if i == 0 else f'run {i}'} {dt:.3f} s")
                if i > 0:
                    runs.append(dt)
            elif msg[0] == "stop":
                note = msg[1]
            elif msg[0] == "error":
                error = msg[1]
                break
            else:
                break
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        parent.close()
    if runs:
        if error is not None:  # some timed runs finished before the failure
            note, error = f"{error} after {len(runs)} timed run(s)", None
        return PeerTiming(statistics.median(runs), runs, summary, None, note)
    return PeerTiming(None, [], summary, error or "no timed run completed", note)


def bench_peer(path: Path, ours: dict, C: Polytope, repeats: int, limit_s: float,
               budget_s: float, projections: tuple[str | None, ...] = PEER_PROJECTIONS) -> dict:
    """Peer timings for one system file, checked against our results."""
    out: dict = {}
    rci = run_peer("rci", path, None, None, repeats, limit_s, budget_s)
    out["peer_rci_s"] = rci.median_s
    out["peer_rci_runs_s"] = rci.runs_s
    out["peer_rci_error"] = rci.error
    out["peer_rci_note"] = rci.note
    s = rci.summary or {}
    out["peer_rci_status"] = s.get("status")
    out["peer_facets"] = s.get("facets")
    out["peer_volume"] = s.get("volume")
    C_peer = None
    same = None
    if rci.error is None and s.get("H") is not None:
        C_peer = (np.asarray(s["H"]), np.asarray(s["h"]))
        same = bool(Polytope(*C_peer).equals(C))
    out["peer_set_equals_ours"] = same
    if C_peer is None:  # no peer C∞: run the peer's Algorithm 1 on ours
        C_peer = (C.H.copy(), C.h.copy())
        out["peer_alpha_on"] = "our C∞ (the peer's RCI iteration gave none)"
    else:
        out["peer_alpha_on"] = "peer C∞"
    # polytope.projection's automatic choice first; Fourier-Motzkin if that fails or hangs.
    attempts = []
    for solver in projections:
        log(f"  peer alpha: projection solver {solver or 'auto'}")
        al = run_peer("alpha", path, C_peer, solver, repeats, limit_s, budget_s)
        attempts.append({"solver": solver or "auto", "median_s": al.median_s,
                         "error": al.error})
        if al.error is None:
            break
    out["peer_alpha_attempts"] = attempts
    out["peer_projection"] = attempts[-1]["solver"] if al.error is None else None
    out["peer_alpha_s"] = al.median_s
    out["peer_alpha_runs_s"] = al.runs_s
    out["peer_alpha_error"] = al.error
    out["peer_alpha_note"] = al.note
    out["peer_alpha"] = al.summary["alpha"] if al.error is None and al.summary else None
    out["peer_per_j"] = al.summary["table"] if al.error is None and al.summary else None
    vol_ok = (out["peer_volume"] is not None and ours["volume"] is not None
              and abs(out["peer_volume"] - ours["volume"]) <= VOLUME_RTOL * ours["volume"])
    out["peer_matches_ours"] = {
        "facets": out["peer_facets"] == ours["facets"] if out["peer_facets"] else None,
        "volume": vol_ok if out["peer_volume"] is not None else None,
        "set_equal": same,
        "alpha": out["peer_alpha"] == ours["alpha"] if out["peer_alpha"] is not None else None,
    }
    return out


# ----- driver -----------------------------------------------------------------------------
def ratio_or_none(num: float | None, den: float | None) -> float | None:
    """``num / den`` or None when either is missing."""
    return None if num is None or den is None or den == 0 else num / den


def bench_case(name: str, repeats: int, limit_s: float, budget_s: float,
               large_repeats: int = 1, projection_budget_s: float = 60.0) -> dict:
    """All figures for one system file."""
    path = CONFIGS[name]
    system = load_system(path)
    log(f"{name} ({path.relative_to(REPO)}): n={system.n}, m={system.m}, p={system.p}")
    large = name in LARGE_TARGETS_S
    if large:
        repeats = large_repeats
        ours, C = bench_ours_large(path, repeats, projection_budget_s)
    else:
        ours, C = bench_ours(path, repeats)
    ours.update(n=system.n, m=system.m, p=system.p)
    log(f"  ours: rci {ours['rci_s']:.4f} s, alpha {ours['alpha']} (vertex "
        f"{ours['alpha_vertex_s']:.4f} s, projection {fmt(ours['alpha_projection_s'], 's')})")
    peer = bench_peer(path, ours, C, repeats, limit_s, budget_s,
                      PEER_PROJECTIONS_LARGE if large else PEER_PROJECTIONS)
    out = {"config": str(path.relative_to(REPO)), **ours, **peer}
    out["speedup_rci"] = ratio_or_none(out["peer_rci_s"], out["rci_s"])
    out["speedup_alpha"] = ratio_or_none(out["peer_alpha_s"], out["alpha_vertex_s"])
    if large:
        total = out["rci_s"] + out["alpha_vertex_s"]
        peer_total = (None if out["peer_rci_s"] is None or out["peer_alpha_s"] is None
                      else out["peer_rci_s"] + out["peer_alpha_s"])
        out["rci_plus_alpha_s"] = total
        out["peer_rci_plus_alpha_s"] = peer_total
        out["speedup_total"] = ratio_or_none(peer_total, total)
        sr, sa = out["speedup_rci"], out["speedup_alpha"]
        out["targets"] = {
            f"rci_plus_alpha_le_{LARGE_TARGETS_S[name]:g}s": bool(
                total <= LARGE_TARGETS_S[name]),
            "certificate_passed": out["certificate_passed"],
            f"speedup_rci_ge_{LARGE_SPEEDUP:g}_where_peer_finishes":
                None if sr is None else bool(sr >= LARGE_SPEEDUP),
            f"speedup_alpha_ge_{LARGE_SPEEDUP:g}_where_peer_finishes":
                None if sa is None else bool(sa >= LARGE_SPEEDUP),
        }
        out["target_under_0_1s"] = None
        return out
    out["target_under_0_1s"] = bool(out["rci_s"] + out["alpha_vertex_s"] < 0.1)
    sr, sa, r3 = out["speedup_rci"], out["speedup_alpha"], out["ratio_j3"]
    out["targets"] = {
        "ours_rci_plus_alpha_under_0_1s": out["target_under_0_1s"],
        "speedup_rci_ge_5": None if sr is None else bool(sr >= 5),
        "speedup_alpha_ge_5": None if sa is None else bool(sa >= 5),
        "vertex_ge_10x_projection_at_j3": None if r3 is None else bool(r3 >= 10),
    }
    return out


def meta(repeats: int, limit_s: float, budget_s: float, clock_name: str) -> dict:
    """Environment and settings of the run."""
    import polytope

    def git(*args: str) -> str | None:
        try:
            return subprocess.run(["git", "-C", str(REPO), *args], capture_output=True,
                                  text=True, check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return None

    dirty = git("status", "--porcelain", "--", "offline/src")
    return {
        "statistic": f"median of {repeats} runs after 1 warm-up run, same process "
                     "(peer: forked child process)",
        "clock": {"wall": "wall time (time.perf_counter)",
                  "cpu": "CPU time of the timing process (time.process_time)"}[clock_name],
        "repeats": repeats, "peer_time_limit_s": limit_s, "peer_budget_s": budget_s,
        "git_commit": git("rev-parse", "--short", "HEAD"),
        "library_uncommitted_changes": None if dirty is None else bool(dirty),
        "python": platform.python_version(), "numpy": np.__version__,
        "scipy": scipy.__version__, "polytope": polytope.__version__,
        "lp_solver": SOLVER_NAME,
        "peer_lp_solver": "scipy.optimize.linprog (default method; cvxopt/GLPK not installed)"
        if "glpk" not in polytope.solvers.installed_solvers else "cvxopt.glpk",
        "cpu": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
        "load_average_1_5_15": list(os.getloadavg()),
    }


def fmt(v: Any, unit: str = "") -> str:
    """One table cell."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        if unit == "s":
            return f"{v * 1e3:.2f} ms" if v < 1 else f"{v:.3f} s"
        return f"{v:.3g}" if unit == "x" else f"{v:.6g}"
    return str(v)


TABLE_ROWS = [
    ("rci_s", "s"), ("alpha_vertex_s", "s"), ("alpha_projection_s", "s"), ("ratio", "x"),
    ("vertex_j3_s", "s"), ("projection_j3_s", "s"), ("ratio_j3", "x"),
    ("peer_rci_s", "s"), ("peer_alpha_s", "s"), ("speedup_rci", "x"),
    ("speedup_alpha", "x"), ("rci_iterations", ""), ("facets", ""), ("peer_facets", ""),
    ("vertices", ""), ("volume", ""), ("peer_volume", ""), ("peer_set_equals_ours", ""),
    ("alpha", ""), ("alpha_projection", ""), ("peer_alpha", ""), ("peer_projection", ""),
    ("target_under_0_1s", ""), ("rci_plus_alpha_s", "s"), ("peer_rci_plus_alpha_s", "s"),
    ("speedup_total", "x"), ("certificate_passed", ""),
    ("projection_cross_checked_up_to_j", ""),
]


def print_table(results: dict[str, dict]) -> None:
    """Human-readable table, one column per system."""
    names = list(results)
    w = 22
    print(f"{'':24}" + "".join(f"{n:>{w}}" for n in names))
    for key, unit in TABLE_ROWS:
        print(f"{key:24}" + "".join(f"{fmt(results[n].get(key), unit):>{w}}" for n in names))
    for n in names:
        r = results[n]
        print(f"\n{n}: per horizon j (ours)   vertex      projection   ratio")
        for row in r["per_j"]:
            print(f"  j={row['j']:<2}  {fmt(row['vertex_s'], 's'):>22} "
                  f"{fmt(row['projection_s'], 's'):>12} {row['ratio']:>8.3g}")
        if r.get("peer_per_j"):
            print(f"{n}: peer Algorithm 1 per j: " + ", ".join(
                f"j={t['j']} {t['method']} {fmt(t['s'], 's')}"
                f"{' (empty)' if t['empty'] else ''}" for t in r["peer_per_j"]))
        for a in r.get("peer_alpha_attempts", []):
            print(f"{n}: peer alpha with projection {a['solver']}: "
                  f"{fmt(a['median_s'], 's')}{' - ' + a['error'] if a['error'] else ''}")
        for k in ("peer_rci_error", "peer_alpha_error", "peer_rci_note", "peer_alpha_note"):
            if r.get(k):
                print(f"{n}: {k}: {r[k]}")
        print(f"{n}: targets: {r['targets']}")


def profile_paper(name: str = "paper") -> None:
    """Profile max_rci + safe_time(vertex) (after a warm-up run), and call counts.

    The counts come from counting wrappers around ``solve_lp`` / ``solve_lp_family`` (as
    the library's modules call them) and Qhull's ``HalfspaceIntersection`` / ``ConvexHull`` (as
    ``aps_offline.polytope`` calls them), installed with ``unittest.mock.patch`` for the
    profiled run only; the library is not modified.
    """
    from unittest import mock

    import aps_offline.polytope as poly_mod
    import scipy.spatial

    path = CONFIGS[name]

    def work(s: System) -> None:
        safe_time(s, max_rci(s).set, "vertex")

    work(load_system(path))
    system = load_system(path)  # outside the profile, as in the timings
    import aps_offline.invariant as inv_mod
    import aps_offline.safe_time as st_mod

    targets = {"solve_lp (HiGHS), from polytope": (poly_mod, "solve_lp"),
               "solve_lp (HiGHS), from safe_time": (st_mod, "solve_lp"),
               "solve_lp_family (HiGHS, hot-started), from safe_time":
                   (st_mod, "solve_lp_family"),
               "solve_lp_family (HiGHS, hot-started), from invariant":
                   (inv_mod, "solve_lp_family"),
               "HalfspaceIntersection (Qhull)": (scipy.spatial, "HalfspaceIntersection"),
               "ConvexHull (Qhull)": (scipy.spatial, "ConvexHull")}
    counts = dict.fromkeys(targets, 0)

    def counting(label: str, orig: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*a: Any, **k: Any) -> Any:
            counts[label] += 1
            return orig(*a, **k)
        return wrapper

    patches = [mock.patch.object(mod, attr, counting(label, getattr(mod, attr)))
               for label, (mod, attr) in targets.items()]
    for pt in patches:
        pt.start()
    prof = cProfile.Profile()
    try:
        t0 = time.perf_counter()
        prof.enable()
        work(system)
        prof.disable()
        wall = time.perf_counter() - t0
    finally:
        for pt in patches:
            pt.stop()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(15)
    print(f"max_rci + safe_time(vertex) on {path.name}: {wall:.4f} s under cProfile")
    print(buf.getvalue())
    print("calls in one max_rci + safe_time(vertex):")
    for label, c in counts.items():
        print(f"  {label}: {c}")


def _cpu_with_children() -> float:
    """CPU seconds of this process and of its finished (forked) children."""
    import resource

    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per figure (median)")
    ap.add_argument("--peer-time-limit", type=float, default=20.0,
                    help="seconds allowed for one run of a peer task (default 20)")
    ap.add_argument("--peer-budget", type=float, default=40.0,
                    help="seconds after which a peer task stops starting new runs (default 40)")
    ap.add_argument("--clock", choices=list(CLOCKS), default="wall",
                    help="wall time (default) or this process's CPU time, less sensitive to "
                         "other load on the machine")
    ap.add_argument("--large-repeats", type=int, default=1,
                    help="timed runs per figure for the large cases chain6, chain8 (default 1)")
    ap.add_argument("--projection-budget", type=float, default=5.0,
                    help="seconds for the projection cross-check of the large cases (default "
                         "5, as aps-offline's --cross-check-budget)")
    ap.add_argument("--cases", default="paper,six_state,chain6,chain8",
                    help="comma-separated subset of: " + ", ".join(CONFIGS))
    ap.add_argument("--profile", action="store_true",
                    help="print a cProfile of max_rci + safe_time (vertex) on the first of "
                         "--cases and exit")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CONFIGS]
    if bad or not cases:
        ap.error(f"unknown case(s): {', '.join(bad)}")
    _clock[0] = CLOCKS[args.clock]
    if args.profile:
        profile_paper(cases[0])
        return 0
    t_start = time.perf_counter()
    results = {c: bench_case(c, args.repeats, args.peer_time_limit, args.peer_budget,
                             args.large_repeats, args.projection_budget)
               for c in cases}
    info = meta(args.repeats, args.peer_time_limit, args.peer_budget, args.clock)
    info["bench_wall_s"] = time.perf_counter() - t_start
    info["bench_cpu_s_self_and_children"] = _cpu_with_children()
    if args.json:
        doc: dict = {"meta": info}
        if "paper" in results:
            doc.update(results["paper"])
        doc.update({c: r for c, r in results.items() if c != "paper"})
        print(json.dumps(doc, indent=2))
    else:
        print(f"# bench wall time {info['bench_wall_s']:.1f} s (CPU incl. forked children "
              f"{info['bench_cpu_s_self_and_children']:.1f} s)")
        print(f"# {info['statistic']}; clock: {info['clock']}; load average "
              + " ".join(f"{x:.2f}" for x in info["load_average_1_5_15"])
              + f" on {info['cpu_count']} CPUs; library at {info['git_commit']}"
              + (" + uncommitted changes" if info["library_uncommitted_changes"] else ""))
        print_table(results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
