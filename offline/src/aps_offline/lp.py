"""One place where linear programs are solved.

Every LP in the package goes through :func:`solve_lp`, so the solver and its tolerances are
stated once: HiGHS (through highspy, one reused ``Highs`` object) with primal and dual
feasibility tolerances of 1e-9. Results that depend on an LP therefore depend on HiGHS.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import highspy
    from scipy.sparse import spmatrix

#: HiGHS feasibility tolerances (absolute, on the scaled problem HiGHS builds internally).
HIGHS_OPTIONS = {"primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9}
SOLVER_NAME = "HiGHS (highspy, one reused Highs object)"


@dataclass(frozen=True)
class LPResult:
    """Outcome of one LP: ``status`` is ``optimal``, ``infeasible`` or ``unbounded``."""

    status: str
    x: np.ndarray | None
    value: float


def _new_highs() -> highspy.Highs:
    """A silent Highs object (its constructor prints a banner on fd 1, hidden here)."""
    import highspy  # lazy, as scipy.sparse below: start-up of nodes that solve no LP

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            h = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    h.setOptionValue("output_flag", False)
    for k, v in HIGHS_OPTIONS.items():
        h.setOptionValue(k, v)
    return h


_HIGHS: list[highspy.Highs] = []


def _bounds(bounds: object, n: int) -> tuple[np.ndarray, np.ndarray]:
    import highspy

    inf = highspy.kHighsInf
    if isinstance(bounds, tuple) and len(bounds) == 2 and not isinstance(bounds[0], tuple):
        pairs = [bounds] * n
    else:
        pairs = list(bounds)  # type: ignore[call-overload]
    lo = np.array([-inf if b[0] is None else float(b[0]) for b in pairs])
    up = np.array([inf if b[1] is None else float(b[1]) for b in pairs])
    return lo, up


def solve_lp(
    c: np.ndarray,
    A_ub: np.ndarray | spmatrix | None = None,
    b_ub: np.ndarray | None = None,
    bounds: object = (None, None),
    A_eq: np.ndarray | spmatrix | None = None,
    b_eq: np.ndarray | None = None,
) -> LPResult:
    """Minimize ``c @ x`` subject to ``A_ub x <= b_ub``, ``A_eq x = b_eq`` and ``bounds``.

    Variables are free unless ``bounds`` says otherwise. One reused highspy.Highs object.
    """
    if not _HIGHS:
        _HIGHS.append(_new_highs())
    h = _HIGHS[0]
    c = np.asarray(c, dtype=float).reshape(-1)
    n = c.size
    import highspy
    from scipy import sparse

    inf = highspy.kHighsInf
    dense = isinstance(A_ub, np.ndarray) and (A_eq is None or np.shape(A_eq)[0] == 0)
    if dense and A_ub.shape[0] > 0:
        # A dense matrix (most LPs here): its column-wise nonzeros directly, without the
        # scipy.sparse construction, which costs more than a small LP's solve
        start, index, value = _colwise(A_ub)
        b = np.asarray(b_ub, dtype=float).reshape(-1)
        return _run(h, c, A_ub.shape[0], start, index, value, np.full(b.size, -inf), b,
                    bounds)
    blocks, lo_r, up_r = [], [], []
    if A_ub is not None and np.shape(A_ub)[0] > 0:
        blocks.append(sparse.csr_matrix(A_ub))
        b = np.asarray(b_ub, dtype=float).reshape(-1)
        lo_r.append(np.full(b.size, -inf))
        up_r.append(b)
    if A_eq is not None and np.shape(A_eq)[0] > 0:
        blocks.append(sparse.csr_matrix(A_eq))
        b = np.asarray(b_eq, dtype=float).reshape(-1)
        lo_r.append(b)
        up_r.append(b)
    A = sparse.vstack(blocks, format="csc") if blocks else sparse.csc_matrix((0, n))
    return _run(h, c, A.shape[0], A.indptr, A.indices, A.data,
                np.concatenate(lo_r) if lo_r else np.zeros(0),
                np.concatenate(up_r) if up_r else np.zeros(0), bounds)


def _colwise(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column-wise (CSC) ``start, index, value`` of the nonzeros of a dense matrix."""
    A = np.asarray(A, dtype=float)
    AT = A.T
    mask = AT != 0
    start = np.zeros(A.shape[1] + 1, dtype=np.int32)
    np.cumsum(mask.sum(axis=1), out=start[1:])
    index = np.nonzero(mask)[1].astype(np.int32)
    return start, index, AT[mask]


def _run(h: highspy.Highs, c: np.ndarray, n_rows: int, start: np.ndarray, index: np.ndarray,
         value: np.ndarray, row_lower: np.ndarray, row_upper: np.ndarray,
         bounds: object) -> LPResult:
    """Pass the LP to ``h``, solve it and read the result (see :func:`solve_lp`)."""
    import highspy

    n = c.size
    lo_c, up_c = _bounds(bounds, n)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n, n_rows
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = c, lo_c, up_c
    lp.row_lower_ = row_lower
    lp.row_upper_ = row_upper
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = start, index, value
    h.clearSolver()
    h.passModel(lp)
    h.setOptionValue("presolve", "choose")
    h.run()
    st = h.getModelStatus()
    if st == highspy.HighsModelStatus.kUnboundedOrInfeasible:
        h.setOptionValue("presolve", "off")
        h.clearSolver()
        h.run()
        st = h.getModelStatus()
    if st == highspy.HighsModelStatus.kOptimal:
        return LPResult("optimal", np.array(h.getSolution().col_value),
                        float(h.getInfo().objective_function_value))
    if st == highspy.HighsModelStatus.kInfeasible:
        return LPResult("infeasible", None, np.inf)
    if st == highspy.HighsModelStatus.kUnbounded:
        return LPResult("unbounded", None, -np.inf)
    raise RuntimeError(f"LP solver failed: {h.modelStatusToString(st)}")


def solve_lp_family(c: np.ndarray, A_ub: np.ndarray, B_ub: np.ndarray,
                    bounds: object = (None, None)) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``min c @ x  s.t.  A_ub x <= B_ub[i]`` for every row ``i`` of ``B_ub``.

    The same matrix with a different right-hand side per problem (the safe-time LP of one
    vertex after another): the model is passed to HiGHS once and each problem only changes
    the row bounds, so HiGHS starts from the previous optimal basis (dual simplex hot start).
    Same solver and tolerances as :func:`solve_lp`, on a second ``Highs`` object of its own.
    Returns ``(values, X)``; a problem that is not optimal raises ``RuntimeError``.
    """
    if len(_HIGHS) < 2:
        while len(_HIGHS) < 2:
            _HIGHS.append(_new_highs())
    h = _HIGHS[1]
    c = np.asarray(c, dtype=float).reshape(-1)
    B_ub = np.atleast_2d(np.asarray(B_ub, dtype=float))
    n, k = c.size, B_ub.shape[1]
    import highspy
    from scipy import sparse

    inf = highspy.kHighsInf
    A = sparse.csc_matrix(A_ub)
    lo_c, up_c = _bounds(bounds, n)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n, k
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = c, lo_c, up_c
    lp.row_lower_ = np.full(k, -inf)
    lp.row_upper_ = B_ub[0].copy()
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
    h.clearSolver()
    h.passModel(lp)
    h.setOptionValue("presolve", "off")  # presolve would discard the basis between solves
    idx = np.arange(k, dtype=np.int32)
    lower = np.full(k, -inf)
    values = np.empty(B_ub.shape[0])
    X = np.empty((B_ub.shape[0], n))
    for i, b in enumerate(B_ub):
        if i:
            h.changeRowsBounds(k, idx, lower, b)
        h.run()
        st = h.getModelStatus()
        if st != highspy.HighsModelStatus.kOptimal:
            raise RuntimeError(f"LP {i} of the family: {h.modelStatusToString(st)}")
        values[i] = h.getInfo().objective_function_value
        X[i] = h.getSolution().col_value
    h.setOptionValue("presolve", "choose")
    return values, X
