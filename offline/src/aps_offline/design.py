"""The offline design a controller needs: the system, its C∞ and its safe time α."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .invariant import max_rci
from .polytope import Polytope
from .safe_time import safe_time
from .system import ConfigError, System, load_system


@dataclass(frozen=True)
class Design:
    """System, maximal RCI set ``C`` and safe time ``alpha``.

    ``alpha_capped``: X_j = C still held at the largest horizon examined, so the true safe
    time is at least ``alpha`` (a lower bound, not exact).
    """

    system: System
    C: Polytope
    alpha: int
    alpha_capped: bool = False


def compute_design(system: System, time_budget_s: float = 60.0) -> Design:
    """C∞ and α for ``system``; a ConfigError if C∞ does not converge or α is 0."""
    res = max_rci(system, time_budget_s=time_budget_s)
    if not res.converged:
        raise ConfigError("<system>", f"no invariant set: {res.status} ({res.reason})")
    st = safe_time(system, res.set)
    if st.alpha < 1:
        raise ConfigError("<system>", "safe time alpha is 0: the set is not invariant")
    return Design(system, res.set, st.alpha, st.capped)


def load_design(path: str | Path) -> Design:
    """:func:`compute_design` for a system file."""
    return compute_design(load_system(path))
