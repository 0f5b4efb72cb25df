"""Open-loop experiments on a simglucose virtual patient, 5-min steps, through the pump model.

An experiment is a plan per 5-min step: a basal rate [U/min], a bolus [U] and carbohydrate
[g] eaten (all at the step's first minute, as :class:`aps_plant.patient.PatientPlant` feeds
simglucose's meals). The pump (:mod:`aps_common.pump_model`, default Insulet) delivers
``basal(rate) + bolus_rate(bolus / 5)`` U/min for the step's five 1-min ODE steps. Returns
simglucose's BG (its subcutaneous glucose ``Gsub``) at every step boundary and, when a sensor
seed is given, the GuardianRT CGM reading too.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

MIN_PER_STEP = 5
STEPS_PER_DAY = 288


@dataclass
class Plan:
    """Per-step inputs of an experiment: basal [U/min], bolus [U], carbs [g] (length steps)."""

    basal_u_per_min: np.ndarray
    bolus_u: np.ndarray
    carbs_g: np.ndarray
    description: str = ""
    events: list = field(default_factory=list)

    @property
    def steps(self) -> int:
        """Number of 5-min steps."""
        return int(self.basal_u_per_min.size)

    @classmethod
    def basal_only(cls, steps: int, basal: float, description: str = "") -> Plan:
        """``steps`` steps at the basal rate, no bolus, no meal."""
        return cls(np.full(steps, float(basal)), np.zeros(steps), np.zeros(steps), description)

    def temp_basal(self, start: int, length: int, rate: float) -> Plan:
        """Set the basal rate [U/min] on steps ``start .. start+length-1``."""
        self.basal_u_per_min[start:start + length] = rate
        self.events.append({"temp_basal": {"step": start, "steps": length,
                                           "u_per_h": round(rate * 60, 4)}})
        return self

    def bolus(self, step: int, units: float) -> Plan:
        """A bolus of ``units`` U at ``step``."""
        self.bolus_u[step] += units
        self.events.append({"bolus": {"step": step, "u": round(units, 4)}})
        return self

    def meal(self, step: int, grams: float) -> Plan:
        """``grams`` of carbohydrate at ``step``."""
        self.carbs_g[step] += grams
        self.events.append({"meal": {"step": step, "g": round(grams, 3)}})
        return self


def run_plan(patient: str, plan: Plan, pump: str = "Insulet", sensor_seed: int | None = None,
             sensor: str = "GuardianRT") -> dict[str, np.ndarray]:
    """Run ``plan`` on ``patient`` from simglucose's steady state.

    Returns ``bg`` and (with ``sensor_seed``) ``cgm`` [mg/dL], both of length steps + 1
    (sample t is taken at the start of step t), and the delivered ``insulin_u_per_min``
    (length steps, basal + bolus rate).
    """
    from aps_common.pump_model import PumpModel
    from aps_plant.patient import make_patient
    from simglucose.patient.t1dpatient import Action

    for name in ("simglucose.patient.t1dpatient", "simglucose.sensor.cgm"):
        logging.getLogger(name).setLevel(logging.WARNING)
    p = make_patient(patient)
    pm = PumpModel.named(pump)
    cgm_sensor = None
    if sensor_seed is not None:
        from simglucose.sensor.cgm import CGMSensor

        cgm_sensor = CGMSensor.withName(sensor, seed=int(sensor_seed))
    n = plan.steps
    bg = np.empty(n + 1)
    cgm = np.empty(n + 1) if cgm_sensor is not None else None
    ins = np.empty(n)
    bg[0] = p.observation.Gsub
    if cgm is not None:
        cgm[0] = cgm_sensor.measure(p)
    for t in range(n):
        rate = pm.basal(plan.basal_u_per_min[t]) + pm.bolus_rate(plan.bolus_u[t] / MIN_PER_STEP)
        ins[t] = rate
        carbs = float(plan.carbs_g[t])
        for k in range(MIN_PER_STEP):
            p.step(Action(CHO=carbs if k == 0 else 0.0, insulin=rate))
        bg[t + 1] = p.observation.Gsub
        if cgm is not None:
            cgm[t + 1] = cgm_sensor.measure(p)
    out = {"bg": bg, "insulin_u_per_min": ins}
    if cgm is not None:
        out["cgm"] = cgm
    return out
