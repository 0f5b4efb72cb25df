"""H-polytopes ``P = {x in R^n : H x <= h}`` and the set operations the paper needs.

A small, composable vocabulary in the spirit of MPT3's ``Polyhedron``: normalization,
redundancy removal, emptiness, Chebyshev center, containment and equality, intersection,
linear maps and preimages, support function, Pontryagin difference, vertex enumeration and
projection (Fourier-Motzkin for one eliminated variable, iterated Fourier-Motzkin or vertex
enumeration for several).

Tolerances are scale-aware. After normalization every row has ``||H_i|| = 1`` so ``h_i`` is a
distance; the polytope's scale ``s`` (:meth:`Polytope.scale`: the largest |coordinate| of its
vertices once they are known, else ``max_i |h_i|``, at least a tiny floor) is the magnitude of
the coordinates at which round-off happens, and a tolerance is ``rtol * s`` with
``rtol = DEFAULT_RTOL = 1e-7`` unless stated. A box of +-30 mg/dL gets 3e-6 mg/dL, a box of
+-0.01 U gets 1e-9 U. LPs are solved by HiGHS (see :mod:`aps_offline.lp`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from . import budget
from .lp import solve_lp

if TYPE_CHECKING:
    from scipy.spatial import HalfspaceIntersection

#: Relative tolerance used by containment, equality, emptiness and redundancy tests.
DEFAULT_RTOL = 1e-7
#: Coefficients below ``ZERO_COEF * ||row||`` count as zero in Fourier-Motzkin elimination.
ZERO_COEF = 1e-12
#: Rows of norm below this, combined from unit rows, are treated as ``0 @ x <= h``.
CANCEL_TOL = 1e-6
_TINY = 1e-300


@dataclass(frozen=True)
class Polytope:
    """The H-polytope ``{x : H x <= h}``.

    Parameters
    ----------
    H : (k, n) array_like
        Facet normals, one inequality per row.
    h : (k,) array_like
        Offsets.
    """

    H: np.ndarray
    h: np.ndarray
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        H = np.atleast_2d(np.asarray(self.H, dtype=float))
        h = np.asarray(self.h, dtype=float).reshape(-1)
        if H.shape[0] != h.shape[0]:
            raise ValueError(f"H has {H.shape[0]} rows but h has {h.shape[0]} entries")
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "h", h)

    # ----- construction -------------------------------------------------------------
    @classmethod
    def from_box(cls, lower: np.ndarray, upper: np.ndarray) -> Polytope:
        """The box ``lower <= x <= upper`` (elementwise)."""
        lo = np.asarray(lower, dtype=float).reshape(-1)
        up = np.asarray(upper, dtype=float).reshape(-1)
        n = lo.size
        eye = np.eye(n)
        return cls(np.vstack([eye, -eye]), np.concatenate([up, -lo]))

    @classmethod
    def full_space(cls, n: int) -> Polytope:
        """R^n, with no inequalities."""
        return cls(np.zeros((0, n)), np.zeros(0))

    # ----- basic properties ---------------------------------------------------------
    @property
    def dim(self) -> int:
        """Ambient dimension n."""
        return self.H.shape[1]

    @property
    def n_constraints(self) -> int:
        """Number of inequalities (facets once :meth:`minimal` has been applied)."""
        return self.H.shape[0]

    def scale(self) -> float:
        """Characteristic magnitude of the set: the largest |coordinate| of its points.

        A property of the set, not of its description: far-away redundant rows (which
        Fourier-Motzkin makes many of) must not loosen every tolerance. For a bounded set
        it is ``max_i |v_i|`` over the vertices when they are known, else over the
        bounding box (2n support LPs, cached); for an unbounded or empty set it falls back
        to ``max_i |h_i|`` of the normalized rows.
        """
        V = self._cache.get("vertices")
        if V is not None and V.size:
            return _points_scale(V)
        if "scale" in self._cache:
            return self._cache["scale"]
        P = self.normalized()
        if "scale" in P._cache:
            out = P._cache["scale"]
        elif P.n_constraints == 0:
            out = _TINY
        else:
            lo, up = P._bbox()
            if np.all(np.isfinite(lo)) and np.all(np.isfinite(up)) and np.all(lo <= up):
                out = _points_scale(np.array([lo, up]))
            else:
                out = max(float(np.max(np.abs(P.h))), _TINY)
        self._cache["scale"] = P._cache["scale"] = out
        return out

    def _bbox(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box ``(lower, upper)``: the support in -e_i and e_i (``inf`` entries if
        unbounded that way; ``+inf``/``-inf`` reversed if empty). Cached."""
        if "bbox" not in self._cache:
            box = self.box()
            if box is not None:
                self._cache["bbox"] = box
            else:
                eye = np.eye(self.dim)
                up = np.array([self.support(e) for e in eye])
                lo = np.array([-self.support(-e) for e in eye])
                self._cache["bbox"] = (lo, up)
        return self._cache["bbox"]

    def tol(self, rtol: float = DEFAULT_RTOL) -> float:
        """Absolute tolerance ``rtol * scale()`` for this polytope."""
        return rtol * self.scale()

    def normalized(self) -> Polytope:
        """Same set with unit-norm rows; all-zero rows ``0 <= b`` are dropped if ``b >= 0``."""
        if "normalized" in self._cache:
            return self._cache["normalized"]
        norms = np.linalg.norm(self.H, axis=1)
        zero = norms <= _TINY
        if np.any(zero & (self.h < 0)):
            # 0 <= negative: the set is empty; keep one explicit contradiction.
            out = Polytope(np.zeros((1, self.dim)), np.array([-1.0]))
        else:
            keep = ~zero
            out = Polytope(self.H[keep] / norms[keep, None], self.h[keep] / norms[keep])
            # the same set: what is known of it carries over
            for k in ("vertices", "scale", "bbox"):
                if k in self._cache:
                    out._cache[k] = self._cache[k]
        out._cache["normalized"] = out
        self._cache["normalized"] = out
        return out

    # ----- LP-based queries ---------------------------------------------------------
    def support(self, d: np.ndarray) -> float:
        """Support function ``max {d @ x : x in P}`` (``-inf`` if empty, ``inf`` if unbounded)."""
        d = np.asarray(d, dtype=float).reshape(-1)
        res = solve_lp(-d, self.H, self.h)
        if res.status == "infeasible":
            return -np.inf
        if res.status == "unbounded":
            return np.inf
        return -res.value

    def support_rows(self, D: np.ndarray) -> np.ndarray:
        """Support function for every row of ``D``: ``max {D_i @ x : x in P}``.

        A box ``{lo <= x <= up}`` uses the closed form ``Σ_j max(D_ij lo_j, D_ij up_j)`` (no
        LP, any dimension; evaluated at the box's own bounds, so a support that is a vertex
        coordinate comes out exactly, as the LP gives it, not one rounding of
        ``D_i @ c + |D_i| @ r`` away from it); other bounded polytopes of dimension <= 3 (disturbance sets,
        typically) use their vertices, which is exact; others solve one LP per row.
        """
        D = np.atleast_2d(np.asarray(D, dtype=float))
        box = self.box()
        if box is not None:
            lo, up = box
            return np.maximum(D * lo, D * up).sum(axis=1)
        if self.dim <= 3 and self.is_bounded() and (self.dim == 1 or self.is_full_dim()):
            V = self.vertices()
            if V.shape[0]:
                return np.max(D @ V.T, axis=1)
        return np.array([self.support(d) for d in D])

    def box(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(lower, upper)`` if the set is an axis-aligned box given by rows ``±e_i`` (each
        coordinate bounded above and below, no other rows, ``lower <= upper``), else None.

        Exact test on the normalized rows: every row must have one non-zero entry, +1 or -1
        (after normalization a multiple of ``e_i`` is exactly ``±e_i``).
        """
        if "box" in self._cache:
            return self._cache["box"]
        P = self.normalized()
        out = None
        nz = P.H != 0
        if P.n_constraints and np.all(nz.sum(axis=1) == 1):
            col = np.argmax(nz, axis=1)
            sign = P.H[np.arange(P.n_constraints), col]
            up = np.full(self.dim, np.inf)
            lo = np.full(self.dim, -np.inf)
            for c, sg, hv in zip(col, sign, P.h):
                if sg > 0:
                    up[c] = min(up[c], hv)
                else:
                    lo[c] = max(lo[c], -hv)
            if np.all(np.isfinite(lo)) and np.all(np.isfinite(up)) and np.all(lo <= up):
                out = (lo, up)
        self._cache["box"] = out
        return out

    def chebyshev(self) -> tuple[np.ndarray | None, float]:
        """Chebyshev center and radius: the largest ball inside ``P``.

        Returns ``(None, -inf)`` if ``P`` is empty; the radius is ``inf`` when ``P`` contains
        arbitrarily large balls. A radius of 0 means ``P`` is not full-dimensional.
        """
        if "cheb" in self._cache:
            return self._cache["cheb"]
        P = self.normalized()
        n = self.dim
        A = np.hstack([P.H, np.ones((P.n_constraints, 1))])
        c = np.zeros(n + 1)
        c[-1] = -1.0
        res = solve_lp(c, A, P.h, bounds=[(None, None)] * n + [(0, None)])
        if res.status == "infeasible":
            out: tuple[np.ndarray | None, float] = (None, -np.inf)
        elif res.status == "unbounded":
            out = (None, np.inf)
        else:
            out = (res.x[:n], float(res.x[n]))
        self._cache["cheb"] = out
        return out

    def is_empty(self, rtol: float = DEFAULT_RTOL) -> bool:
        """True if no point satisfies ``H x <= h + tol``."""
        key = ("empty", rtol)
        V = self._cache.get("vertices")
        if V is not None and V.size:
            return False
        if key not in self._cache:
            P = self.normalized()
            self._cache[key] = P.n_constraints > 0 and solve_lp(
                np.zeros(self.dim), P.H, P.h + P.tol(rtol)).status == "infeasible"
        return self._cache[key]

    def is_full_dim(self, rtol: float = DEFAULT_RTOL) -> bool:
        """True if ``P`` contains a ball of radius larger than the tolerance."""
        _, r = self.chebyshev()
        return bool(r > self.tol(rtol))

    def is_bounded(self) -> bool:
        """True if the support function is finite in every coordinate direction (or empty)."""
        if "bounded" not in self._cache:
            if "vertices" in self._cache:
                self._cache["bounded"] = True
            else:
                lo, up = self._bbox()
                self._cache["bounded"] = bool(
                    (np.all(np.isfinite(lo)) and np.all(np.isfinite(up))) or self.is_empty())
        return self._cache["bounded"]

    def contains_point(self, x: np.ndarray, rtol: float = DEFAULT_RTOL) -> bool:
        """True if ``H x <= h + tol``."""
        P = self.normalized()
        # h + tol, asked for at every step of a run (scale() is a property of the set)
        key = ("contains_bound", rtol)
        bound = P._cache.get(key)
        if bound is None:
            bound = P._cache[key] = P.h + P.tol(rtol)
        return bool(np.all(P.H @ np.asarray(x, dtype=float) <= bound))

    def violation(self, x: np.ndarray) -> float:
        """Largest ``H_i x - h_i`` over normalized rows (``<= 0`` inside)."""
        P = self.normalized()
        if P.n_constraints == 0:
            return -np.inf
        return float(np.max(P.H @ np.asarray(x, dtype=float) - P.h))

    def contains(self, other: Polytope, rtol: float = DEFAULT_RTOL) -> bool:
        """True if ``other ⊆ self`` up to ``rtol * max(scale(self), scale(other))``.

        Uses the vertices of ``other`` when it is bounded and full-dimensional, one support
        LP per facet of ``self`` otherwise.
        """
        if other.is_empty(rtol):
            return True
        if self.is_empty(rtol):
            return False
        P = self.normalized()
        tol = rtol * max(P.scale(), other.scale())
        V = None
        if other.is_full_dim(rtol) and other.is_bounded():
            try:
                V = other.vertices()
            except ValueError:  # Qhull refused a nearly flat set: the LPs below decide
                V = None
        if V is not None and V.size:
            return bool(np.all(P.H @ V.T <= P.h[:, None] + tol))
        for Hi, hi in zip(P.H, P.h):
            if other.support(Hi) > hi + tol:
                return False
        return True

    def equals(self, other: Polytope, rtol: float = DEFAULT_RTOL) -> bool:
        """Set equality: mutual containment with tolerance ``rtol``."""
        return self.contains(other, rtol) and other.contains(self, rtol)

    # ----- constructions --------------------------------------------------------------
    def intersect(self, other: Polytope) -> Polytope:
        """``P ∩ Q``: the stacked inequalities (apply :meth:`minimal` to reduce)."""
        if other.dim != self.dim:
            raise ValueError(f"dimension mismatch: {self.dim} vs {other.dim}")
        return Polytope(np.vstack([self.H, other.H]), np.concatenate([self.h, other.h]))

    def preimage(self, M: np.ndarray, t: np.ndarray | None = None) -> Polytope:
        """``{x : M x + t in P}`` = ``{x : H M x <= h - H t}``."""
        M = np.atleast_2d(np.asarray(M, dtype=float))
        shift = np.zeros(self.n_constraints) if t is None else self.H @ np.asarray(t, float)
        return Polytope(self.H @ M, self.h - shift)

    def linear_map(self, M: np.ndarray, t: np.ndarray | None = None) -> Polytope:
        """Image ``{M x + t : x in P}``.

        Invertible square ``M``: the preimage under ``M^{-1}``. Otherwise the projection of
        ``{(x, y) : y = M x + t, x in P}`` onto ``y``.
        """
        M = np.atleast_2d(np.asarray(M, dtype=float))
        q, n = M.shape
        t = np.zeros(q) if t is None else np.asarray(t, dtype=float).reshape(-1)
        if q == n and np.linalg.matrix_rank(M) == n:
            Minv = np.linalg.inv(M)
            return Polytope(self.H @ Minv, self.h + self.H @ Minv @ t)
        # Lift: variables (y, x); y - M x = t as two inequalities, then eliminate x.
        Z = np.zeros((self.n_constraints, q))
        H = np.vstack([np.hstack([Z, self.H]), np.hstack([np.eye(q), -M]),
                       np.hstack([-np.eye(q), M])])
        h = np.concatenate([self.h, t, -t])
        return Polytope(H, h).project(list(range(q)))

    def pontryagin_difference(self, W: Polytope) -> Polytope:
        """``P ⊖ W = {x : x + w in P for all w in W}`` = ``{x : H x <= h - h_W(H_i)}``."""
        return Polytope(self.H, self.h - W.support_rows(self.H))

    # ----- vertices and redundancy ------------------------------------------------------
    def _qhull(self) -> HalfspaceIntersection | None:
        """Qhull's halfspace intersection, or None if P is empty, flat or unbounded."""
        if "qhull" in self._cache:
            return self._cache["qhull"]
        from scipy.spatial import HalfspaceIntersection, QhullError  # lazy: ~0.3 s import

        P = self.normalized()
        out = None
        c, r = P.chebyshev()
        # Flat when the largest ball is below the tolerance of the set's scale; the scale
        # is known from the vertices only once Qhull has run, so a ball that is tiny even
        # against its own centre is refused first, and the rest checked after.
        if c is not None and np.isfinite(r) and r > DEFAULT_RTOL * float(np.max(np.abs(c))):
            try:
                out = HalfspaceIntersection(np.hstack([P.H, -P.h[:, None]]), c)
            except QhullError:
                out = None
            if out is not None:
                pts = out.intersections
                if not np.all(np.isfinite(pts)):
                    pass  # unbounded: the callers check
                elif r <= DEFAULT_RTOL * _points_scale(pts):
                    out = None
                elif "scale" not in P._cache:
                    P._cache["scale"] = _points_scale(pts)
        self._cache["qhull"] = out
        return out

    def vertices(self) -> np.ndarray:
        """Vertices as rows of a ``(nv, n)`` array (duplicates merged within the tolerance).

        Raises ``ValueError`` for unbounded or lower-dimensional polytopes; an empty polytope
        has no vertices.
        """
        if "vertices" in self._cache:
            return self._cache["vertices"]
        box = self.box() if self.dim == 1 else None
        if box is not None:  # an interval given by its bounds: those (no LP, no HiGHS import)
            V = _unique_rows(np.array([box[0], box[1]]), self.tol())
        elif self.is_empty():
            V = np.zeros((0, self.dim))
        elif self.dim == 1:  # an interval; Qhull needs dimension >= 2
            lo, up = -self.support(np.array([-1.0])), self.support(np.array([1.0]))
            if not (np.isfinite(lo) and np.isfinite(up)):
                raise ValueError("vertex enumeration needs a bounded polytope")
            V = _unique_rows(np.array([[lo], [up]]), self.tol())
        else:
            hs = self._qhull()
            if hs is None or not np.all(np.isfinite(hs.intersections)) or not self.is_bounded():
                raise ValueError("vertex enumeration needs a bounded, full-dimensional polytope")
            V = _unique_rows(hs.intersections,
                             DEFAULT_RTOL * _points_scale(hs.intersections))
        self._cache["vertices"] = V
        return V

    def minimal(self, rtol: float = DEFAULT_RTOL) -> Polytope:
        """Irredundant H-representation: normalized, duplicates and redundant rows removed.

        Bounded full-dimensional polytopes use Qhull's halfspace intersection: a row is a
        facet when the vertices tight on it (within ``10 * rtol * s``) span a hyperplane;
        a row that touches a vertex without spanning a facet is dropped only once the kept
        rows are confirmed to imply it (support ``<= h_i + rtol * s``, see
        :func:`_confirm_redundant`). Other cases fall back to one LP per row. Dense temporaries are built in
        chunks of :data:`aps_offline.budget.CHUNK_BYTES`; the budget of
        :func:`aps_offline.budget.limits` is checked between chunks. The result is cached.
        """
        key = ("minimal", rtol)
        if key not in self._cache:
            out = self._minimal(rtol)
            out._cache[key] = out
            self._cache[key] = out
        return self._cache[key]

    def _minimal(self, rtol: float) -> Polytope:
        P = self.normalized()
        if P.n_constraints == 0:
            return P
        # Near-duplicate rows: normals compared without units (scaled by the set's scale, so
        # that the bin is rtol for normals and rtol * scale for offsets), and the tightest
        # row of each group is the one kept (sorted by offset first).
        # Near-duplicate normals (binned at rtol, no units): the tightest row of each group
        # is kept (sorted by offset first). No tolerance of the set's scale is needed here:
        # that scale is known only from the vertices.
        order = np.argsort(P.h, kind="stable")
        Hs, hs_ = P.H[order], P.h[order]
        _, first = np.unique(np.round(Hs / (rtol * 10)), axis=0, return_index=True)
        first = np.sort(first)
        P = Polytope(Hs[first], hs_[first])
        P._cache["normalized"] = P  # unit rows already
        for k in ("scale", "bbox"):
            if k in self._cache:
                P._cache[k] = self._cache[k]
        budget.check("redundancy removal")
        hs = P._qhull()
        if hs is not None and np.all(np.isfinite(hs.intersections)):
            tol = rtol * _points_scale(hs.intersections)
            V = _unique_rows(hs.intersections, tol)
            keep, touching = _facet_rows(P.H, P.h, V, tol)
            # The vertex test has an absolute tolerance: drop a row only if the kept rows
            # imply it (never enlarge the set by more than the tolerance).
            keep = _confirm_redundant(P, keep, touching, tol)
            out = Polytope(P.H[keep], P.h[keep])
            out._cache["vertices"] = V
            # the same set, unit rows: its Chebyshev ball is P's
            out._cache["normalized"] = out
            out._cache["cheb"] = P.chebyshev()
            return out
        if P.is_empty(rtol):
            return Polytope(np.zeros((1, self.dim)), np.array([-1.0]))
        keep = np.ones(P.n_constraints, dtype=bool)
        tol = P.tol(rtol)
        for i in range(P.n_constraints):
            budget.check("redundancy removal (LP per row)")
            keep[i] = False
            others = Polytope(P.H[keep], P.h[keep])
            if others.n_constraints == 0 or others.support(P.H[i]) > P.h[i] + tol:
                keep[i] = True
        return Polytope(P.H[keep], P.h[keep])

    # ----- projection -------------------------------------------------------------------
    def eliminate(self, k: int, bound: SupportBound | None = None) -> Polytope:
        """Fourier-Motzkin elimination of variable ``k`` (exact; not reduced).

        Rows combine pairwise (one with a positive, one with a negative coefficient of
        ``x_k``), built in chunks (:data:`aps_offline.budget.CHUNK_BYTES`) with the time
        budget checked between chunks and the memory budget before the result grows.
        ``bound``, if given, over-estimates the support of the projection (see
        :class:`SupportBound`): a combined row whose bound is below its offset by more than
        ``rtol * s`` is implied by rows that stay, and is dropped as soon as it is built.
        """
        P = self.normalized()
        d = self.dim - 1
        a = P.H[:, k]
        pos, neg = a > ZERO_COEF, a < -ZERO_COEF
        zer = ~(pos | neg)
        rows, rhs = [np.delete(P.H[zer], k, axis=1)], [P.h[zer]]
        tol = P.tol()
        n_rows = int(zer.sum())
        if pos.any() and neg.any():
            # Column k is +1 and -1 exactly after the division, so it cancels: drop it first.
            Hp = np.delete(P.H[pos] / a[pos, None], k, axis=1)
            hp = P.h[pos] / a[pos]
            Hn = np.delete(P.H[neg] / -a[neg, None], k, axis=1)
            hn = P.h[neg] / -a[neg]
            per_pos = Hn.shape[0] * (d + 1) * 8 * 3  # combined rows + norms + bound
            if bound is not None:
                per_pos += Hn.shape[0] * 8 * bound.n_points
            step = budget.chunk_rows(Hp.shape[0], per_pos)
            for c0 in range(0, Hp.shape[0], step):
                budget.check("Fourier-Motzkin elimination")
                Hc = (Hp[c0:c0 + step, None, :] + Hn[None, :, :]).reshape(-1, d)
                hc = (hp[c0:c0 + step, None] + hn[None, :]).reshape(-1)
                # Combinations of unit rows whose normals cancel are 0 @ x <= h up to
                # round-off: dropped when h >= 0, an explicit contradiction otherwise.
                flat = np.linalg.norm(Hc, axis=1) <= CANCEL_TOL
                if np.any(flat & (hc < -tol)):
                    return Polytope(np.zeros((1, d)), np.array([-1.0]))
                keep = ~flat
                if bound is not None:
                    keep &= ~bound.implied(Hc, hc, tol)
                rows.append(Hc[keep])
                rhs.append(hc[keep])
                n_rows += int(keep.sum())
                budget.reserve(n_rows * (d + 1) * 8, "Fourier-Motzkin rows")
        return Polytope(np.vstack(rows), np.concatenate(rhs))

    def project(
        self, keep: list[int], method: Literal["auto", "fm", "vertex"] = "auto",
        bounds: Callable[[int], SupportBound | None] | None = None,
    ) -> Polytope:
        """Projection onto the coordinates ``keep`` (in that order), irredundant.

        ``fm``: Fourier-Motzkin, one variable at a time (the last of the dropped coordinates
        first) with redundancy removal in between; ``bounds(r)`` gives the
        :class:`SupportBound` to use when ``r`` dropped coordinates remain after the current
        elimination (or None).
        ``vertex``: convex hull of the projected vertices (bounded, full-dimensional P).
        ``auto``: ``fm`` when one variable is eliminated, ``vertex`` otherwise when possible.
        """
        keep = list(keep)
        drop = [i for i in range(self.dim) if i not in keep]
        if not drop:
            return Polytope(self.H[:, keep], self.h).minimal()
        if self.is_empty():
            return Polytope(np.zeros((1, len(keep))), np.array([-1.0]))
        if method == "auto":
            method = "fm" if len(drop) == 1 else "vertex"
        if method == "vertex":
            from scipy.spatial import QhullError

            try:
                return _hull(self.vertices()[:, keep], self.tol())
            except (ValueError, QhullError):
                method = "fm"  # flat or unbounded: FM handles it
        P = Polytope(self.H[:, keep + drop], self.h)
        if "scale" in self._cache:  # a permutation of the coordinates: the same magnitude
            P._cache["scale"] = self._cache["scale"]
        for _ in drop:
            b = None if bounds is None else bounds(P.dim - 1 - len(keep))
            P = P.eliminate(P.dim - 1, b).minimal()
        return P


class SupportBound:
    """An upper bound on the support function of a set ``T``, for dropping implied rows.

    ``T ⊆ conv(points) x conv(extra)``, with ``points`` in the first ``d`` coordinates and
    ``extra`` in the others (None: no others). The bound of a row ``(a, b)`` is
    ``max_v a @ v + max_u b @ u`` over the rows v of ``points`` and u of ``extra``, exact for
    the product set. A row with bound ``< offset - tol`` is implied by that product set.

    **Contract** (who builds one): the inequalities of ``conv(points) x conv(extra)`` must
    be among the rows that are kept (e.g. the rows of the set ``within`` whose vertices are
    ``points``, and the box rows of the remaining inputs). Then a dropped row is implied by
    rows that stay, and the projection is unchanged.
    """

    def __init__(self, points: np.ndarray, extra: np.ndarray | None = None) -> None:
        self.points = np.asarray(points, dtype=float)
        self.extra = None if extra is None or extra.shape[1] == 0 else np.asarray(extra, float)
        d = self.points.shape[1]
        self.n_points = self.points.shape[0]
        # The bounding box of the points: a cheap first test, O(d) per row.
        self._lo, self._up = self.points.min(axis=0), self.points.max(axis=0)
        self._d = d

    def _extra_support(self, B: np.ndarray) -> np.ndarray:
        if self.extra is None:
            return np.zeros(B.shape[0])
        return np.max(B @ self.extra.T, axis=1)

    def implied(self, H: np.ndarray, h: np.ndarray, tol: float) -> np.ndarray:
        """Boolean mask of the rows ``H_i x <= h_i`` with bound ``< h_i - tol``."""
        d = self._d
        A, B = H[:, :d], H[:, d:]
        ext = self._extra_support(B)
        c, r = (self._lo + self._up) / 2, (self._up - self._lo) / 2
        out = A @ c + np.abs(A) @ r + ext < h - tol
        rest = np.flatnonzero(~out)
        step = budget.chunk_rows(rest.size, 8 * (self.n_points + d))
        for c0 in range(0, rest.size, step):
            idx = rest[c0:c0 + step]
            sup = np.max(A[idx] @ self.points.T, axis=1) + ext[idx]
            out[idx] = sup < h[idx] - tol
        return out


def _facet_rows(H: np.ndarray, h: np.ndarray, V: np.ndarray,
                tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``H x <= h`` that are facets of ``conv(V)``: at least n vertices tight within
    ``10 * tol`` spanning an (n-1)-dimensional affine set. Also returns which rows have any
    tight vertex. Chunked over rows (memory)."""
    k, n = H.shape
    keep = np.zeros(k, dtype=bool)
    touching = np.zeros(k, dtype=bool)
    step = budget.chunk_rows(k, V.shape[0] * 9)  # float64 product + bool mask per entry
    for c0 in range(0, k, step):
        budget.check("facet test")
        tight = np.abs(H[c0:c0 + step] @ V.T - h[c0:c0 + step, None]) <= tol * 10
        counts = tight.sum(axis=1)
        touching[c0:c0 + step] = counts > 0
        for i in np.flatnonzero(counts >= n):
            keep[c0 + i] = _spans_facet(V[tight[i]], n, tol)
    return keep, touching


#: Up to this many rows to confirm, one LP each; more: one Qhull call on the kept rows.
_CONFIRM_BY_LP = 40


def _confirm_redundant(P: Polytope, keep: np.ndarray, touching: np.ndarray,
                       tol: float) -> np.ndarray:
    """Make sure the rows not in ``keep`` are implied by the kept ones (within ``tol``).

    Rows that touch no vertex of P (all vertices ``> 10 * tol`` inside) need no check: if
    the kept rows ``R`` were a strictly larger set than P, some dropped row would be
    irredundant, hence define a facet of P, hence be tight at n of P's vertices. The rows
    that touch a vertex without spanning a facet are checked: the support of each over R
    (one LP each when there are at most ``_CONFIRM_BY_LP``, else the max over R's vertices
    from one Qhull call, from P's Chebyshev centre as P ⊆ R). A row exceeding ``h_i + tol``
    is added to ``keep`` (the worst one first, then R is recomputed).
    """
    from scipy.spatial import HalfspaceIntersection, QhullError

    keep = keep.copy()
    cand = np.flatnonzero(~keep & touching)
    c, _ = P.chebyshev()
    while cand.size:
        budget.check("redundancy confirmation")
        R = Polytope(P.H[keep], P.h[keep])
        VR = None
        if cand.size > _CONFIRM_BY_LP and R.n_constraints > P.dim and R.is_bounded():
            try:
                VR = HalfspaceIntersection(np.hstack([R.H, -R.h[:, None]]), c).intersections
            except QhullError:
                VR = None
        if VR is None or not np.all(np.isfinite(VR)):
            for i in cand:
                budget.check("redundancy confirmation (LP per row)")
                rest = Polytope(P.H[keep], P.h[keep])
                if rest.n_constraints == 0 or rest.support(P.H[i]) > P.h[i] + tol:
                    keep[i] = True
            return keep
        excess = np.empty(cand.size)
        step = budget.chunk_rows(cand.size, 8 * VR.shape[0])
        for c0 in range(0, cand.size, step):
            idx = cand[c0:c0 + step]
            excess[c0:c0 + step] = np.max(P.H[idx] @ VR.T, axis=1) - P.h[idx]
        worst = int(np.argmax(excess))
        if excess[worst] <= tol:
            return keep
        keep[cand[worst]] = True
        cand = np.delete(cand, worst)
    return keep


def _points_scale(V: np.ndarray) -> float:
    """The largest |coordinate| of the points V (rows), at least tiny."""
    return max(float(np.max(np.abs(V))), _TINY) if V.size else _TINY


def _unique_rows(X: np.ndarray, tol: float) -> np.ndarray:
    """Rows of X with near-duplicates (max-norm distance <= tol) merged, order kept."""
    if X.shape[0] == 0:
        return X
    key = np.round(X / max(tol, _TINY) / 10.0)
    _, idx = np.unique(key, axis=0, return_index=True)
    return X[np.sort(idx)]


def _spans_facet(V: np.ndarray, n: int, tol: float) -> bool:
    """True if the points V (on one hyperplane) span an (n-1)-dimensional affine set."""
    if V.shape[0] < n:
        return False
    D = V[1:] - V[0]
    s = np.linalg.svd(D, compute_uv=False)
    return bool(s.size >= n - 1 and s[n - 2] > tol * 10) if n > 1 else True


def _hull(points: np.ndarray, tol: float) -> Polytope:
    """H-representation of the convex hull of ``points`` (full-dimensional), irredundant."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    eq = hull.equations  # normal @ x + offset <= 0, unit normals
    out = _unique_rows(np.hstack([eq[:, :-1], -eq[:, -1:]]), tol)
    return Polytope(out[:, :-1], out[:, -1]).minimal()
