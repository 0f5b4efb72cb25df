"""The pieces behind the larger systems (issue 14 item 3): budgets, closed-form box support,
chunking that leaves results unchanged, and the n = 6 / n = 8 configs certified.

Expected values are independent: scipy's linprog for support functions, the library's own
results with a different chunk size for chunking, the invariance certificate for the
shipped chains.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from aps_offline import budget
from aps_offline.invariant import certify_invariance, max_rci
from aps_offline.polytope import Polytope
from aps_offline.safe_time import safe_time
from aps_offline.system import load_system
from conftest import CONFIGS
from scipy.optimize import linprog


@pytest.mark.parametrize("p", [1, 2, 4, 7])
def test_box_support_closed_form_matches_lp(p):
    rng = np.random.default_rng(p)
    lo = rng.uniform(-5, 0, p)
    up = lo + rng.uniform(0.1, 3, p)
    W = Polytope.from_box(lo, up)
    assert W.box() is not None
    D = rng.normal(size=(25, p))
    got = W.support_rows(D)
    ref = [-linprog(-d, bounds=list(zip(lo, up)), method="highs").fun for d in D]
    # HiGHS's 1e-9 feasibility, scaled by the box: |d| * |bound| < 1e2.
    assert np.allclose(got, ref, atol=1e-7, rtol=0)


def test_non_box_is_not_taken_for_a_box():
    P = Polytope(np.array([[1.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]), np.array([1.0, 0.0, 0.0]))
    assert P.box() is None
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    d = np.array([[1.0, 2.0], [-1.0, 0.5]])
    assert np.allclose(P.support_rows(d), np.max(d @ tri.T, axis=1), atol=1e-9)


@pytest.mark.parametrize("name", ["paper", "six_state"])
def test_small_chunks_give_the_same_set(monkeypatch, name):
    """Chunked Fourier–Motzkin and facet tests (1 KiB chunks instead of 64 MiB): same C∞."""
    system = load_system(CONFIGS / f"{name}.yaml")
    ref = max_rci(system)
    monkeypatch.setattr(budget, "CHUNK_BYTES", 1024)
    small = max_rci(load_system(CONFIGS / f"{name}.yaml"))
    assert small.converged and small.facets == ref.facets
    assert small.set.equals(ref.set)
    V = small.set.vertices()
    assert V.shape == ref.set.vertices().shape


def test_memory_budget_stops_the_iteration_cleanly():
    """A memory budget of 64 KiB: the diverging printed model's Fourier–Motzkin rows outgrow
    it, and the iteration ends as not converged with the last iterate (no MemoryError)."""
    system = load_system(CONFIGS / "paper_as_printed.yaml")
    res = max_rci(system, max_facets=10**6, memory_budget_bytes=64 * 1024)
    assert res.status == "not_converged"
    assert "memory budget" in res.reason
    assert res.set is not None and system.X.contains(res.set)


def test_memory_budget_in_the_worker():
    system = load_system(CONFIGS / "paper_as_printed.yaml")
    res = max_rci(system, max_facets=10**6, memory_budget_bytes=64 * 1024, isolate=True)
    assert res.status == "not_converged" and "memory budget" in res.reason
    assert res.set is not None and res.iterations >= 1


SPIN_S = 20.0


def _spin(progress):
    """Busy (no sleep, no budget check) for SPIN_S seconds after one progress message: far
    past the deadline, so a worker that is not stopped there returns "done" late."""
    progress("started")
    t0 = time.monotonic()
    while time.monotonic() - t0 < SPIN_S:
        pass
    return "done"


def test_worker_is_stopped_at_its_deadline():
    run = budget.run_bounded(_spin, (), time_s=0.5)
    assert run.status == "time" and run.progress == ["started"]
    # Stopped at the deadline, not when the work ended: by 0.5 s + KILL_GRACE_S, plus up to
    # 5 s for a loaded machine to schedule the parent (the work itself would take 20 s).
    assert 0.5 <= run.elapsed_s <= 0.5 + budget.KILL_GRACE_S + 5.0, run.elapsed_s


@pytest.mark.parametrize("bad", [float("nan"), -1.0, 0.0])
def test_budgets_refuse_nan_and_non_positive(bad):
    system = load_system(CONFIGS / "paper.yaml")
    with pytest.raises(ValueError, match="budget"):
        max_rci(system, time_budget_s=bad)
    with pytest.raises(ValueError, match="budget"):
        max_rci(system, memory_budget_bytes=bad)


def test_safe_time_refuses_j_max_below_1():
    system = load_system(CONFIGS / "paper.yaml")
    C = max_rci(system).set
    with pytest.raises(ValueError, match="j_max"):
        safe_time(system, C, j_max=0)


def test_isolated_and_in_process_results_are_the_same_set():
    system = load_system(CONFIGS / "six_state.yaml")
    a = max_rci(system)
    b = max_rci(system, isolate=True)
    assert a.facets == b.facets and a.iterations == b.iterations
    assert np.array_equal(a.set.H, b.set.H) and np.array_equal(a.set.h, b.set.h)


@pytest.mark.parametrize("name", ["chain6", "chain8"])
def test_shipped_chains_converge_and_are_certified(name):
    """The n = 6 and n = 8 cases: C∞ converges, the invariance certificate passes (which
    independently implies X_1 = C∞, so α >= 1), α is exact (not capped: the table ends
    with a failing or empty X_j)."""
    system = load_system(CONFIGS / f"{name}.yaml")
    assert system.n == int(name[-1])
    res = max_rci(system, time_budget_s=600)
    assert res.converged, res.reason
    cert = certify_invariance(system, res.set)
    assert cert.passed, cert.max_violation
    st = safe_time(system, res.set)
    assert st.alpha >= 1 and not st.capped
    assert st.table[-1].empty or st.table[-1].vertices_pass < st.table[-1].n_vertices
