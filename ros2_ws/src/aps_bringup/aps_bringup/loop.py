"""The same closed loop in one Python process, without ROS.

Plant, CGM, controller (with its observer and estimator) and pump logic are the very classes
the nodes use, called in the order the lockstep barrier enforces. Used as the reference the
graph must reproduce, as the baseline of the graph benchmark, and by the cohort study.

``feedback``: ``output`` (default) is the real network: the CGM sends glucose samples and the
controller estimates the state from them and the delivered inputs; ``state`` is the paper's
idealization, the controller given the true state x(t) (the reference the output-feedback
loop must reproduce on the linear model with a noise-free sensor).
"""

from __future__ import annotations

import time

import numpy as np
from aps_cgm.sensor import CgmLogic
from aps_controller.decision import Controller
from aps_controller.estimator import StateEstimator
from aps_controller.observer import Observer
from aps_offline.design import Design
from aps_plant.plant import Plant
from aps_plant.scenario import Scenario, disturbance_sequence
from aps_pump.buffer import PumpLogic, ScheduleData

FEEDBACK = ("output", "state")


def simulate(design: Design, scenario: Scenario | None, policy: str, steps: int,
             seed: int = -1, schedule: list[int] | None = None, plant=None,
             on_step=None, feedback: str = "output", estimator: str = "exact",
             sensor_error_mg_dl: float = 0.0, controller: Controller | None = None,
             timings: list[tuple[float, float]] | None = None) -> dict:
    """Run ``steps`` steps; returns a trace shaped like the harness's ``trace.json``.

    ``plant``: any object with :class:`Plant`'s interface (``x``, ``cgm()``,
    ``disturbance(t)``, ``advance(u)``, ``last_u``), e.g. a virtual patient
    (:class:`aps_plant.patient.PatientPlant`); None (default) is the linear model driven by
    ``scenario`` with a CGM error bound ``sensor_error_mg_dl``. ``on_step(t, plant, decision,
    delivery)`` is called after the plant has advanced past step t (``decision`` is None at
    steps without a transmission). ``controller``: a prebuilt controller (e.g. tightened for
    a sensor error), else one is built from ``design``. ``timings``: if given, the wall and the
    thread CPU time [s] of each transmission's handling (merge the samples, estimate,
    decide) are appended.
    """
    if feedback not in FEEDBACK:
        raise ValueError(f"unknown feedback {feedback!r}; expected one of {FEEDBACK}")
    system = design.system
    if plant is None:
        seed = scenario.seed if seed < 0 else seed
        plant = Plant(system, disturbance_sequence(scenario.disturbance, system.W, steps, seed),
                      scenario.initial_state, sensor_error_mg_dl, seed)
    cgm = CgmLogic()
    ctrl = controller or Controller(system, design.C, design.alpha, policy, schedule=schedule,
                                    horizon_steps=steps)
    observer = Observer(system, StateEstimator(system, estimator), record=True)
    # A patient's pump infuses only rates 0 .. max_rate: the pump logic delivers (and
    # reports) what it can infuse, as the pump node does with its infusion_limits.
    pump = PumpLogic(system.U, system.m, limits=getattr(plant, "limits", None))
    trace: dict = {"step": [], "state": [], "disturbance": [], "input": [], "fallback": [],
                   "transmissions": [], "estimate": {}, "samples_per_transmission": []}
    seq = 0
    for t in range(steps + 1):
        trace["step"].append(t)
        trace["state"].append(np.asarray(plant.x).tolist())
        trace["disturbance"].append(
            plant.disturbance(t).tolist() if t < steps else [0.0] * system.p)
        if t == steps:
            break
        tx = cgm.on_sample(t, plant.cgm())
        d = None
        if tx is not None:
            t0, c0 = time.perf_counter(), time.thread_time()
            trace["transmissions"].append(t)
            trace["samples_per_transmission"].append(len(tx.samples))
            observer.add_samples([(s.step, s.glucose_mg_dl) for s in tx.samples])
            x_hat = observer.estimate(t)
            trace["estimate"][t] = x_hat.tolist()
            d = ctrl.decide(t, plant.x if feedback == "state" else x_hat)
            if timings is not None:
                timings.append((time.perf_counter() - t0, time.thread_time() - c0))
            observer.add_plan(t, d.inputs)
            seq += 1
            pump.offer(ScheduleData(t, t, system.m, tuple(d.inputs.reshape(-1)),
                                    d.next_transmission_step, seq, policy))
            cgm.on_request(tx.sequence, d.next_transmission_step)
        dl = pump.deliver(t)
        trace["input"].append(dl.u.tolist())
        trace["fallback"].append(dl.fallback)
        plant.advance(dl.u)
        # The pump's delivery report, as the pump node publishes it: what it infused.
        observer.add_delivery(t, dl.u)
        if on_step is not None:
            on_step(t, plant, d, dl)
    trace["input"].append(None)
    trace["fallback"].append(None)
    # Every step's estimate, as the controller has it at its latest transmission (steps
    # after the last transmission are estimated from the samples the CGM still holds).
    last = cgm.buffer
    observer.add_samples([(s.step, s.glucose_mg_dl) for s in last
                          if s.step > observer.estimator.step])
    observer.estimate(steps - 1)
    trace["estimate_all"] = [observer.history[t].tolist() for t in range(steps)]
    return trace
