"""The same closed loop in one Python process, without ROS.

Plant, CGM, controller and pump logic are the very classes the nodes use, called in the
order the lockstep barrier enforces. Used as the reference the graph must reproduce and as
the baseline of the graph benchmark.
"""

from __future__ import annotations

from aps_cgm.sensor import CgmLogic
from aps_controller.decision import Controller
from aps_offline.design import Design
from aps_plant.plant import Plant
from aps_plant.scenario import Scenario, disturbance_sequence
from aps_pump.buffer import PumpLogic, ScheduleData


def simulate(design: Design, scenario: Scenario | None, policy: str, steps: int,
             seed: int = -1, schedule: list[int] | None = None, plant=None,
             on_step=None) -> dict:
    """Run ``steps`` steps; returns a trace shaped like the harness's ``trace.json``.

    ``plant``: any object with :class:`Plant`'s interface (``x``, ``disturbance(t)``,
    ``advance(u)``), e.g. a virtual patient (:class:`aps_plant.patient.PatientPlant`); None
    (default) is the linear model driven by ``scenario``. ``on_step(t, plant, decision,
    delivery)`` is called after the plant has advanced past step t (``decision`` is None at
    steps without a transmission).
    """
    system = design.system
    if plant is None:
        seed = scenario.seed if seed < 0 else seed
        plant = Plant(system, disturbance_sequence(scenario.disturbance, system.W, steps, seed),
                      scenario.initial_state)
    cgm = CgmLogic(system.n)
    ctrl = Controller(system, design.C, design.alpha, policy, schedule=schedule,
                      horizon_steps=steps)
    pump = PumpLogic(system.U, system.m)
    trace: dict = {"step": [], "state": [], "disturbance": [], "input": [], "fallback": [],
                   "transmissions": []}
    seq = 0
    for t in range(steps + 1):
        trace["step"].append(t)
        trace["state"].append(plant.x.tolist())
        trace["disturbance"].append(
            plant.disturbance(t).tolist() if t < steps else [0.0] * system.p)
        if t == steps:
            break
        tx = cgm.on_sample(t, plant.x)
        d = None
        if tx is not None:
            trace["transmissions"].append(t)
            d = ctrl.decide(t, tx.state)
            seq += 1
            pump.offer(ScheduleData(t, t, system.m, tuple(d.inputs.reshape(-1)),
                                    d.next_transmission_step, seq, policy))
            cgm.on_request(tx.sequence, d.next_transmission_step)
        dl = pump.deliver(t)
        trace["input"].append(dl.u.tolist())
        trace["fallback"].append(dl.fallback)
        plant.advance(dl.u)
        if on_step is not None:
            on_step(t, plant, d, dl)
    trace["input"].append(None)
    trace["fallback"].append(None)
    return trace
