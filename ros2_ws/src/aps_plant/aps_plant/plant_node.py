"""Patient plant node: integrates the model, publishes physical quantities, owns ``/clock``.

It publishes, per step, the truth (model state where there is one, glucose, disturbance,
input) for the monitor and the bag, and the CGM sensor's reading ``cgm_mg_dl``: the only
thing that reaches the controller, through the CGM node.

Parameters: ``system_file``, ``scenario_file``, ``seed`` (-1: the scenario's), ``steps``,
``mode`` (``lockstep``: advance when the pump has delivered u(t); ``realtime``: one step per
``sample_time_min * 60 / rate`` wall seconds, with whatever the pump delivered), ``rate``,
``peer_key_files`` (``pump=PATH``: only deliveries the pump signed infuse), ``auth_key_file``
(the announcer's key: the patient's phone signs its meal announcements; the plant plays it),
``sensor_error_mg_dl`` (linear backend: the CGM reads glucose + v, |v| <= this bound, v
uniform and seeded; 0 = noise-free).

Virtual patients: ``backend`` (``linear``: the system file's model; ``simglucose``: a UVa/Padova
patient, :mod:`aps_plant.patient`, with ``scenario_file`` a patient scenario), ``patient``
(``adolescent#001`` .. ``child#010``), ``max_basal_multiple`` (pump limit, x basal),
``gain_safety_factor`` (F of the van Heusden gain). With a patient's design file
(``aps-design identify``) as ``system_file``, the patient is the design's and the pump delivers
in clinical units (:class:`aps_plant.patient.ClinicalPatientPlant`: temp basal and bolus).

Meals the scenario announces (``announce: true``) are published on ``/meal/announcement`` at
their step, before that step's state: the patient telling the controller (on its phone) what
it counted, never through the CGM.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from aps_common import auth
from aps_common.diagnostics import OK, Status
from aps_common.graph_node import GraphNode
from aps_common.node_main import run_node
from aps_common.params import (
    ParamError,
    declare,
    require_choice,
    require_file,
    require_float,
    require_int,
    require_key_file,
    require_peer_keys,
)
from aps_common.stamp import step_time
from aps_common.topics import CLOCK, MEAL_ANNOUNCEMENT, PLANT_STATE, PUMP_DELIVERY
from aps_msgs.msg import MealAnnouncement, PlantState, PumpDelivery
from aps_offline.system import ConfigError, load_system
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg

from .plant import Plant
from .scenario import disturbance_sequence, load_scenario

BACKENDS = ("linear", "simglucose")
PATIENT_DEFAULTS = {"backend": "linear", "patient": "adolescent#001",
                    "max_basal_multiple": 4.0, "gain_safety_factor": 1.0}

DEFAULTS = {"system_file": "", "scenario_file": "", "seed": -1, "steps": 288,
            "mode": "lockstep", "rate": 600.0, "sensor_error_mg_dl": 0.0, "peer_key_files": "",
            "auth_key_file": ""}


class PlantNode(GraphNode):
    """The plant of the emulated patient."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("plant", upstream=("pump",), **kwargs)
        p = declare(self, DEFAULTS)
        q = declare(self, PATIENT_DEFAULTS)
        backend = require_choice(q, "backend", BACKENDS)
        try:
            system = load_system(require_file(p, "system_file"))
            scenario = (load_scenario(require_file(p, "scenario_file"))
                        if backend == "linear" else None)
        except ConfigError as exc:
            raise ParamError("system_file/scenario_file", str(exc)) from None
        self.steps = require_int(p, "steps", 1)
        self.mode = require_choice(p, "mode", ("lockstep", "realtime"))
        self.rate = require_float(p, "rate", positive=True)
        seed = require_int(p, "seed", -1)
        if backend == "simglucose":
            self.plant = self._patient_plant(system, p, q, seed)
        else:
            seed = scenario.seed if seed < 0 else seed
            x0 = scenario.initial_state
            if x0 is not None and x0.size != system.n:
                raise ParamError("scenario_file", f"initial_state has {x0.size} entries, "
                                 f"expected {system.n}")
            w = disturbance_sequence(scenario.disturbance, system.W, self.steps, seed)
            for ev in self.faults.disturbance:  # fault injection: meals W does not allow
                if 0 <= ev["step"] < self.steps:
                    w[ev["step"]] = np.asarray(ev["w"], dtype=float)
            v_max = require_float(p, "sensor_error_mg_dl", minimum=0.0)
            self.plant = Plant(system, w, x0, v_max, seed)
        self.sample_time_min = system.sample_time_min
        self.input_dim = getattr(self.plant, "input_dim", system.m)
        self.announced: dict[int, list] = {}
        for a in getattr(self.plant, "announcements", []):
            self.announced.setdefault(a.step, []).append(a)
        self.delivered: dict[int, np.ndarray] = {}
        text = p["peer_key_files"]
        peers = require_peer_keys(p, "peer_key_files", ("pump",), bool(text))
        # The announcer's key and counter (kept across a restart: no sequence is reused).
        self.key = require_key_file(p, "auth_key_file")
        self.announcement_sequence = int(self.persisted.get("announcement_sequence", 0))
        self.pump_auth = auth.Verifier(peers["pump"], 12,
                                       int(self.persisted.get("last_delivery_seq", -1)))
        self.output(CLOCK, ClockMsg)
        self.output(PLANT_STATE, PlantState)
        self.output(MEAL_ANNOUNCEMENT, MealAnnouncement)
        self.input(PUMP_DELIVERY, PumpDelivery, self._on_delivery)
        self._timer = None
        self.enable_diagnostics(lambda: plant_status(self.plant.t, self.steps,
                                                     self.plant.glucose()), self.mode)

    def persist_extra(self) -> dict:
        return {"announcement_sequence": self.announcement_sequence,
                "last_delivery_seq": self.pump_auth.last_sequence}

    def _patient_plant(self, system, p: dict, q: dict, seed: int):
        """The simglucose backend (imported only when selected)."""
        from aps_common.profile import run_profile

        from .patient import (
            ClinicalPatientPlant,
            PatientPlant,
            load_patient_scenario,
            patient_names,
        )

        patient = q["patient"]
        if patient not in patient_names():
            raise ParamError("patient", f"unknown virtual patient {patient!r}")
        mult = require_float(q, "max_basal_multiple", minimum=1.0)
        factor = require_float(q, "gain_safety_factor", positive=True)
        if self.faults.disturbance:
            raise ParamError("faults_file", "disturbance faults need the linear backend")
        try:
            scenario = load_patient_scenario(require_file(p, "scenario_file"))
            info = run_profile(p["system_file"]).patient
            if info is not None:
                self.get_logger().info(f"patient {info.patient} (the design file's)")
                return ClinicalPatientPlant(system, info.patient, scenario, self.steps, seed,
                                            info.basal_u_per_h / 60.0)
            return PatientPlant(system, patient, scenario, self.steps, seed, mult, factor)
        except ConfigError as exc:
            raise ParamError("scenario_file", str(exc)) from None
        except ValueError as exc:
            raise ParamError("system_file", str(exc)) from None

    def _on_delivery(self, msg: PumpDelivery) -> bool:
        """The pump's infusion of a step. In the emulation the infusion line and the pump's
        report share the topic, so only what the pump signed infuses (a message a rogue
        node publishes there is not insulin); False: not counted by the barrier."""
        try:
            reason = self.pump_auth.check(auth.delivery_content(msg), bytes(msg.auth_tag),
                                          msg.sequence, msg.step, self.plant.t)
        except (OverflowError, ValueError, TypeError):
            reason = "malformed"
        if reason is not None or len(msg.input) != self.input_dim:
            return False
        self.delivered[msg.step] = np.asarray(msg.input, dtype=float)
        return True

    def _publish_state(self) -> None:
        t = self.plant.t
        stamp = step_time(t, self.sample_time_min)
        self.publish(CLOCK, ClockMsg(clock=stamp))
        for a in self.announced.pop(t, []) if t < self.steps else []:
            self.announcement_sequence += 1
            msg = MealAnnouncement(stamp=stamp, step=t, meal_minute=a.minute,
                                   carbs_g=a.announced_g, sequence=self.announcement_sequence)
            if self.key is not None:
                msg.auth_tag = list(auth.sign(self.key, auth.announcement_content(msg)))
            self.publish(MEAL_ANNOUNCEMENT, msg)
        w = self.plant.disturbance(t) if t < self.steps else np.zeros(self.plant.system.p)
        self.publish(PLANT_STATE, PlantState(
            stamp=stamp, step=t, state=self.plant.x.tolist(), disturbance=w.tolist(),
            input=self.plant.last_u.tolist(), glucose_mg_dl=self.plant.glucose(),
            cgm_mg_dl=self.plant.cgm()))
        self.publish_sync(t)

    def on_start(self, info) -> None:
        self._publish_state()
        if self.mode == "realtime":
            period = self.sample_time_min * 60.0 / self.rate
            self._timer = self.create_timer(period, self._tick,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _advance(self, u: np.ndarray) -> None:
        self.plant.advance(u)
        self.delivered.pop(self.plant.t - 1, None)
        self._publish_state()

    def progress(self) -> None:
        if self.mode != "lockstep":
            return
        while self.plant.t < self.steps and self.barrier.ready(self.plant.t):
            t = self.plant.t
            self.barrier.forget_before(t)
            # The pump->plant link is the infusion itself; a missing record means basal.
            self._advance(self.delivered.get(t, np.zeros(self.input_dim)))

    def _tick(self) -> None:
        if self.plant.t >= self.steps:
            self._timer.cancel()
            return
        t = self.plant.t
        self._advance(self.delivered.get(t, np.zeros(self.input_dim)))


def plant_status(step: int, steps: int, glucose_mg_dl: float) -> list[Status]:
    """The plant's diagnostics: the step reached and the true glucose."""
    return [Status("plant: simulation", OK, f"step {step} of {steps}",
                   {"step": step, "steps": steps, "glucose_mg_dl": glucose_mg_dl})]


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run aps_plant plant`` or ``python -m aps_plant.plant_node``)."""
    return run_node(PlantNode, "plant", args)


if __name__ == "__main__":
    raise SystemExit(main())
