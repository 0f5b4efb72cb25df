"""The offline design a controller needs: the system, its C∞ and its safe time α.

:func:`load_design` keeps each design it computes on disk (:mod:`aps_offline.cache`, under
``design/``), named by the content hash of the system's matrices and sets and of this
package's source, and reads it back on the next call: every node of a run, and every run,
would otherwise compute the same C∞ and α again (and import the LP and Qhull code to do so).
A hit holds the very arrays the computation gave (C∞'s H and h, its irredundant form, α).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import cache
from .polytope import DEFAULT_RTOL, Polytope
from .system import ConfigError, System, read_yaml_mapping, system_from_dict

#: Bump when the stored layout or the meaning of a field changes.
DESIGN_FORMAT = "aps-design-1"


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
    from .invariant import max_rci  # lazy: a cached design needs neither
    from .safe_time import safe_time

    res = max_rci(system, time_budget_s=time_budget_s)
    if not res.converged:
        raise ConfigError("<system>", f"no invariant set: {res.status} ({res.reason})")
    st = safe_time(system, res.set) if alpha_cap is None else safe_time(
        system, res.set, j_max=alpha_cap)
    if st.alpha < 1:
        raise ConfigError("<system>", "safe time alpha is 0: the set is not invariant")
    return Design(system, res.set, st.alpha, st.capped)


def design_key(system: System, alpha_cap: int | None = None) -> str:
    """The content hash a design is cached under: the system's matrices and sets, the α cap,
    the package's source and the numeric libraries' versions (the name is not part of it)."""
    s = system
    return (cache.Key(DESIGN_FORMAT).sources(*Path(__file__).parent.glob("*.py"))
            .values(sample_time_min=float(s.sample_time_min), alpha_cap=alpha_cap,
                    **{d: cache.dist_version(d) for d in ("numpy", "scipy", "highspy")})
            .arrays(A=s.A, B=s.B, E=s.E, C=s.C, XH=s.X.H, Xh=s.X.h, UH=s.U.H, Uh=s.U.h,
                    WH=s.W.H, Wh=s.W.h).hexdigest())


def cached_design(system: System, directory: Path | None = None,
                  alpha_cap: int | None = None) -> Design:
    """:func:`compute_design`, read from the design cache when it holds this system's."""
    path = (directory or cache.cache_root() / "design") / \
        f"{design_key(system, alpha_cap)}.npz"
    f = cache.load(path)
    if f is not None and {"H", "h", "Hmin", "hmin", "alpha", "capped"} <= set(f):
        C, Cmin = Polytope(f["H"], f["h"]), Polytope(f["Hmin"], f["hmin"])
        key = ("minimal", DEFAULT_RTOL)
        Cmin._cache[key] = Cmin  # what C.minimal() computed and cached before storing
        C._cache[key] = Cmin
        return Design(system, C, int(f["alpha"]), bool(f["capped"]))
    d = compute_design(system, alpha_cap=alpha_cap)
    Cmin = d.C.minimal()
    cache.store(path, H=d.C.H, h=d.C.h, Hmin=Cmin.H, hmin=Cmin.h, alpha=np.int64(d.alpha),
                capped=np.bool_(d.alpha_capped))
    return d


#: Largest ``design.alpha_cap`` of a design file: one day of 5-minute steps. α is examined
#: horizon by horizon up to the cap; 100000 kept aps-run's controller computing for ever.
MAX_ALPHA_CAP = 288


def design_alpha_cap(doc: dict, src: str | None = None) -> int | None:
    """``design.alpha_cap`` of a parsed system/design document (None if absent), checked:
    an integer in [1, :data:`MAX_ALPHA_CAP`] (a ConfigError with the limits otherwise)."""
    section = doc.get("design")
    if section is not None and not isinstance(section, dict):
        raise ConfigError("design", "must be a mapping", src)
    cap = section.get("alpha_cap") if isinstance(section, dict) else None
    if cap is not None and (isinstance(cap, bool) or not isinstance(cap, int)
                            or not 1 <= cap <= MAX_ALPHA_CAP):
        shown = repr(cap) if len(repr(cap)) <= 20 else repr(cap)[:17] + "..."
        raise ConfigError("design.alpha_cap", f"must be an integer in [1, {MAX_ALPHA_CAP}], "
                          f"got {shown}", src)
    return cap


def load_design(path: str | Path, use_cache: bool = True) -> Design:
    """:func:`compute_design` for a system file or a patient's design file, whose
    ``design.alpha_cap`` bounds α (through :func:`cached_design` unless ``use_cache`` is
    False)."""
    doc, _, src = read_yaml_mapping(path)
    system = system_from_dict(doc, src)
    cap = design_alpha_cap(doc, src)
    return (cached_design(system, alpha_cap=cap) if use_cache
            else compute_design(system, alpha_cap=cap))
