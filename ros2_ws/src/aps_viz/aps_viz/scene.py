"""The 3-D scene Foxglove shows: C∞ as a mesh, the current state, its path, the transmissions.

Plain functions and data (no ROS): :func:`triangles` turns a 3-D polytope into a triangle list
(each facet of :func:`aps_offline.figures.faces` fanned from its first vertex);
:class:`Scene` accumulates the states and transmission instants of a run and
:meth:`Scene.update` builds a ``foxglove.SceneUpdate`` in its JSON form (the schema Foxglove's
3-D panel draws): in full for a new client, then only what changed (entities persist in the
viewer by id), so that an update costs the same at the end of a day as at its start. Coordinates are the model state [mg/dL] times ``scale`` [m per mg/dL], so
that a set of ±30 mg/dL is a few metres across in the viewer.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
from aps_offline.figures import faces
from aps_offline.polytope import Polytope

SCENE_TOPIC = "/viz/scene"
SCHEMA_NAME = "foxglove.SceneUpdate"
FRAME = "state_space"
DEFAULT_SCALE = 0.05
#: A minimal JSON schema: Foxglove picks the panel by the schema name; the fields are
#: foxglove.SceneUpdate's (https://docs.foxglove.dev/docs/sdk/schemas/scene-update).
JSON_SCHEMA = json.dumps({"title": SCHEMA_NAME, "type": "object"}).encode()
IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
LINE_STRIP, LINE_LIST = 0, 2


def projected(C: Polytope) -> Polytope | None:
    """The 3-D set to draw: C itself (n = 3), its projection on (x1, x2, x3) (n > 3), or None
    (n < 3: no 3-D scene)."""
    if C.dim == 3:
        return C
    if C.dim > 3:
        return C.project([0, 1, 2])
    return None


def triangles(P: Polytope) -> np.ndarray:
    """``(3 k, 3)`` points: k triangles covering the boundary of the 3-D polytope ``P``."""
    out = []
    for face in faces(P):
        ring = [face[0]]
        for v in face[1:]:  # drop the padding (repeats of the last vertex)
            if not np.allclose(v, ring[-1]):
                ring.append(v)
        for a, b in itertools.pairwise(ring[1:]):
            out += [ring[0], a, b]
    return np.array(out).reshape(-1, 3)


def _point(p: np.ndarray, scale: float) -> dict:
    return {"x": float(p[0]) * scale, "y": float(p[1]) * scale, "z": float(p[2]) * scale}


def _time(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _color(r: float, g: float, b: float, a: float) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


def _entity(eid: str, stamp_ns: int, **prims: list) -> dict:
    e = {"timestamp": _time(stamp_ns), "frame_id": FRAME, "id": eid,
         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                 "models"):
        e[kind] = prims.get(kind, [])
    return e


def _spheres(points: list[np.ndarray], size: float, color: dict, scale: float) -> list[dict]:
    return [{"pose": {**IDENTITY, "position": _point(p, scale)},
             "size": {"x": size, "y": size, "z": size}, "color": color} for p in points]


class Scene:
    """What the scene shows of a run: the set's mesh, the state now, its path so far and the
    states at the transmission instants (3-D: the first three state coordinates)."""

    def __init__(self, C: Polytope, scale: float = DEFAULT_SCALE) -> None:
        P = projected(C)
        if P is None:
            raise ValueError(f"a 3-D scene needs a state of dimension >= 3, got {C.dim}")
        self.scale = scale
        self.mesh = triangles(P)
        self.vertices = P.vertices()
        self.state: np.ndarray | None = None
        self.path: list[np.ndarray] = []
        self.transmissions: list[np.ndarray] = []
        self._tx_steps: set[int] = set()
        self._states: dict[int, np.ndarray] = {}
        self._tx_at: dict[int, np.ndarray] = {}
        self._new_segments: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._new_tx: list[tuple[int, np.ndarray]] = []

    def on_state(self, step: int, x: list[float]) -> None:
        """The state of ``step`` (empty: the plant has no model state; ignored)."""
        if len(x) < 3:
            return
        p = np.asarray(x[:3], dtype=float)
        if self.state is not None:
            self._new_segments.append((step, self.state, p))
        self.state = p
        self.path.append(p)
        self._states[step] = p
        if step in self._tx_steps:
            self._mark(step, p)

    def on_transmission(self, step: int) -> None:
        """A CGM transmission at ``step``: marked at the state of that step (now, or once
        that state arrives)."""
        if step in self._tx_steps:
            return
        self._tx_steps.add(step)
        if step in self._states:
            self._mark(step, self._states[step])

    def _mark(self, step: int, p: np.ndarray) -> None:
        self.transmissions.append(p)
        self._new_tx.append((step, p))
        self._tx_at[step] = p

    def update(self, stamp_ns: int, full: bool = False) -> dict:
        """The SceneUpdate (JSON form) at ``stamp_ns``. Entities persist in the viewer until
        replaced (same id), so an update carries only what changed since the previous one:
        the state, the new path segments and transmission marks. ``full``: everything (the
        mesh, the whole path as one line, every mark), for a client that just subscribed."""
        s = self.scale
        ents = []
        if full:
            ents.append(_entity("invariant_set", stamp_ns, triangles=[{
                "pose": IDENTITY, "points": [_point(p, s) for p in self.mesh],
                "color": _color(0.2, 0.45, 0.9, 0.25), "colors": [], "indices": []}]))
            if len(self.path) > 1:
                ents.append(self._line("path", stamp_ns, self.path))
            marks = sorted(self._tx_at.items(), key=lambda kv: kv[0])
            self._new_segments = []
        else:
            ents += [self._line(f"path/{k}", stamp_ns, [a, b]) for k, a, b in self._new_segments]
            marks = self._new_tx
        ents += [_entity(f"tx/{k}", stamp_ns, spheres=_spheres(
            [p], 0.08, _color(1.0, 0.6, 0.0, 1.0), s)) for k, p in marks]
        self._new_segments, self._new_tx = [], []
        if self.state is not None:
            ents.append(_entity("state", stamp_ns, spheres=_spheres(
                [self.state], 0.15, _color(0.85, 0.1, 0.1, 1.0), s)))
        return {"deletions": [], "entities": ents}

    def _line(self, eid: str, stamp_ns: int, points: list[np.ndarray]) -> dict:
        return _entity(eid, stamp_ns, lines=[{
            "type": LINE_STRIP, "pose": IDENTITY, "thickness": 2.0, "scale_invariant": True,
            "points": [_point(p, self.scale) for p in points],
            "color": _color(0.5, 0.5, 0.5, 0.8), "colors": [], "indices": []}])
