"""The paper's decision side of the controller node: the state estimate from the CGM's
samples and the pump's reports (:mod:`aps_controller.observer`, :mod:`aps_controller.
estimator`), then :meth:`aps_controller.decision.Controller.decide` on it (policy -> horizon
-> robust QP). Plain Python: the node (:mod:`aps_controller.controller_node`) feeds it.

Parameters it reads (the node's): ``policy``, ``schedule``, ``adaptive_max``, ``rho``,
``tail_steps``, ``schedule_copies``, ``estimator``, ``initial_state``, ``sensor_error_mg_dl``
(the controller refuses to start when α(v_max) = 0, :mod:`aps_offline.output_feedback`),
``qp_cache``, ``steps``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from aps_common.params import ParamError, require_choice, require_float, require_int
from aps_offline.schedule import ScheduleError

from .decision import Controller, Decision
from .estimator import KINDS as ESTIMATORS
from .estimator import StateEstimator
from .observer import Observer
from .qp_cache import cache_dir as qp_cache_dir
from .side import Estimate, Event, Outcome


def parse_initial_state(value: object, n: int) -> list[float]:
    """The ``initial_state`` parameter: ``flat`` (empty list) or n comma-separated numbers."""
    if not isinstance(value, str):
        raise ParamError("initial_state", "must be 'flat' or comma-separated numbers")
    if value.strip() == "flat":
        return []
    try:
        x0 = [float(v) for v in value.split(",")]
    except ValueError:
        raise ParamError("initial_state", f"{value!r} is not 'flat' or numbers") from None
    if len(x0) != n or not all(math.isfinite(v) for v in x0):
        raise ParamError("initial_state", f"needs {n} finite numbers, got {value!r}")
    return x0


def check_sensor_error(design: Any, v_max: float) -> None:
    """Refuse a CGM error bound under which no open-loop plan is safe (α(v_max) = 0)."""
    if v_max <= 0:
        return
    from aps_offline.output_feedback import safe_time_with_error

    r = safe_time_with_error(design.system, design.C, v_max)
    if r.alpha < 1:
        box = ", ".join(f"{x:.3g}" for x in r.error_box)
        raise ParamError("sensor_error_mg_dl", (
            f"alpha({v_max:g} mg/dL) = 0: with this CGM error the {r.estimator} "
            f"estimator's error box [{box}] mg/dL does not fit C∞, so no open-loop "
            "plan is safe (docs/graph.md, 'Output feedback')"))


class PaperSide:
    """The paper's controller on its estimator's state (see the module docstring)."""

    #: Reports from before a restart are still wanted: the estimate resumes where its saved
    #: state left off, which may be steps before this process started.
    delivery_history = True

    def __init__(self, p: dict, design: Any, persisted: dict, **_: Any) -> None:
        policy = p["policy"]
        steps = require_int(p, "steps", 1)
        check_sensor_error(design, require_float(p, "sensor_error_mg_dl", minimum=0.0))
        cache = p["qp_cache"]
        if not isinstance(cache, str):
            raise ParamError("qp_cache", "must be a directory path, '' or 'none'")
        try:
            self.ctrl = Controller(design.system, design.C, design.alpha, policy,
                                   schedule=list(p["schedule"]) if policy == "schedule" else None,
                                   horizon_steps=steps,
                                   adaptive_max=require_int(p, "adaptive_max", 0) or None,
                                   rho=require_float(p, "rho", minimum=0.0),
                                   tail_steps=require_int(p, "tail_steps", 0),
                                   schedule_copies=require_int(p, "schedule_copies", 0) or None,
                                   qp_cache_dir=None if cache == "none" else (
                                       Path(cache) if cache else qp_cache_dir()))
        except (ScheduleError, ValueError) as exc:
            name = "schedule" if isinstance(exc, ScheduleError) else "policy"
            raise ParamError(name, str(exc)) from None
        self.design = design
        self.input_dim = design.system.m
        self._p = p
        self._persisted = persisted

    def start(self) -> None:
        """The estimator (after the node's own parameters) and the warm QPs."""
        p, design = self._p, self.design
        kind = require_choice(p, "estimator", ESTIMATORS)
        x0 = parse_initial_state(p["initial_state"], design.system.n)
        try:
            est = StateEstimator(design.system, kind, np.asarray(x0) if x0 else None)
        except ValueError as exc:
            raise ParamError("estimator", str(exc)) from None
        self.observer = Observer(design.system, est)
        self.observer.restore(self._persisted.get("observer", {}))
        # Build and warm the QPs before the run so the first decision is as fast as the rest.
        z = np.zeros(design.system.n)
        self.ctrl.decide(0, z)  # the problem this policy solves inside C∞
        self.ctrl.planner.plan(z, self.ctrl.alpha + self.ctrl.tail_steps, hard_steps=0)

    @property
    def policy_name(self) -> str:
        return self.ctrl.policy

    def describe(self) -> str:
        d = self.design
        capped = (" (alpha_capped: X_j = C∞ still held at the cap, so this is a lower bound "
                  "on the safe time and is used as such)") if d.alpha_capped else ""
        return (f"policy {self._p['policy']}, alpha {d.alpha}{capped}, "
                f"C∞ with {d.C.n_constraints} facets")

    def add_samples(self, samples: Sequence[tuple[int, float]]) -> str | None:
        return self.observer.add_samples(samples)

    def add_delivery(self, step: int, inputs: Sequence[float]) -> None:
        self.observer.add_delivery(step, list(inputs))

    def not_delivered(self, step: int) -> None:
        self.observer.mark_not_delivered(step)

    def has_delivery(self, step: int) -> bool:
        return step in self.observer.delivered

    def announce(self, step: int, carbs_g: float) -> None:
        """The paper's controller has no meal input: nothing to do."""

    def decide(self, step: int) -> Outcome:
        x = self.observer.estimate(step)
        t0 = time.perf_counter()
        d: Decision = self.ctrl.decide(step, x)
        latency = (time.perf_counter() - t0) * 1e3
        self.observer.add_plan(step, d.inputs)
        est = self.observer.estimator
        after = () if d.inside_invariant else (Event(
            "STATE_OUTSIDE_INVARIANT",
            "estimated state outside C∞: transmitting every step until back inside"),)
        return Outcome(Estimate(x.tolist(), est.kind, est.assumed_inputs, est.samples_used,
                                d.inside_invariant),
                       d.inputs.reshape(-1).tolist(), self.ctrl.system.m,
                       d.next_transmission_step, d.copies, d, latency, after=after)

    def snapshot(self) -> dict:
        return {"observer": self.observer.snapshot()}
