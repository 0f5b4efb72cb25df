"""Disturbance (meal) scenarios: YAML files under ``scenarios/``, seeded, reproducible.

Schema::

    name: paper_day
    seed: 42                      # default seed; a run's --seed overrides it
    initial_state: [0, 0, 0]      # x(0), deviation units (mg/dL); default 0
    disturbance:
      type: random | meals | worst_case
      # random:     w(t) uniform in W (seeded)
      # meals:      list of {step, duration, value}: w = value for `duration` steps from `step`
      #             (repeating every `period` steps if given, e.g. 288 for daily meals),
      #             plus optional seeded `noise: {low, high}` added; the sum is clipped into W
      # worst_case: w(t) = the vertex of W given by `value` (`upper`, `lower` or a list)
      meals: [{step: 84, duration: 6, value: 10}]
      period: 288
      noise: {low: 0.0, high: 2.0}
      allow_outside_W: false      # true only for fault scenarios (meals larger than W)

``disturbance_sequence(spec, W, steps, seed)`` gives the (steps, p) array, a pure function of
its arguments, so the same seed always gives the same meals.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from aps_offline.polytope import Polytope
from aps_offline.system import ConfigError, System, read_yaml_mapping

KINDS = ("random", "meals", "worst_case")
TOP_KEYS = ("name", "seed", "initial_state", "disturbance")
DISTURBANCE_KEYS = ("type", "meals", "period", "noise", "value", "allow_outside_W")
#: Ranges checked at load (with the limits in the error): seeds as numpy's SeedSequence
#: takes them from every node, the initial state in mg/dL deviation (glucose itself is
#: below 10^3 mg/dL; 1e308 stalled the controller's LPs), meal values and noise bounds in
#: the model's disturbance units, and steps (10^7 steps = 95 years of 5-minute steps).
MAX_SEED = 2**32 - 1
MAX_STATE = 1e4
MAX_VALUE = 1e6
MAX_STEP = 10**7


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario file."""

    name: str
    seed: int
    initial_state: np.ndarray | None
    disturbance: dict
    text: str


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (errors are one-line :class:`ConfigError`)."""
    doc, text, src = read_yaml_mapping(path)
    unknown = [str(k) for k in doc if k not in TOP_KEYS]
    if unknown:  # a typo ("seeds:") must not silently run the default
        raise ConfigError(unknown[0], f"unknown key (known: {', '.join(TOP_KEYS)})", src)
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ConfigError("seed", f"must be an integer in [0, {MAX_SEED}]", src)
    x0 = doc.get("initial_state")
    if x0 is not None:
        if not isinstance(x0, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in x0
        ):
            raise ConfigError("initial_state", "must be a list of numbers", src)
        if not all(abs(v) <= MAX_STATE for v in x0):  # also NaN; before float(): no overflow
            raise ConfigError("initial_state", f"entries must be finite and in [-{MAX_STATE:g}, "
                              f"{MAX_STATE:g}] (mg/dL deviation)", src)
        x0 = np.array(x0, dtype=float)
    dist = doc.get("disturbance")
    if not isinstance(dist, dict):
        raise ConfigError("disturbance", "missing or not a mapping", src)
    unknown = [str(k) for k in dist if k not in DISTURBANCE_KEYS]
    if unknown:
        raise ConfigError(f"disturbance.{unknown[0]}",
                          f"unknown key (known: {', '.join(DISTURBANCE_KEYS)})", src)
    if dist.get("type") not in KINDS:
        raise ConfigError("disturbance.type", f"must be one of {', '.join(KINDS)}", src)
    if dist["type"] == "meals":
        meals = dist.get("meals")
        if not isinstance(meals, list) or not meals:
            raise ConfigError("disturbance.meals", "must be a non-empty list", src)
        for i, m in enumerate(meals):
            f = f"disturbance.meals[{i}]"
            if not isinstance(m, dict) or not {"step", "value"} <= set(m):
                raise ConfigError(f, "needs step and value", src)
            if not _is_int(m["step"]) or not 0 <= m["step"] <= MAX_STEP:
                raise ConfigError(f"{f}.step", f"must be an integer in [0, {MAX_STEP}]", src)
            if not _is_int(m.get("duration", 1)) or not 1 <= m.get("duration", 1) <= MAX_STEP:
                raise ConfigError(f"{f}.duration", f"must be an integer in [1, {MAX_STEP}]",
                                  src)
            if not _is_vector(m["value"]):
                raise ConfigError(f"{f}.value", "must be a number or a list of numbers in "
                                  f"[-{MAX_VALUE:g}, {MAX_VALUE:g}]", src)
        if not _is_int(dist.get("period", 0)) or not 0 <= dist.get("period", 0) <= MAX_STEP:
            raise ConfigError("disturbance.period", f"must be an integer in [0, {MAX_STEP}]",
                              src)
        noise = dist.get("noise")
        if noise is not None and (not isinstance(noise, dict) or set(noise) - {"low", "high"}
                                  or not all(_is_vector(noise.get(k, 0.0))
                                             for k in ("low", "high"))):
            raise ConfigError("disturbance.noise", "must be {low: number, high: number}, "
                              f"numbers in [-{MAX_VALUE:g}, {MAX_VALUE:g}]", src)
    if dist["type"] == "worst_case":
        v = dist.get("value", "upper")
        if v not in ("upper", "lower") and not (isinstance(v, list) and _is_vector(v)):
            raise ConfigError("disturbance.value", "must be upper, lower or a list of numbers",
                              src)
    return Scenario(str(doc.get("name", Path(path).stem)), seed, x0, dist, text)


def check_scenario_file(path: str | Path, system: System) -> None:
    """The scenario check of a run on the paper's model (:mod:`aps_common.profile`): the file
    loads and fits ``system``; one-line ConfigErrors."""
    check_scenario_for_system(load_scenario(path), system)


def check_scenario_for_system(scenario: Scenario, system: System) -> None:
    """Refuse a scenario whose vectors do not fit ``system`` (before any node starts): an
    initial state of the wrong length, meal values or noise bounds neither scalar nor of the
    disturbance's length."""
    src = scenario.name
    if scenario.initial_state is not None and scenario.initial_state.size != system.n:
        raise ConfigError("initial_state", f"has {scenario.initial_state.size} entries, the "
                          f"system has {system.n} states", src)
    dist = scenario.disturbance
    vectors = [(f"disturbance.meals[{i}].value", m["value"])
               for i, m in enumerate(dist.get("meals") or [])]
    vectors += [(f"disturbance.noise.{k}", (dist.get("noise") or {}).get(k, 0.0))
                for k in ("low", "high")]
    for where, v in vectors:
        if isinstance(v, list) and len(v) not in (1, system.p):
            raise ConfigError(where, f"has {len(v)} entries, the system has {system.p} "
                              "disturbances", src)
    v = dist.get("value")
    if dist["type"] == "worst_case" and isinstance(v, list) and len(v) != system.p:
        raise ConfigError("disturbance.value", f"has {len(v)} entries, the system has "
                          f"{system.p} disturbances", src)


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_vector(v: object) -> bool:
    """A number or a non-empty list of numbers, each in [-MAX_VALUE, MAX_VALUE] (so finite;
    compared as Python numbers: a 400-digit integer is refused, not overflowed)."""
    items = v if isinstance(v, list) else [v]
    return bool(items) and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and abs(x) <= MAX_VALUE
        for x in items)


def _box(W: Polytope) -> tuple[np.ndarray, np.ndarray]:
    box = W.box()
    if box is not None:  # its own bounds (what the vertices give, without Qhull and LPs)
        return box
    V = W.vertices()
    return V.min(axis=0), V.max(axis=0)


def disturbance_sequence(spec: dict, W: Polytope, steps: int, seed: int) -> np.ndarray:
    """The disturbance w(0..steps-1) as a ``(steps, p)`` array, deterministic in ``seed``."""
    lo, up = _box(W)
    p = lo.size
    rng = np.random.default_rng(seed)
    kind = spec["type"]
    if kind == "random":
        # Uniform in W: rejection sampling from W's bounding box (exact for boxes).
        out = np.empty((steps, p))
        for t in range(steps):
            while True:
                w = rng.uniform(lo, up)
                if W.contains_point(w):
                    out[t] = w
                    break
        return out
    if kind == "worst_case":
        v = spec.get("value", "upper")
        w = up if v == "upper" else lo if v == "lower" else np.asarray(v, dtype=float)
        out = np.tile(w, (steps, 1))
        return out if spec.get("allow_outside_W", False) else np.clip(out, lo, up)
    out = np.zeros((steps, p))
    period = int(spec.get("period", 0)) or None
    for m in spec["meals"]:
        dur = int(m.get("duration", 1))
        val = np.broadcast_to(np.asarray(m["value"], dtype=float), (p,))
        starts = range(int(m["step"]), steps, period) if period else [int(m["step"])]
        for s in starts:
            out[s:s + dur] += val
    noise = spec.get("noise")
    if noise:
        out += rng.uniform(float(noise.get("low", 0.0)), float(noise.get("high", 0.0)),
                           size=(steps, p))
    if not spec.get("allow_outside_W", False):
        out = np.clip(out, lo, up)
    return out
