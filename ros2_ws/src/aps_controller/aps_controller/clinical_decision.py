"""The clinical controller's decision: the paper's guarantee (steps 1-3 of
:mod:`aps_controller.decision`) around a glucose-zone QP with low-glucose suspend.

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
from dataclasses import dataclass

import numpy as np
from aps_common.policy import CLINICAL_ADAPTIVE_MAX, base, canonical, fixed_k, guarded
from aps_offline.polytope import DEFAULT_RTOL, Polytope
from aps_offline.safe_time import open_loop_constraints, safe_time, tau

from .decision import SOFT_PENALTY, Decision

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
    adaptive_max: int = CLINICAL_ADAPTIVE_MAX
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
