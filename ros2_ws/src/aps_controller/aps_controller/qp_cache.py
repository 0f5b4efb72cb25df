"""The controller's compiled QPs on disk, so that a warm start needs no cvxpy.

:class:`CompiledQP` is what :func:`aps_controller.decision._compile` makes of a cvxpy problem:
Clarabel's standard form, affine in the measured state x0. Compiling takes cvxpy (about 1.4 s
to import here, then its canonicalization); the result is a few small arrays, stored as one
``.npz`` per QP under :func:`cache_dir` (:mod:`aps_offline.cache`), named by the SHA-256 of
everything the problem is built from (:func:`qp_key`): the stacked robust constraints F, G, g
of eq. (8) (they carry the system, C∞ and W), the prediction matrices, the output matrix,
the nominal disturbance, ρ, the horizon, the hard rows, and the versions of the compiling
code (decision.py, cvxpy, Clarabel). A changed design therefore misses the cache; a hit is
bit-for-bit the arrays a fresh compile gives.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from aps_offline import cache

#: Bump when the stored layout or the meaning of a field changes.
FORMAT = "aps-qp-1"
#: Clarabel cones a cached QP may use (constructors taking the dimension).
CONES = ("ZeroConeT", "NonnegativeConeT", "SecondOrderConeT")


@dataclass(frozen=True)
class CompiledQP:
    """A cvxpy problem compiled once to Clarabel's form, affine in the parameter x0:
    minimize ½ zᵀ P z + (c0 + Cx x0)ᵀ z  s.t.  A z + s = b0 + Bx x0, s in cones."""

    P: object
    A: object
    cones: list
    c0: np.ndarray
    Cx: np.ndarray
    b0: np.ndarray
    Bx: np.ndarray
    u_slice: slice


def cache_dir() -> Path:
    """The default directory of compiled QPs: ``<aps_offline.cache.cache_root()>/qp``."""
    return cache.cache_root() / "qp"


def qp_key(arrays: dict[str, np.ndarray], **meta: object) -> str:
    """SHA-256 (hex) of the named arrays, ``meta`` and the versions of the code that
    compiles them (this package's decision module, cvxpy, Clarabel)."""
    return (cache.Key(FORMAT).sources(Path(__file__).with_name("decision.py"))
            .values(cvxpy=cache.dist_version("cvxpy"), clarabel=cache.dist_version("clarabel"),
                    **meta)
            .arrays(**arrays).hexdigest())


def _csc_parts(prefix: str, M: object) -> dict[str, np.ndarray]:
    return {f"{prefix}_data": M.data, f"{prefix}_indices": M.indices,
            f"{prefix}_indptr": M.indptr, f"{prefix}_shape": np.asarray(M.shape)}


def store(key: str, qp: CompiledQP, directory: Path) -> bool:
    """Write ``qp`` as ``<directory>/<key>.npz``; False (nothing written) if it uses a cone
    this cache does not know or the directory is not writable."""
    names = [type(c).__name__ for c in qp.cones]
    if any(n not in CONES for n in names):
        return False
    return cache.store(directory / f"{key}.npz", **_csc_parts("P", qp.P), **_csc_parts("A", qp.A),
                       cone_names=np.asarray(names),
                       cone_dims=np.asarray([c.dim for c in qp.cones], dtype=np.int64),
                       c0=qp.c0, Cx=qp.Cx, b0=qp.b0, Bx=qp.Bx,
                       u_slice=np.asarray([qp.u_slice.start, qp.u_slice.stop], dtype=np.int64))


def load(key: str, directory: Path) -> CompiledQP | None:
    """The QP stored under ``key``, or None (a miss: absent or unreadable)."""
    f = cache.load(directory / f"{key}.npz")
    if f is None:
        return None
    import clarabel
    from scipy.sparse import csc_matrix

    try:
        P, A = (csc_matrix((f[f"{p}_data"], f[f"{p}_indices"], f[f"{p}_indptr"]),
                           shape=tuple(int(s) for s in f[f"{p}_shape"])) for p in ("P", "A"))
        names = [str(n) for n in f["cone_names"]]
        if any(n not in CONES for n in names):
            return None
        cones = [getattr(clarabel, n)(int(d)) for n, d in zip(names, f["cone_dims"])]
        lo, hi = (int(v) for v in f["u_slice"])
        return CompiledQP(P, A, cones, f["c0"], f["Cx"], f["b0"], f["Bx"], slice(lo, hi))
    except (KeyError, ValueError):
        return None
