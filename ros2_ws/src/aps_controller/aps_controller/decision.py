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

**The clinical controller** (:class:`ClinicalController`, per-patient designs from
``aps-design identify``; robust state z = (e, r), predictor state x̂ of the identified model,
see :mod:`aps_controller.clinical_model`). At a transmission at step t:

4. **Inside C∞?** as in 1., on z (which leaves C∞ only when the residual left W).
5. **Horizon τ** by policy as in 2. (``adaptive``: τ(z) capped at ``adaptive_max``;
   ``fixed-K``: K steps, inside C∞ or not — a timer, :mod:`aps_common.policy`; the robust
   rows then cover max(K, α) steps).
6. **Plan** u_0..u_{N-1} [U/h of temp basal above basal], N = ``horizon_steps`` (default 36,
   3 h; inputs blocked: the first max(τ, α) free, then blocks of ``block`` steps):

       minimize   Σ_k q_hi s_hi,k² + q_lo s_lo,k² + ρ Σ_t u_t²
       subject to ŷ_k = C A^k x̂ + Σ C A^(k-1-i) B u_i      (every 2nd step k = 2..N; x̂ carries
                                                           insulin and carbs on board)
                  lo - s_lo,k <= ŷ_k <= hi + s_hi,k, s >= 0 (glucose zone, default 90-140)
                  F z + G u_0..u_{j-1} <= g               (robust: z_1..z_j in C∞ for every w
                                                           in W, j = max(τ, α); hard inside C∞,
                                                           softened by SOFT_PENALTY outside)
                  u in U                                  (all N steps: never outside U)

   on dense matrices built once per j (slacks s_hi, s_lo and σ >= 0 and u in U as simple
   bounds); each decision only changes the right-hand side. Solver: DAQP (dual active set;
   exact up to rounding, primal tolerance ``DAQP_PRIMAL_TOL`` 1e-9; outside C∞ the softened
   rows are its soft constraints, with a quadratic weight 1/(2 ``DAQP_SOFT_RHO``) = 5e-7 per
   (mg/dL)² next to SOFT_PENALTY), one workspace per j that starts from the active set of its
   previous solve (warm start: median 1-16 iterations by policy, at most ~55, on a
   recorded day's states). If DAQP fails (infeasible, cycling, iteration limit; counted in
   ``solver_fallbacks``), Clarabel (interior point, default tolerances 1e-8) solves the
   same QP; if that fails too,
   τ(z)'s LP gives a robust sequence (status ``fallback-lp``; outside C∞ zeros,
   ``solver-failed``). DAQP's plan equals Clarabel's at 1e-12 tolerances to |Δu| <= ``U_RTOL``
   max(1, |u|) = 1e-6 max(1, |u|) U/h (``tests/test_clinical_solver.py``; Clarabel at its
   default tolerances is off by up to ~5e-4 U/h where the cost is large, e.g. σ's 1e4
   weight outside C∞: its gap tolerance is relative).
7. **Predictive low-glucose suspend** (last line): if ŷ with the plan (step 6's prediction
   matrices) falls below ``plgs_mg_dl`` (80) within ``plgs_steps`` (6 steps, 30 min) and one
   of the first j inputs is above u_min = -basal, those j inputs become the suspension u_min,
   if that sequence satisfies the robust rows (otherwise the QP's plan stays; counted).
   Otherwise, while the filtered glucose now is below ``no_high_temp_mg_dl`` (90), no input of
   the first j exceeds basal (status ``no-high-temp``): insulin given into a low cannot be
   taken back, and a rebound the identified model predicts (e.g. from a long suspension)
   is not a reason to dose (OpenAPS's rule too), again only if the robust rows hold. An input
   within ``u_tol`` = ``U_RTOL`` max(1, |bounds of U|) of a bound counts as on it (a plan
   already suspended is not replaced, whichever solver found it).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from aps_common.policy import base, canonical, fixed_k, guarded
from aps_offline.polytope import DEFAULT_RTOL, Polytope
from aps_offline.prediction import prediction_matrices
from aps_offline.safe_time import open_loop_constraints, safe_time, tau
from aps_offline.schedule import ScheduleError, extend_schedule, validate_schedule
from aps_offline.system import System

from . import qp_cache
from .qp_cache import CompiledQP

if TYPE_CHECKING:  # cvxpy is imported only to compile a QP the cache does not hold
    import cvxpy as cp

POLICIES = ("periodic", "self-triggered", "schedule", "adaptive", "loss-tolerant")
#: Weight of the constraint-violation slack when the state is outside C∞ (per mg/dL).
SOFT_PENALTY = 1e4


@dataclass(frozen=True)
class Decision:
    """What the controller sends after a transmission at ``step``.

    ``inputs`` has shape (k, m), k = max(horizon, α) + tail (tail 0 by default): u at steps
    step .. step+k-1 in model units, one open-loop plan, robust for its first max(horizon, α)
    steps, best effort after; the next transmission is at ``step + horizon``.
    ``status``: ``optimal``, ``fallback-lp`` (QP failed, τ(x)'s LP sequence used) or
    ``outside`` (state outside C∞, softened plan).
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


# ----- the clinical controller ---------------------------------------------------------------

#: Glucose zone [mg/dL], low-glucose suspend threshold and look-ahead.
ZONE_MG_DL = (90.0, 140.0)
PLGS_MG_DL = 80.0
PLGS_STEPS = 6
#: Below this filtered glucose [mg/dL] no temp basal above basal (step 7).
NO_HIGH_TEMP_MG_DL = 90.0


@dataclass(frozen=True)
class ClinicalSettings:
    """Tuning of :class:`ClinicalController` (weights per (mg/dL)² and per (U/h)²)."""

    horizon_steps: int = 36
    block: int = 6
    zone_mg_dl: tuple[float, float] = ZONE_MG_DL
    q_hi: float = 1.0
    q_lo: float = 20.0
    rho: float = 200.0
    plgs_mg_dl: float = PLGS_MG_DL
    plgs_steps: int = PLGS_STEPS
    no_high_temp_mg_dl: float = NO_HIGH_TEMP_MG_DL
    adaptive_max: int = 12
    #: The guard's sensor error bound v [mg/dL] (``+guard`` policies): the tube keeps the
    #: CGM inside [70 + v, 250 - v] (the design's band shrunk by v), so that a BG outside the
    #: band with |CGM - BG| <= v leaves the tube. Default: the 99 % quantile of |CGM - BG| of
    #: simglucose's GuardianRT noise model, 35.4 mg/dL (``tools/sensor_bound.py`` measures
    #: it on 100 000 samples of a seed no study uses).
    guard_sensor_mg_dl: float = 35.4


#: Solvers of the clinical QP (step 6): DAQP, or Clarabel alone (the reference the tests
#: compare DAQP with; Clarabel is DAQP's fallback either way).
CLINICAL_SOLVERS = ("daqp", "clarabel")
#: DAQP's primal feasibility tolerance on the clinical QP: a row or bound counts as satisfied
#: when violated by at most this (mg/dL on the zone and robust rows, U/h on the input bounds;
#: DAQP's default is 1e-6).
DAQP_PRIMAL_TOL = 1e-9
#: Tolerance of the clinical plan relative to max(1, |bound of U|) [U/h]: the solvers agree to
#: it (tests/test_clinical_solver.py), and step 7 takes an input that close to a bound as on it.
U_RTOL = 1e-6
#: Outside C∞ DAQP penalizes the softened rows' violation σ [mg/dL] by SOFT_PENALTY σ +
#: σ² / (2 DAQP_SOFT_RHO): the quadratic term (DAQP's soft constraints need one) changes the
#: penalty's slope by σ / DAQP_SOFT_RHO, 1e-10 of SOFT_PENALTY per mg/dL of violation (larger
#: values make DAQP's factorization ill-conditioned: 1e9 already costs accuracy).
DAQP_SOFT_RHO = 1e6
#: DAQP's infinity: a bound at or beyond it is absent.
_DAQP_INF = 1e30


@dataclass(frozen=True)
class _ClinicalQP:
    """The QP of one horizon j (step 6) in v = (blocked inputs [nv], s_hi, s_lo [ny each],
    σ [robust rows; outside C∞ only]):

        minimize ½ vᵀ H v + qᵀ v   subject to   lb <= v <= ub,   M v <= d0 + D p,

    p = (x̂, bolus as U/h, carbs, z): a decision changes only the right-hand side."""

    H: np.ndarray
    q: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    M: np.ndarray
    d0: np.ndarray
    D: np.ndarray
    T: np.ndarray
    nv: int
    F: np.ndarray
    G: np.ndarray
    g: np.ndarray

    def rhs(self, z: np.ndarray, xhat: np.ndarray,
            known0: tuple[float, float] | np.ndarray) -> np.ndarray:
        """d0 + D p for a decision's (z, x̂, known inputs of step 0)."""
        return self.d0 + self.D @ np.concatenate((xhat, known0, z))

    def clarabel_data(self) -> tuple:
        """(P upper triangle, A, b of the bound rows): the same QP as Clarabel's
        ``A v + s = b, s >= 0``, b = (d0 + D p, bounds)."""
        import scipy.sparse as sp

        n = self.H.shape[0]
        hi, lo = np.isfinite(self.ub), np.isfinite(self.lb)
        eye = np.eye(n)
        A = np.vstack([self.M, eye[hi], -eye[lo]])
        return (sp.triu(sp.csc_matrix(self.H)).tocsc(), sp.csc_matrix(A),
                np.concatenate([self.ub[hi], -self.lb[lo]]))


class _DaqpQP:
    """A DAQP workspace for one :class:`_ClinicalQP`, set up once; each :meth:`solve` changes
    the right-hand side and starts from the active set of the previous solve (warm start).

    The softened QP's σ (a linear cost only: its Hessian would be singular) are no variables
    here: their rows are DAQP soft constraints, penalized by the same linear weight plus
    σ² / (2 ``DAQP_SOFT_RHO``) (DAQP needs a quadratic weight), and :meth:`solve` returns σ
    as the rows' violation."""

    def __init__(self, qp: _ClinicalQP) -> None:
        import daqp

        soft = qp.q > 0  # σ: the only variables with a linear cost, the last ones
        self.n = n = int(np.count_nonzero(~soft))
        self.ns = ns = qp.q.size - n
        self.M_soft = qp.M[qp.M.shape[0] - ns:, :n]
        self.bu = np.concatenate([np.minimum(qp.ub[:n], _DAQP_INF), qp.d0])
        bl = np.concatenate([np.maximum(qp.lb[:n], -_DAQP_INF), np.full(qp.d0.size, -_DAQP_INF)])
        #: No constraint active (a cold start), the soft rows flagged (DAQP's sense 8).
        self.cold = np.zeros(self.bu.size, dtype=np.intc)
        self.cold[self.bu.size - ns:] = 8
        self.model = daqp.Model()
        self.model.settings = {"primal_tol": DAQP_PRIMAL_TOL}
        exitflag, _ = self.model.setup(qp.H[:n, :n], qp.q[:n], qp.M[:, :n], self.bu.copy(), bl,
                                       self.cold.copy())
        if exitflag < 0:
            raise RuntimeError(f"DAQP setup of the clinical QP failed (exit flag {exitflag})")
        if ns:
            rho = np.full(self.bu.size, DAQP_SOFT_RHO)
            w = np.zeros(self.bu.size)
            w[self.bu.size - ns:] = qp.q[n:]
            self.model.soft_weights(rho_u=rho, w_u=w)

    def solve(self, d: np.ndarray) -> np.ndarray | None:
        """The minimizer (all of the QP's variables, σ included) for right-hand side ``d``, or
        None (DAQP did not report optimal: infeasible, cycling, iteration limit; the next
        solve then starts cold)."""
        self.bu[self.bu.size - d.size:] = d
        if self.model.update(bupper=self.bu) >= 0:
            x, _, exitflag, _ = self.model.solve()
            if exitflag in (1, 2):  # 2: optimal, some soft rows violated
                if not self.ns:
                    return x
                sigma = np.maximum(self.M_soft @ x - d[d.size - self.ns:], 0.0)
                return np.concatenate([x, sigma])
        self.model.update(sense=self.cold)
        return None


class ClinicalController:
    """The clinical decision around the paper's guarantee (steps 4-7 of the module docstring).

    ``solver``: ``daqp`` (default; Clarabel when DAQP fails, counted in ``solver_fallbacks``)
    or ``clarabel`` (the interior-point reference)."""

    def __init__(self, design, C: Polytope, alpha: int, policy: str,
                 settings: ClinicalSettings | None = None, rtol: float = DEFAULT_RTOL,
                 solver: str = "daqp") -> None:
        policy = canonical(policy)  # ValueError for an unknown one; fixed-1 is periodic
        if alpha < 1:
            raise ValueError(f"safe time alpha = {alpha}: no self-triggered schedule exists")
        if solver not in CLINICAL_SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; expected one of "
                             f"{', '.join(CLINICAL_SOLVERS)}")
        self.des, self.system = design, design.system()
        self.C, self.alpha, self.policy, self.rtol = C.minimal(), int(alpha), policy, rtol
        #: K of a fixed-K policy (a timer whatever the state), else None (periodic: 1).
        self.fixed = fixed_k(policy) if policy != "periodic" else None
        #: The CGM-side guard (``+guard``): tubes with each plan, the reachable set's sleep
        #: outside C∞; ``kind`` is the policy without it.
        self.guard, self.kind = guarded(policy), base(policy)
        self.band = tuple(float(v) for v in design.doc.get("design", {}).get(
            "band_mg_dl", (70.0, 250.0)))
        Hc, hc = self.C.H, self.C.h
        self._C_rows = (Hc[:, 0], Hc[:, 1], hc)
        self._olc: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.cfg = settings or ClinicalSettings()
        self.solver = solver
        self.Ap, self.Bp, self.Cp = design.predictor_matrices()
        V = self.system.U.vertices()
        self.u_min, self.u_max = float(V.min()), float(V.max())
        #: Step 7 takes an input within this of a bound [U/h] as at the bound (the QP's
        #: solution is exact to about U_RTOL, not to the last bit: an interior-point
        #: solution stays ~1e-10 inside a bound it is on).
        self.u_tol = U_RTOL * max(1.0, abs(self.u_min), abs(self.u_max))
        self._qp: dict[tuple[int, bool], _ClinicalQP] = {}
        self._daqp: dict[tuple[int, bool], _DaqpQP] = {}
        self._clarabel: dict[tuple[int, bool], tuple] = {}
        self._pred: tuple[np.ndarray, np.ndarray] | None = None
        self._prediction(max(self.cfg.horizon_steps, self.cfg.plgs_steps))
        self.plgs_count = 0
        self.plgs_blocked = 0
        #: Decisions whose DAQP solve failed and Clarabel solved (or tried) instead.
        self.solver_fallbacks = 0
        import clarabel

        self._settings = clarabel.DefaultSettings()
        self._settings.verbose = False
        #: The largest j <= adaptive_max with X_j = C∞ (vertex test, aps_offline.safe_time):
        #: τ(z) is at least that for every z in C∞, so no LP is needed up to it — for the
        #: identified designs X_12 = C∞ and τ(z) costs one containment test.
        self.alpha_all = self.alpha
        if self.kind == "adaptive":
            st = safe_time(self.system, self.C, j_max=max(self.alpha, self.cfg.adaptive_max),
                           rtol=rtol)
            self.alpha_all = max(self.alpha, st.alpha)
        # Build every QP this policy can need once, before the first decision.
        js = range(self.alpha, max(self.alpha, self.cfg.adaptive_max) + 1) \
            if self.kind == "adaptive" else [max(self.alpha, self.fixed or 1)]
        for j in js:
            self._add_qp((j, True))
        self._add_qp((js[-1] if self.fixed else self.alpha, False))

    # -- horizon ----------------------------------------------------------------------------
    def inside(self, z: np.ndarray) -> bool:
        """Is the robust state in C∞ (tolerance 10 rtol x scale of C∞)?"""
        return self.C.contains_point(z, self.rtol * 10)

    def planned_horizon(self, z: np.ndarray) -> int:
        """τ by policy for a state inside C∞."""
        if self.policy == "periodic":
            return 1
        if self.fixed is not None:
            return self.fixed
        if self.kind == "self-triggered":
            return self.alpha
        if self.alpha_all >= self.cfg.adaptive_max:
            return self.cfg.adaptive_max  # X_j = C∞ up to the cap: τ(z) is the cap
        j, _ = tau(self.system, self.C, z, j_max=self.cfg.adaptive_max, rtol=self.rtol)
        return max(j, 1)

    # -- prediction -------------------------------------------------------------------------
    def _prediction(self, L: int) -> tuple[np.ndarray, np.ndarray]:
        """(Yx, Yu) of steps 1..L (at least L rows): ŷ_k - Gb = Yx[k-1] (x̂, bolus as U/h,
        carbs of step 0) + Yu[k-1] u, u = the temp-basal deviations of steps 0..L-1. The one
        prediction both the QP (step 6) and PLGS (step 7) use."""
        if self._pred is None or self._pred[0].shape[0] < L:
            n = self.Ap.shape[0]
            Apow = [np.eye(n)]
            for _ in range(L):
                Apow.append(self.Ap @ Apow[-1])
            CAB = [self.Cp @ Apow[k] @ self.Bp for k in range(L)]  # C A^k B, (1, 2)
            Yx = np.vstack([np.hstack([self.Cp @ Apow[k], CAB[k - 1]]) for k in range(1, L + 1)])
            Yu = np.zeros((L, L))
            for r in range(L):  # step k = r + 1: C A^(k-1-i) B_u u_i
                for i in range(r + 1):
                    Yu[r, i] = CAB[r - i][0, 0]
            self._pred = (Yx, Yu)
        return self._pred

    def predicted(self, xhat: np.ndarray, u: np.ndarray,
                  known0: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Predicted glucose [mg/dL] at steps 1..len(u) for the plan u (U/h above basal)."""
        L = len(u)
        Yx, Yu = self._prediction(L)
        return (self.des.gb + Yx[:L] @ np.concatenate((xhat, known0))
                + Yu[:L, :L] @ np.asarray(u, dtype=float))

    # -- the QP -----------------------------------------------------------------------------
    def _add_qp(self, key: tuple[int, bool]) -> None:
        self._qp[key] = qp = self._build(*key)
        if self.solver == "daqp":
            self._daqp[key] = _DaqpQP(qp)

    def _build(self, j: int, hard: bool) -> _ClinicalQP:
        cfg, N = self.cfg, self.cfg.horizon_steps
        # Input blocking: the first j inputs free, then blocks of cfg.block steps.
        cols: list[np.ndarray] = []
        for i in range(j):
            c = np.zeros(N)
            c[i] = 1.0
            cols.append(c)
        for s0 in range(j, N, cfg.block):
            c = np.zeros(N)
            c[s0:s0 + cfg.block] = 1.0
            cols.append(c)
        T = np.column_stack(cols)
        nv = T.shape[1]
        rows = np.arange(2, N + 1, 2) - 1  # every 2nd step k = 2..N
        Yx_all, Yu_all = self._prediction(N)
        Yx, YuT = Yx_all[rows], Yu_all[rows, :N] @ T
        ny, nth = rows.size, Yx.shape[1]
        olc = open_loop_constraints(self.system, self.C, j)
        ns = olc.n_state_rows
        F, G, g = olc.F[:ns], olc.G[:ns], olc.g[:ns]
        Gt = G @ T[:j]
        nr = Gt.shape[0]
        nsig = 0 if hard else nr
        nz = nv + 2 * ny + nsig
        lo, hi = (v - self.des.gb for v in cfg.zone_mg_dl)
        I_y, Z_y = np.eye(ny), np.zeros((ny, ny))
        # ŷ - s_hi <= hi and -ŷ - s_lo <= -lo with ŷ = Yx (x̂, known0) + YuT v; robust rows
        # F z + G u <= g, softened by σ >= 0 when outside C∞.
        M = np.vstack([
            np.hstack([YuT, -I_y, Z_y, np.zeros((ny, nsig))]),
            np.hstack([-YuT, Z_y, -I_y, np.zeros((ny, nsig))]),
            np.hstack([Gt, np.zeros((nr, 2 * ny)), np.zeros((nr, 0)) if hard else -np.eye(nr)]),
        ])
        d0 = np.concatenate([np.full(ny, hi), np.full(ny, -lo), g])
        D = np.vstack([np.hstack([-Yx, np.zeros((ny, 2))]), np.hstack([Yx, np.zeros((ny, 2))]),
                       np.hstack([np.zeros((nr, nth)), -F])])
        # u in U for the blocked inputs (every u_t equals one v); slacks >= 0.
        lb = np.concatenate([np.full(nv, self.u_min), np.zeros(2 * ny + nsig)])
        ub = np.concatenate([np.full(nv, self.u_max), np.full(2 * ny + nsig, np.inf)])
        H = np.zeros((nz, nz))
        H[:nv, :nv] = 2 * cfg.rho * (T.T @ T)
        H[nv:nv + ny, nv:nv + ny] = 2 * cfg.q_hi * I_y
        H[nv + ny:nv + 2 * ny, nv + ny:nv + 2 * ny] = 2 * cfg.q_lo * I_y
        q = np.zeros(nz)
        q[nv + 2 * ny:] = SOFT_PENALTY
        return _ClinicalQP(H, q, lb, ub, M, d0, D, T, nv, F, G, g)

    def _solve_clarabel(self, key: tuple[int, bool], d: np.ndarray) -> np.ndarray | None:
        import clarabel

        if key not in self._clarabel:
            self._clarabel[key] = self._qp[key].clarabel_data()
        P, A, b_bounds = self._clarabel[key]
        b = np.concatenate([d, b_bounds])
        res = clarabel.DefaultSolver(P, self._qp[key].q, A, b, [clarabel.NonnegativeConeT(b.size)],
                                     self._settings).solve()
        if res.status not in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved):
            return None
        return np.asarray(res.x)

    def plan(self, z: np.ndarray, xhat: np.ndarray, j: int, hard: bool = True,
             known0: tuple[float, float] = (0.0, 0.0)) -> np.ndarray | None:
        """The N planned temp-basal deviations [U/h] (None if the solver failed);
        ``known0`` = (bolus of this step as U/h, announced carbs of this step [g])."""
        key = (j, hard)
        if key not in self._qp:
            self._add_qp(key)
        c = self._qp[key]
        d = c.rhs(z, xhat, known0)
        v = None
        if self.solver == "daqp":
            v = self._daqp[key].solve(d)
            if v is None:
                self.solver_fallbacks += 1
        if v is None:
            v = self._solve_clarabel(key, d)
            if v is None:
                return None
        return np.minimum(np.maximum(c.T @ v[:c.nv], self.u_min), self.u_max)

    def _robust_ok(self, z: np.ndarray, u: np.ndarray, j: int) -> bool:
        c = self._qp[(j, True)]
        tol = self.C.tol(self.rtol) * 10
        return bool(np.all(c.F @ z + c.G @ u[:j] <= c.g + tol))

    def _robust_rows(self, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F, G, g) of "z_1..z_j in C∞ for every w in W" (aps_offline, cached per j)."""
        if j not in self._olc:
            olc = open_loop_constraints(self.system, self.C, j)
            ns = olc.n_state_rows
            self._olc[j] = (olc.F[:ns], olc.G[:ns], olc.g[:ns])
        return self._olc[j]

    def reach_horizon(self, z: np.ndarray, u: np.ndarray, j_max: int) -> int:
        """The largest j <= j_max with z_1..z_j in C∞ for every w in W under the inputs u
        (0 if even z_1 may leave it); for z anywhere, inside C∞ or not."""
        tol = self.C.tol(self.rtol) * 10
        for j in range(min(j_max, len(u)), 0, -1):
            F, G, g = self._robust_rows(j)
            if np.all(F @ z + G @ np.asarray(u[:j], dtype=float) <= g + tol):
                return j
        return 0

    def cgm_interval(self, e: float) -> tuple[float, float]:
        """The CGM values [mg/dL] whose robust state (e, CGM - Gb - e) is in C∞, within the
        band shrunk by the guard's sensor bound; (nan, nan) when there is none."""
        He, Hr, h = self._C_rows
        lo, hi = -np.inf, np.inf
        slack = h - He * e
        tol = self.C.tol(self.rtol) * 10
        pos, neg, zero = Hr > 1e-12, Hr < -1e-12, np.abs(Hr) <= 1e-12
        if np.any(slack[zero] < -tol):
            return math.nan, math.nan
        if pos.any():
            hi = float(np.min(slack[pos] / Hr[pos]))
        if neg.any():
            lo = float(np.max(slack[neg] / Hr[neg]))
        v = self.cfg.guard_sensor_mg_dl
        lo = max(self.des.gb + e + lo, self.band[0] + v)
        hi = min(self.des.gb + e + hi, self.band[1] - v)
        return (lo, hi) if lo <= hi else (math.nan, math.nan)

    def decide(self, step: int, z: np.ndarray, xhat: np.ndarray,
               known0: tuple[float, float] = (0.0, 0.0)) -> Decision:
        """The decision after a transmission at ``step`` (robust state z, predictor x̂;
        ``known0``: this step's bolus as U/h and announced carbs [g])."""
        t0 = time.perf_counter()
        z = np.asarray(z, dtype=float)
        inside = self.inside(z)
        # Outside C∞ the analysis asks for the next sample at once; a timer does not listen.
        j = self.planned_horizon(z) if inside or self.fixed is not None else 1
        n_plan = max(j, self.alpha)
        u = self.plan(z, xhat, n_plan, hard=inside, known0=known0)
        status = "optimal" if inside else "outside"
        if u is None:
            # Numerical trouble (near a vertex of C∞): τ(z)'s LP gives a robust sequence.
            u = np.zeros(self.cfg.horizon_steps)
            status = "solver-failed"
            if inside:
                jt, useq = tau(self.system, self.C, z, j_max=n_plan, rtol=self.rtol)
                if jt >= 1:
                    u[:jt] = np.clip(useq[:, 0], self.u_min, self.u_max)
                    j, n_plan = min(j, jt), jt
                    status = "fallback-lp"
        pred = self.predicted(xhat, u[:self.cfg.plgs_steps], known0)
        if pred.min() < self.cfg.plgs_mg_dl and (u[:n_plan] > self.u_min + self.u_tol).any():
            susp = u.copy()
            susp[:n_plan] = self.u_min
            if not inside or self._robust_ok(z, susp, n_plan):
                u, status = susp, "plgs"
                self.plgs_count += 1
            else:
                self.plgs_blocked += 1
        elif (self.des.gb + float((self.Cp @ np.asarray(xhat, dtype=float))[0])
              < self.cfg.no_high_temp_mg_dl and (u[:n_plan] > self.u_tol).any()):
            capped = u.copy()
            capped[:n_plan] = np.minimum(capped[:n_plan], 0.0)
            if not inside or self._robust_ok(z, capped, n_plan):
                u, status = capped, "no-high-temp"
        h = j if inside or self.fixed is not None else 1
        if not inside and self.guard:
            # Outside C∞: the reachable set's answer instead of one step — the longest j whose
            # z_1..z_j are in C∞ for every w in W under this plan (the guard's tube catches a
            # w outside W at once).
            h = max(1, self.reach_horizon(z, u, n_plan))
        return Decision(step, u[:n_plan].reshape(-1, 1), h, step + h, inside,
                        status, time.perf_counter() - t0)
