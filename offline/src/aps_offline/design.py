"""The offline design a controller needs: the system, its C∞ and its safe time α."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .invariant import max_rci
from .polytope import Polytope
from .safe_time import safe_time
from .system import ConfigError, System, read_yaml_mapping, system_from_dict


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


def compute_design(system: System, time_budget_s: float = 60.0,
                   alpha_cap: int | None = None) -> Design:
    """C∞ and α for ``system``; a ConfigError if C∞ does not converge or α is 0.

    ``alpha_cap``: the largest horizon examined (default 20, :func:`safe_time`); a design
    that needs no longer open-loop plans than that says so (``design.alpha_cap`` in a
    patient's design file: the clinical cap on the CGM's sleep).
    """
    res = max_rci(system, time_budget_s=time_budget_s)
    if not res.converged:
        raise ConfigError("<system>", f"no invariant set: {res.status} ({res.reason})")
    st = safe_time(system, res.set) if alpha_cap is None else safe_time(
        system, res.set, j_max=alpha_cap)
    if st.alpha < 1:
        raise ConfigError("<system>", "safe time alpha is 0: the set is not invariant")
    return Design(system, res.set, st.alpha, st.capped)


def load_design(path: str | Path) -> Design:
    """:func:`compute_design` for a system file (or a patient's design file, whose
    ``design.alpha_cap`` bounds α)."""
    doc, _, src = read_yaml_mapping(path)
    system = system_from_dict(doc, src)
    section = doc.get("design")
    cap = section.get("alpha_cap") if isinstance(section, dict) else None
    if cap is not None and (isinstance(cap, bool) or not isinstance(cap, int) or cap < 1):
        raise ConfigError("design.alpha_cap", f"must be an integer >= 1, got {cap!r}", src)
    return compute_design(system, alpha_cap=cap)
