"""Issue 10: the clinical QP (step 6 of :mod:`aps_controller.clinical_decision`) solved by DAQP gives the
plans Clarabel gives, and the decisions built on them are the same.

Tolerance (``aps_controller.clinical_decision.U_RTOL``): |Δu| <= 1e-6 max(1, |u|) U/h against Clarabel
at 1e-12 tolerances (the QP's minimizer is unique: ρ > 0 and q > 0 make it strictly convex in
the inputs and the zone slacks, and σ is the violation itself); robust rows, zone rows and
bounds hold to 1e-9 max(1, |rhs|) in their units; DAQP's cost is no higher than Clarabel's.
(Outside C∞ DAQP adds σ² / 2e6 to the penalty SOFT_PENALTY σ, see ``DAQP_SOFT_RHO``: the
comparison is with Clarabel's solution of the QP without it.)
Against Clarabel at its default tolerances (the controller's solver until DAQP), the plans
differ by that solver's own error: at most 1e-3 max(1, |u|) U/h here (measured up to 5e-4 U/h
where the cost is large, e.g. σ's weight 1e4 outside C∞: its gap tolerance is relative),
and the decisions (status, horizon, next transmission) are the same.

States: inside C∞ (convex combinations of its vertices and points next to them, where robust
rows are active), outside it (near and far), predictor states with low glucose (PLGS,
no-high-temp) and high glucose, with and without a bolus and announced carbohydrate; and the
states of simulated clinical days (aps-study's loop).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from aps_controller.clinical_decision import U_RTOL, ClinicalController
from aps_controller.clinical_loop import load_clinical
from conftest import ROOT

DESIGNS = sorted((ROOT / "designs").glob("*.yaml"))
#: Scaled feasibility tolerance of DAQP's solution (its primal tolerance is 1e-9).
FEAS = 1e-9
#: Against Clarabel at default tolerances: its own error (see the module docstring).
DEFAULT_CLARABEL_RTOL = 1e-3


def _tight(ctrl: ClinicalController) -> ClinicalController:
    """``ctrl``'s Clarabel settings at 1e-12 tolerances (the reference solution)."""
    for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
        setattr(ctrl._settings, name, 1e-12)
    ctrl._settings.max_iter = 500
    return ctrl


def _states(ctrl: ClinicalController, rng: np.random.Generator, n: int) -> list[tuple]:
    """(z, x̂, known0) inside and outside C∞; x̂ from the predictor after a random history
    (temp basals, boluses, meals, CGM around a level of 60-260 mg/dL: PLGS, no-high-temp,
    the zone and above it)."""
    from aps_controller.clinical_model import Predictor

    V = ctrl.C.vertices()
    centre = V.mean(axis=0)
    basal = ctrl.des.basal_u_per_h
    out = []
    for k in range(n):
        kind = k % 5
        if kind in (0, 4):
            z = rng.dirichlet(np.ones(len(V))) @ V                       # inside
        elif kind == 1:
            z = V[rng.integers(len(V))] * 0.999 + centre * 0.001         # inside, at a vertex
        elif kind == 2:
            z = (V[rng.integers(len(V))] - centre) * rng.uniform(1.01, 1.3) + centre  # near
        else:
            z = rng.uniform(-150, 150, 2)                                # anywhere
        level = float(rng.choice([60.0, 75.0, 85.0, 120.0, 180.0, 260.0]))
        pred = Predictor(ctrl.des, level)
        for _ in range(int(rng.integers(0, 48))):
            ins = rng.uniform(-basal, 2.0) + (12.0 * rng.uniform(1, 6) if rng.random() < 0.05
                                              else 0.0)
            carbs = rng.uniform(20, 80) if rng.random() < 0.04 else 0.0
            pred.update(ins, carbs, level + rng.normal(0, 10))
        known = (float(rng.choice([0.0, 0.0, 60.0])), float(rng.choice([0.0, 0.0, 50.0])))
        out.append((z, pred.x.copy(), known))
    return out


def _cost(qp, v: np.ndarray) -> float:
    return float(0.5 * v @ qp.H @ v + qp.q @ v)


def _check_solution(qp, v: np.ndarray, d: np.ndarray) -> None:
    """Bounds and rows of the QP hold to FEAS scaled."""
    fin = np.isfinite(qp.lb)
    assert np.all(v[fin] >= qp.lb[fin] - FEAS * np.maximum(1, np.abs(qp.lb[fin])))
    fin = np.isfinite(qp.ub)
    assert np.all(v[fin] <= qp.ub[fin] + FEAS * np.maximum(1, np.abs(qp.ub[fin])))
    assert np.all(qp.M @ v <= d + FEAS * np.maximum(1, np.abs(d)))


@pytest.mark.parametrize("f", [DESIGNS[0], DESIGNS[15], DESIGNS[25]], ids=lambda p: p.stem)
def test_daqp_solves_the_qp_clarabel_solves(f: Path) -> None:
    des, C, alpha = load_clinical(f)
    ctrl = ClinicalController(des, C, alpha, "adaptive")
    tight = _tight(ClinicalController(des, C, alpha, "adaptive", solver="clarabel"))
    default = ClinicalController(des, C, alpha, "adaptive", solver="clarabel")
    rng = np.random.default_rng(11)
    n_cmp = n_tight_failed = 0
    keys = sorted(ctrl._qp)
    for z, x, known in _states(ctrl, rng, 120):
        # Every QP of this controller that z can use (j = α..12 hard inside C∞, where they are
        # feasible; α softened, always), in turn (each warm-started from its own last solve).
        inside = ctrl.inside(z)
        for key in [k for k in keys if inside or not k[1]]:
            qp = ctrl._qp[key]
            d = qp.rhs(z, x, known)
            v = ctrl._daqp[key].solve(d)
            assert v is not None, ("DAQP failed", key, z)
            _check_solution(qp, v, d)
            u = qp.T @ v[:qp.nv]
            if key[1]:  # robust rows of z_1..z_j, as the plan (clipped into U) is sent
                uc = np.clip(u, ctrl.u_min, ctrl.u_max)
                j = key[0]
                assert np.all(qp.F @ z + qp.G @ uc[:j] <= qp.g + FEAS * np.maximum(1, abs(qp.g)))
            vd = default._solve_clarabel(key, d)
            assert vd is not None
            ud = qp.T @ vd[:qp.nv]
            assert np.all(np.abs(u - ud) <= DEFAULT_CLARABEL_RTOL * np.maximum(1, np.abs(ud)))
            # DAQP's minimizer is no worse than Clarabel's (up to Clarabel's infeasibility).
            assert _cost(qp, v) <= _cost(qp, vd) + 1e-7 * max(1.0, abs(_cost(qp, vd)))
            vt = _tight_solution(tight, key, d)
            if vt is None:
                n_tight_failed += 1   # Clarabel cannot reach 1e-12 here: compared above only
                continue
            ut = qp.T @ vt[:qp.nv]
            err = np.max(np.abs(u - ut) / np.maximum(1, np.abs(ut)))
            assert err <= U_RTOL, (key, z, err)
            n_cmp += 1
    assert ctrl.solver_fallbacks == 0
    assert n_cmp >= 0.9 * (n_cmp + n_tight_failed) and n_cmp > 300, (n_cmp, n_tight_failed)


def _tight_solution(ctrl: ClinicalController, key: tuple[int, bool],
                    d: np.ndarray) -> np.ndarray | None:
    """Clarabel's solution at ``ctrl``'s (tight) settings if it reports Solved, else None."""
    import clarabel

    P, A, b_bounds = ctrl._qp[key].clarabel_data()
    b = np.concatenate([d, b_bounds])
    res = clarabel.DefaultSolver(P, ctrl._qp[key].q, A, b, [clarabel.NonnegativeConeT(b.size)],
                                 ctrl._settings).solve()
    return np.asarray(res.x) if res.status == clarabel.SolverStatus.Solved else None


def _same_decision(a, b) -> None:
    assert (a.status, a.horizon, a.next_transmission_step, a.inside_invariant) == \
        (b.status, b.horizon, b.next_transmission_step, b.inside_invariant)
    assert a.inputs.shape == b.inputs.shape
    assert np.all(np.abs(a.inputs - b.inputs)
                  <= DEFAULT_CLARABEL_RTOL * np.maximum(1, np.abs(b.inputs)))


@pytest.mark.parametrize("policy", ["periodic", "self-triggered", "adaptive"])
def test_decisions_equal_clarabel_decisions(policy: str) -> None:
    des, C, alpha = load_clinical(DESIGNS[7])
    ctrl = ClinicalController(des, C, alpha, policy)
    ref = ClinicalController(des, C, alpha, policy, solver="clarabel")
    rng = np.random.default_rng(4)
    statuses = set()
    for k, (z, x, known) in enumerate(_states(ctrl, rng, 150)):
        a, b = ctrl.decide(k, z, x, known), ref.decide(k, z, x, known)
        _same_decision(a, b)
        statuses.add(a.status)
    assert {"optimal", "outside", "plgs", "no-high-temp"} <= statuses
    assert ctrl.solver_fallbacks == 0
    assert (ctrl.plgs_count, ctrl.plgs_blocked) == (ref.plgs_count, ref.plgs_blocked)


def test_simulated_days_decide_the_same_with_clarabel(monkeypatch) -> None:
    """The states of two clinical days (aps-study's loop, DAQP deciding): Clarabel, deciding
    on each of them in turn, decides the same."""
    import aps_controller.clinical_decision as dec
    from aps_study.clinical import repo_root, run_one

    seen: list[tuple] = []
    orig = dec.ClinicalController.decide

    def recording(self, step, z, xhat, known0=(0.0, 0.0)):
        d = orig(self, step, z, xhat, known0)
        seen.append((self.des.path, self.policy, step, np.array(z), np.array(xhat),
                     tuple(known0), d))
        return d

    monkeypatch.setattr(dec.ClinicalController, "decide", recording)
    scenario = str(repo_root() / "scenarios" / "patient_week.yaml")
    for patient, policy in (("adult001", "periodic"), ("child001", "self-triggered")):
        res = run_one(str(ROOT / "designs" / f"{patient}.yaml"), scenario, policy, 288, 1, True)
        assert res["timing"]["solver_fallbacks"] == 0
    monkeypatch.setattr(dec.ClinicalController, "decide", orig)
    refs: dict[tuple[str, str], ClinicalController] = {}
    outside = 0
    for path, policy, step, z, x, known, d in seen:
        if (path, policy) not in refs:
            des, C, alpha = load_clinical(path)
            refs[(path, policy)] = ClinicalController(des, C, alpha, policy, solver="clarabel")
        _same_decision(d, refs[(path, policy)].decide(step, z, x, known))
        outside += not d.inside_invariant
    assert len(seen) > 300 and outside > 0


def test_daqp_failure_falls_back_to_clarabel_and_is_counted() -> None:
    des, C, alpha = load_clinical(DESIGNS[0])
    ctrl = ClinicalController(des, C, alpha, "self-triggered")
    ref = ClinicalController(des, C, alpha, "self-triggered", solver="clarabel")
    for m in ctrl._daqp.values():
        m.model.settings = {"iter_limit": 1}   # most cold solves need more: exit flag -4
    rng = np.random.default_rng(8)
    for k, (z, x, known) in enumerate(_states(ctrl, rng, 30)):
        _same_decision(ctrl.decide(k, z, x, known), ref.decide(k, z, x, known))
    assert ctrl.solver_fallbacks > 0
    with pytest.raises(ValueError, match="unknown solver"):
        ClinicalController(des, C, alpha, "periodic", solver="osqp")


def test_warm_start_does_not_change_the_plan() -> None:
    """A plan after a sequence of other decisions (warm-started) equals a fresh controller's."""
    des, C, alpha = load_clinical(DESIGNS[25])
    warm = ClinicalController(des, C, alpha, "self-triggered")
    rng = np.random.default_rng(9)
    states = _states(warm, rng, 60)
    for k, (z, x, known) in enumerate(states):
        u = warm.plan(z, x, alpha, warm.inside(z), known)
        cold = ClinicalController(des, C, alpha, "self-triggered") if k % 10 == 0 else None
        if cold is not None:
            uc = cold.plan(z, x, alpha, cold.inside(z), known)
            assert np.all(np.abs(u - uc) <= 1e-9 * np.maximum(1, np.abs(uc)))


def test_prediction_matrices_equal_the_step_by_step_model() -> None:
    """ŷ from the prediction matrices (QP and PLGS) = the predictor model stepped by hand."""
    des, C, alpha = load_clinical(DESIGNS[3])
    ctrl = ClinicalController(des, C, alpha, "periodic")
    A, B, Cm = des.predictor_matrices()
    rng = np.random.default_rng(2)
    for _ in range(20):
        x0 = rng.normal(0, 30, A.shape[0])
        u = rng.uniform(ctrl.u_min, ctrl.u_max, 36)
        known = (float(rng.uniform(0, 60)), float(rng.uniform(0, 80)))
        x, ref = x0.copy(), []
        for t, ut in enumerate(u):
            x = A @ x + B[:, 0] * ut + (B @ np.asarray(known) if t == 0 else 0.0)
            ref.append(des.gb + float((Cm @ x)[0]))
        got = ctrl.predicted(x0, u, known)
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-9)
        assert np.allclose(ctrl.predicted(x0, u[:6], known), ref[:6], rtol=1e-12, atol=1e-9)
