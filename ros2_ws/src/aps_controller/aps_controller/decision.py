"""The controller's decision, in one place: what to inject and when to listen next.

At a transmission at step t with measured state x:

1. **Inside C∞?** If not (a disturbance outside W, model error, an attack), raise a safety
   event and plan with softened state constraints; the next transmission is t + 1, and
   self-triggering resumes once a measurement is back inside C∞.
2. **Horizon τ** from the policy: ``periodic`` 1; ``self-triggered`` α; ``schedule`` the gap to
   the next entry of a validated schedule; ``adaptive`` τ(x) = max{j : x in X_j} (capped);
   ``loss-tolerant`` α - 1, so that one lost transmission retried a step later still lands
   inside α, and each schedule sent twice (a lost schedule cannot be retried: nothing tells
   the controller it was lost).
3. **Inputs** u_t..u_{t+k-1}, k = max(τ, α) + tail: the robust open-loop problem (eq. (8))

       minimize   sum_k ||C x̄_k||² + rho ||u_k||²   (x̄: nominal prediction, w = min of W)
       subject to F x + G û <= g   (x_1..x_k in C∞ for every w in W; û in U; tail rows soft)

   a cvxpy QP built once per horizon with x as a Parameter (DPP), compiled once to
   Clarabel's standard form, and re-solved by Clarabel for each measured state. The compiled
   form can be kept on disk (:mod:`aps_controller.qp_cache`, keyed by the content hash of
   the problem's data), so that a later start needs neither cvxpy nor its compile.

The math (C∞, α, τ(x), F/G/g, prediction matrices) comes from ``aps_offline``; this module only
chooses among its feasible sequences.

The clinical controller (per-patient designs, steps 4-7) is
:mod:`aps_controller.clinical_decision`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from aps_common.policy import PAPER_POLICIES
from aps_offline.polytope import DEFAULT_RTOL, Polytope
from aps_offline.prediction import prediction_matrices
from aps_offline.safe_time import open_loop_constraints, tau
from aps_offline.schedule import ScheduleError, extend_schedule, validate_schedule
from aps_offline.system import System

from . import qp_cache
from .qp_cache import CompiledQP

if TYPE_CHECKING:  # cvxpy is imported only to compile a QP the cache does not hold
    import cvxpy as cp

POLICIES = PAPER_POLICIES  # aps_common.policy: one list for the node, aps-run and studies
#: Weight of the constraint-violation slack when the state is outside C∞ (per mg/dL).
SOFT_PENALTY = 1e4


@dataclass(frozen=True)
class Decision:
    """What the controller sends after a transmission at ``step``.

    ``inputs`` has shape (k, m), k = max(horizon, α) + tail (tail 0 by default): u at steps
    step .. step+k-1 in model units, one open-loop plan, robust for its first max(horizon, α)
    steps, best effort after; the next transmission is at ``step + horizon``.
    ``status``: ``optimal``, ``fallback-lp`` (QP failed, τ(x)'s LP sequence used) or
    ``outside`` (state outside C∞, softened plan); the clinical controller
    (:mod:`aps_controller.clinical_decision`) adds ``solver-failed`` (outside C∞ and no
    solver found a plan: zeros), ``plgs`` (predictive low-glucose suspend) and
    ``no-high-temp`` (no temp basal above basal in a low).
    """

    step: int
    inputs: np.ndarray
    horizon: int
    next_transmission_step: int
    inside_invariant: bool
    status: str
    solve_time_s: float
    copies: int = 1  # identical schedules to send (see Controller.schedule_copies)


def _compile(prob: cp.Problem, x0: cp.Parameter, u: cp.Variable) -> CompiledQP:
    """Canonicalize ``prob`` once per parameter basis vector.

    cvxpy's DPP canonicalization makes the solver data an affine function of the parameters,
    so evaluating it at x0 = 0 and x0 = e_i gives that function exactly; every later solve
    is then one Clarabel call with no cvxpy overhead (about 1 ms less per decision).
    """
    import cvxpy as cp
    import scipy.sparse as sp
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import dims_to_solver_cones

    n = x0.shape[0]

    def data_at(x: np.ndarray) -> dict:
        x0.value = x
        data = prob.get_problem_data(cp.CLARABEL)[0]  # cvxpy reuses this dict: copy
        return {k: v.copy() if hasattr(v, "copy") else v for k, v in data.items()}

    d0 = data_at(np.zeros(n))
    cols_c, cols_b = [], []
    for i in range(n):
        di = data_at(np.eye(n)[i])
        cols_c.append(di["c"] - d0["c"])
        cols_b.append(di["b"] - d0["b"])
    _, _, inv = prob.get_problem_data(cp.CLARABEL)
    # The last reduction with variable offsets (cone matrix stuffing) lays out the solver's z.
    offsets = [i.var_offsets for i in inv if hasattr(i, "var_offsets")][-1]
    off = offsets[u.id]
    # Clarabel takes the upper triangle of P (as cvxpy's own Clarabel interface passes it).
    P = sp.triu(d0["P"]).tocsc()
    return CompiledQP(P, d0["A"].tocsc(), dims_to_solver_cones(d0["dims"]), d0["c"],
                     np.column_stack(cols_c), d0["b"], np.column_stack(cols_b),
                     slice(off, off + u.size))


class RobustPlanner:
    """Parametrized robust open-loop QPs, one per horizon, built once with cvxpy and
    re-solved with Clarabel for each measured state."""

    def __init__(self, system: System, C: Polytope, rho: float = 1e-2,
                 w_nominal: np.ndarray | None = None, cache_dir: Path | None = None) -> None:
        import clarabel

        #: Where compiled QPs are kept across processes (:mod:`aps_controller.qp_cache`);
        #: None: compile every QP in this process.
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.cache_hits = 0

        self.system, self.C, self.rho = system, C.minimal(), float(rho)
        if w_nominal is None:
            # No meal announced: predict with the smallest disturbance (the robust constraints
            # still cover every w in W; this only shapes the cost).
            w_nominal = system.W.vertices().min(axis=0)
        self.w_nominal = np.asarray(w_nominal, dtype=float)
        self._problems: dict[tuple[int, bool], tuple[cp.Problem, cp.Parameter, cp.Variable]] = {}
        self._compiled: dict[tuple[int, int], CompiledQP] = {}
        self._settings = clarabel.DefaultSettings()
        self._settings.verbose = False

    def problem(self, j: int, hard_steps: int | None = None
                ) -> tuple[cp.Problem, cp.Parameter, cp.Variable]:
        """The cvxpy problem of horizon ``j`` whose first ``hard_steps`` (default all) state
        constraints are hard, the rest softened (built on first use): (problem, x0, u)."""
        key = (j, j if hard_steps is None else hard_steps)
        if key not in self._problems:
            self._problems[key] = self._build(*key)
        return self._problems[key]

    def _data(self, j: int) -> tuple:
        """What the QP of horizon ``j`` is built from: (eq. (8) rows, prediction matrices,
        stacked output matrix, nominal disturbance sequence)."""
        s = self.system
        return (open_loop_constraints(s, self.C, j), prediction_matrices(s, j),
                np.kron(np.eye(j), s.C), np.tile(self.w_nominal, j))

    def cache_key(self, j: int, hard_steps: int) -> str:
        """The content hash the compiled QP (j, hard_steps) is cached under."""
        olc, pred, Cbig, w_hat = self._data(j)
        return qp_cache.qp_key(
            {"F": olc.F, "G": olc.G, "g": olc.g, "Phi": pred.Phi, "Gamma": pred.Gamma,
             "Psi": pred.Psi, "Cbig": Cbig, "w_hat": w_hat},
            j=j, hard_steps=hard_steps, n_state_rows=olc.n_state_rows, rho=self.rho,
            n=self.system.n, m=self.system.m, soft_penalty=SOFT_PENALTY)

    def _build(self, j: int, hard_steps: int) -> tuple[cp.Problem, cp.Parameter, cp.Variable]:
        import cvxpy as cp

        s = self.system
        olc, pred, Cbig, w_hat = self._data(j)
        x0 = cp.Parameter(s.n, name="x0")
        u = cp.Variable(j * s.m, name="u")
        y = Cbig @ pred.Phi @ x0 + Cbig @ pred.Gamma @ u + Cbig @ pred.Psi @ w_hat
        cost = cp.sum_squares(y) + self.rho * cp.sum_squares(u)
        ns = olc.n_state_rows
        nh = ns // j * hard_steps  # rows of x_1..x_hard_steps
        # Input rows are always hard: the pump never gets an input outside U.
        cons = [olc.G[ns:] @ u <= olc.g[ns:]]
        if nh:
            cons.append(olc.F[:nh] @ x0 + olc.G[:nh] @ u <= olc.g[:nh])
        if nh < ns:
            slack = cp.Variable(ns - nh, nonneg=True)
            cons.append(olc.F[nh:ns] @ x0 + olc.G[nh:ns] @ u <= olc.g[nh:ns] + slack)
            cost = cost + SOFT_PENALTY * cp.sum(slack)
        return cp.Problem(cp.Minimize(cost), cons), x0, u

    def compiled(self, j: int, hard_steps: int) -> CompiledQP:
        """The compiled QP (j, hard_steps): from the on-disk cache when it holds it (no
        cvxpy import), else compiled with cvxpy and stored there."""
        key = self.cache_key(j, hard_steps) if self.cache_dir is not None else None
        if key is not None:
            hit = qp_cache.load(key, self.cache_dir)
            if hit is not None:
                self.cache_hits += 1
                return hit
        c = _compile(*self.problem(j, hard_steps))
        if key is not None:
            qp_cache.store(key, c, self.cache_dir)
        return c

    def plan(self, x: np.ndarray, j: int, hard_steps: int | None = None) -> np.ndarray | None:
        """Inputs (j, m) minimizing the cost with the robust constraints of x_1..x_hard_steps
        hard (default: all j) and those of later steps softened; None if infeasible (never
        when ``hard_steps`` is 0)."""
        import clarabel

        key = (j, j if hard_steps is None else hard_steps)
        if key not in self._compiled:
            self._compiled[key] = self.compiled(*key)
        c = self._compiled[key]
        x = np.asarray(x, dtype=float)
        solver = clarabel.DefaultSolver(c.P, c.c0 + c.Cx @ x, c.A, c.b0 + c.Bx @ x, c.cones,
                                        self._settings)
        res = solver.solve()
        if res.status not in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved):
            return None
        return np.asarray(res.x)[c.u_slice].reshape(j, self.system.m)


class Controller:
    """Self-triggered controller: :meth:`decide` is the whole decision at a transmission."""

    def __init__(self, system: System, C: Polytope, alpha: int, policy: str,
                 schedule: Sequence[int] | None = None, horizon_steps: int = 288,
                 adaptive_max: int | None = None, rho: float = 1e-2,
                 rtol: float = DEFAULT_RTOL, tail_steps: int | None = None,
                 schedule_copies: int | None = None, qp_cache_dir: Path | None = None) -> None:
        if policy not in POLICIES:
            raise ValueError(f"unknown policy {policy!r}; expected one of {', '.join(POLICIES)}")
        if alpha < 1:
            raise ValueError(f"safe time alpha = {alpha}: no self-triggered schedule exists")
        self.system, self.C, self.alpha, self.policy = system, C.minimal(), alpha, policy
        self.rtol = rtol
        self.tail_steps = 0 if tail_steps is None else int(tail_steps)
        self.planner = RobustPlanner(system, self.C, rho, cache_dir=qp_cache_dir)
        self.adaptive_max = adaptive_max or alpha + 2
        self.schedule: list[int] = []
        if policy == "schedule":
            if not schedule:
                raise ScheduleError("policy 'schedule' needs a schedule")
            self.schedule = extend_schedule(validate_schedule(schedule, alpha), horizon_steps + 1)
            validate_schedule(self.schedule, alpha)
        if policy == "loss-tolerant" and alpha < 2:
            raise ValueError("policy 'loss-tolerant' needs alpha >= 2")
        # loss-tolerant sends each schedule twice (two messages, one plan): with a gap of
        # α - 1 a lost schedule leaves the step after the old plan's last input uncovered
        # (no transmission comes before it, and X_{α+1} = ∅ so no longer plan is robust);
        # a second copy makes that a double loss. CGM transmissions are unchanged.
        if schedule_copies is None:
            schedule_copies = 2 if policy == "loss-tolerant" else 1
        if schedule_copies < 1:
            raise ValueError(f"schedule_copies must be >= 1, got {schedule_copies}")
        self.schedule_copies = int(schedule_copies)

    def planned_horizon(self, step: int, x: np.ndarray) -> int:
        """τ for a state inside C∞ measured at ``step``, by policy (always 1..α, or τ(x))."""
        if self.policy == "periodic":
            return 1
        if self.policy == "self-triggered":
            return self.alpha
        if self.policy == "loss-tolerant":
            return self.alpha - 1
        if self.policy == "schedule":
            later = [s for s in self.schedule if s > step]
            return min(later[0] - step, self.alpha) if later else self.alpha
        j, _ = tau(self.system, self.C, x, j_max=self.adaptive_max, rtol=self.rtol)
        return max(j, 1)

    def inside(self, x: np.ndarray) -> bool:
        """Is the measured state in C∞ (tolerance ``rtol`` x scale of C∞)?"""
        return self.C.contains_point(x, self.rtol * 10)

    def decide(self, step: int, x: np.ndarray) -> Decision:
        """The decision after a transmission of state ``x`` at ``step``."""
        t0 = time.perf_counter()
        x = np.asarray(x, dtype=float)
        n_tail = self.tail_steps
        if not self.inside(x):
            # Steer back over α (+ tail) steps with all state constraints softened (one step
            # is too greedy: u reaches glucose only through the model's delays); transmit
            # again at the next step.
            u = self.planner.plan(x, self.alpha + n_tail, hard_steps=0)
            if u is None:  # the soft QP cannot be infeasible; guard against solver failure
                u = np.zeros((self.alpha, self.system.m))
            return Decision(step, u, 1, step + 1, False, "outside", time.perf_counter() - t0,
                            self.schedule_copies)
        j = self.planned_horizon(step, x)
        # Plan (and buffer in the pump) at least α robust inputs even when the next
        # transmission is sooner: a transmission lost and retried a step later still finds
        # inputs of one robust plan. An optional tail of best-effort inputs may follow (state
        # constraints softened: beyond α no open-loop plan is robust for all of C∞); it is off
        # by default because under 30 % loss it did worse than basal on the paper's model.
        n_plan = max(j, self.alpha)
        u = self.planner.plan(x, n_plan + n_tail, hard_steps=n_plan)
        status = "optimal"
        if u is None:
            # Numerical trouble near the boundary: τ(x)'s LP gives a feasible sequence.
            jt, useq = tau(self.system, self.C, x, j_max=n_plan, rtol=self.rtol)
            j = min(j, max(jt, 1))
            u, status = (useq if jt else np.zeros((1, self.system.m))), "fallback-lp"
        return Decision(step, u, j, step + j, True, status, time.perf_counter() - t0,
                        self.schedule_copies)
