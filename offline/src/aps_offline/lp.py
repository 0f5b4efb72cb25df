"""One place where linear programs are solved.

Every LP in the package goes through :func:`solve_lp`, so the solver and its tolerances are
stated once: HiGHS (``scipy.optimize.linprog(method="highs")``) with primal and dual
feasibility tolerances of 1e-9. Results that depend on an LP therefore depend on HiGHS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import spmatrix

#: HiGHS feasibility tolerances (absolute, on the scaled problem HiGHS builds internally).
HIGHS_OPTIONS = {"primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9}
SOLVER_NAME = "HiGHS (scipy.optimize.linprog, method='highs')"


@dataclass(frozen=True)
class LPResult:
    """Outcome of one LP: ``status`` is ``optimal``, ``infeasible`` or ``unbounded``."""

    status: str
    x: np.ndarray | None
    value: float


def solve_lp(
    c: np.ndarray,
    A_ub: np.ndarray | spmatrix | None = None,
    b_ub: np.ndarray | None = None,
    bounds: object = (None, None),
    A_eq: np.ndarray | spmatrix | None = None,
    b_eq: np.ndarray | None = None,
) -> LPResult:
    """Minimize ``c @ x`` subject to ``A_ub x <= b_ub``, ``A_eq x = b_eq`` and ``bounds``.

    Variables are free unless ``bounds`` says otherwise (scipy's default is ``x >= 0``;
    polytope code almost always wants free variables).
    """
    res = linprog(
        c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds,
        method="highs", options=HIGHS_OPTIONS,
    )
    if res.status == 0:
        return LPResult("optimal", np.asarray(res.x), float(res.fun))
    if res.status == 2:
        return LPResult("infeasible", None, np.inf)
    if res.status == 3:
        return LPResult("unbounded", None, -np.inf)
    raise RuntimeError(f"LP solver failed: {res.message}")
