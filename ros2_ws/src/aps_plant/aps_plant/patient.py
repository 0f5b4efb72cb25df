"""A simglucose (UVa/Padova) virtual patient as the plant, in place of the linear model.

:class:`PatientPlant` has the role of :class:`aps_plant.plant.Plant`: ``advance(u)`` takes the
input in model units, delivers it as an insulin rate for one 5-min step (constant rate, the
patient's ODE integrated at simglucose's 1-min steps, meals eaten at 5 g/min as simglucose
does), then takes one CGM sample (simglucose's sensor model, GuardianRT by default: 5-min
sample time, seeded noise). Units (see :mod:`aps_plant.mapping`):

* ``rate = clip(basal + scale * u, 0, max_basal_multiple * basal)`` U/min, ``scale`` from the
  patient's total daily insulin; the delivered rate in model units is ``last_u``.
* ``cgm()`` is the CGM reading [mg/dL] (what the CGM node samples); ``glucose()`` and
  ``bg`` are simglucose's blood glucose (its ``BG``, the subcutaneous glucose Gsub) used for
  the outcome metrics.
* ``x`` is empty: a patient has no state in the linear model's coordinates. The model state is
  the controller's estimate (:mod:`aps_controller.estimator`), from the CGM samples and the
  delivered insulin, as in a real CGM-controller-pump network.
* ``disturbance(t)`` is the carbohydrate [g] the scenario announces in step t (the meal, not
  a model-unit w; meals are unannounced to the controller).

The first sample is taken at t = 0 with the patient at its steady state on basal
(simglucose's initial state, glucose Gb, which is not 110 mg/dL for most patients).
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
from aps_offline.system import ConfigError, System, read_yaml_mapping

from . import mapping
from .announce import announcements

#: OpenAPS's "current basal safety multiplier": the highest temporary basal rate is 4x basal.
MAX_BASAL_MULTIPLE = 4.0
MINUTES_PER_DAY = 1440
START_TIME = datetime(2025, 1, 1, 0, 0)  # runs start at midnight (meal times are clock times)


@functools.lru_cache(maxsize=1)
def _tables():
    """simglucose's parameter tables (shipped inside the package: no download)."""
    from importlib.resources import files

    import pandas as pd

    base = files("simglucose") / "params"
    return (pd.read_csv(base / "vpatient_params.csv"), pd.read_csv(base / "Quest.csv"),
            pd.read_csv(base / "sensor_params.csv"))


def patient_names() -> list[str]:
    """The 30 virtual patients: adolescent#001..010, adult#001..010, child#001..010."""
    return [str(n) for n in _tables()[0]["Name"]]


def select_patients(spec: str, option: str = "--patients") -> list[str]:
    """``all``, a group (``adolescent``, ``adult``, ``child``) or a comma-separated list of
    patients, in order, each once; ValueError naming ``option`` for an unknown one."""
    names = patient_names()
    out: list[str] = []
    for item in [s.strip() for s in spec.split(",") if s.strip()]:
        if item == "all":
            out += names
        elif item in ("adolescent", "adult", "child"):
            out += [n for n in names if n.startswith(item + "#")]
        elif item in names:
            out.append(item)
        else:
            raise ValueError(f"{option}: unknown patient or group {item!r}")
    return list(dict.fromkeys(out))


def patient_info(name: str) -> dict:
    """Body weight, basal [U/min], TDI [U/day], CR, CF and Gb of a virtual patient."""
    vp, quest, _ = _tables()
    if name not in set(vp["Name"]):
        raise ValueError(f"unknown patient {name!r}; expected one of adolescent#001..010, "
                         "adult#001..010, child#001..010")
    p = vp.loc[vp["Name"] == name].iloc[0]
    q = quest.loc[quest["Name"] == name].iloc[0]
    return {"name": name, "body_weight_kg": float(p["BW"]),
            "basal_u_per_min": mapping.basal_u_per_min(float(p["u2ss"]), float(p["BW"])),
            "tdi_u_per_day": float(q["TDI"]), "cr_g_per_u": float(q["CR"]),
            "cf_mg_dl_per_u": float(q["CF"]), "gb_mg_dl": float(p["Gb"])}


def make_patient(name: str, fast: bool = True):
    """simglucose's ``T1DPatient`` for ``name``, with its parameters as plain floats.

    ``T1DPatient.withName`` keeps them in a pandas Series, and the ODE right-hand side reads
    about 45 of them per evaluation through ``Series.__getattr__``: 90% of the run time. The
    same values in a namespace give the same trajectory about ten times faster. ``fast``:
    the patient integrates :mod:`aps_plant.patient_ode`'s right-hand side (the same equations
    on Python floats, 4-6x faster again; same dopri5, same 1-min steps, same trajectory to
    rounding); ``False``: simglucose's own ``T1DPatient.model``.
    """
    from types import SimpleNamespace

    from simglucose.patient.t1dpatient import T1DPatient

    from .patient_ode import fast_patient_class

    vp = _tables()[0]
    if name not in set(vp["Name"]):
        raise ValueError(f"unknown patient {name!r}")
    row = vp.loc[vp["Name"] == name].squeeze()
    init = row.iloc[2:15].to_numpy(dtype=float)
    params = SimpleNamespace(**{k: (v if isinstance(v, str) else float(v))
                                for k, v in row.items()})
    cls = fast_patient_class() if fast else T1DPatient
    return cls(params, init_state=init)


# ----- scenarios ------------------------------------------------------------------------------

@dataclass(frozen=True)
class PatientScenario:
    """A meal scenario for virtual patients (``scenarios/patient_day.yaml``).

    Schema::

        name: patient_day
        seed: 1                 # CGM noise and (if random) meals; a run's seed overrides it
        sensor: GuardianRT      # simglucose sensor (sample time must equal the model's 5 min)
        meals:
          random: true          # simglucose's RandomScenario, seeded: a new day every 24 h
          # or a fixed daily list (clock time in minutes after midnight, grams):
          # list: [{time_min: 420, carbs_g: 45}, {time_min: 720, carbs_g: 70}]
        announce: false         # true: each meal is announced to the controller
        carb_error: 0.2         # announced = grams * (1 + uniform(-e, e)), seeded
    """

    name: str
    seed: int
    sensor: str
    random_meals: bool
    meal_list: tuple[tuple[int, float], ...]
    text: str
    announce: bool = False
    carb_error: float = 0.2

    def meals(self, steps: int, sample_time_min: float, seed: int | None = None
              ) -> list[tuple[int, float]]:
        """(minute from the start, grams) of every meal in ``steps`` steps, deterministic."""
        seed = self.seed if seed is None or seed < 0 else seed
        horizon = round(steps * sample_time_min)
        days = horizon // MINUTES_PER_DAY + 1
        out: list[tuple[int, float]] = []
        if self.random_meals:
            from simglucose.simulation.scenario_gen import RandomScenario

            logging.getLogger("simglucose.simulation.scenario_gen").setLevel(logging.WARNING)
            sc = RandomScenario(start_time=START_TIME, seed=seed)
            for d in range(days):
                day = sc.scenario if d == 0 else sc.create_scenario()
                for t, g in zip(day["meal"]["time"], day["meal"]["amount"]):
                    out.append((d * MINUTES_PER_DAY + int(t), float(g)))
        else:
            for d in range(days):
                out.extend((d * MINUTES_PER_DAY + t, g) for t, g in self.meal_list)
        return sorted((t, g) for t, g in out if 0 <= t < horizon and g > 0)


#: Largest meal of a patient scenario [g of carbohydrate] (a day's intake is ~250 g).
MAX_CARBS_G = 1000


def load_patient_scenario(path: str | Path) -> PatientScenario:
    """Read and validate a patient scenario file (errors are one-line ConfigErrors)."""
    doc, text, src = read_yaml_mapping(path)
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= 2**32 - 1:
        raise ConfigError("seed", f"must be an integer in [0, {2**32 - 1}]", src)
    sensor = doc.get("sensor", "GuardianRT")
    sensors = set(_tables()[2]["Name"])
    if not isinstance(sensor, str) or sensor not in sensors:
        raise ConfigError("sensor", f"must be a simglucose sensor ({', '.join(sorted(sensors))})",
                          src)
    meals = doc.get("meals")
    if not isinstance(meals, dict):
        raise ConfigError("meals", "missing or not a mapping (random: true, or list: [...])",
                          src)
    random_meals = meals.get("random", False) is True
    items: list[tuple[int, float]] = []
    if not random_meals:
        lst = meals.get("list")
        if not isinstance(lst, list) or not lst:
            raise ConfigError("meals.list", "must be a non-empty list (or set random: true)",
                              src)
        for i, m in enumerate(lst):
            f = f"meals.list[{i}]"
            if not isinstance(m, dict) or not {"time_min", "carbs_g"} <= set(m):
                raise ConfigError(f, "needs time_min and carbs_g", src)
            t, g = m["time_min"], m["carbs_g"]
            if isinstance(t, bool) or not isinstance(t, int) or not 0 <= t < MINUTES_PER_DAY:
                raise ConfigError(f"{f}.time_min", "must be an integer in [0, 1440)", src)
            if isinstance(g, bool) or not isinstance(g, (int, float)) or not 0 <= g <= MAX_CARBS_G:
                raise ConfigError(f"{f}.carbs_g", f"must be a number in [0, {MAX_CARBS_G}]", src)
            items.append((t, float(g)))
    announce = doc.get("announce", False)
    if not isinstance(announce, bool):
        raise ConfigError("announce", "must be true or false", src)
    err = doc.get("carb_error", 0.2)
    if isinstance(err, bool) or not isinstance(err, (int, float)) or not 0 <= err < 1:
        raise ConfigError("carb_error", "must be a number in [0, 1)", src)
    return PatientScenario(str(doc.get("name", Path(path).stem)), seed, sensor, random_meals,
                           tuple(items), text, announce, float(err))


def infusion_limits(basal_u_per_min: float, scale: float, max_rate_u_per_min: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Rates 0 .. max_rate [U/min] in model units (u = (rate - basal) / scale)."""
    return (np.array([mapping.to_model(0.0, basal_u_per_min, scale)]),
            np.array([mapping.to_model(max_rate_u_per_min, basal_u_per_min, scale)]))


def check_patient_scenario_file(path: str | Path, system: System | None = None) -> None:
    """The scenario check of a run on a patient's design file (:mod:`aps_common.profile`):
    a patient scenario; one-line ConfigError naming ``--scenario`` otherwise."""
    try:
        load_patient_scenario(path)
    except ConfigError as exc:
        raise ConfigError("--scenario", f"a design file runs a virtual patient, which "
                          f"needs a patient scenario (e.g. scenarios/patient_week.yaml): "
                          f"{exc}") from None


def infusion_limits_param(system_file: str | Path, plant: dict) -> str:
    """The pump's ``infusion_limits`` parameter for a virtual patient on the paper's model
    (model units), as the plant with parameters ``plant`` maps them (rates 0 ..
    max_basal_multiple x basal)."""
    from aps_offline.system import load_system

    lo, hi = patient_infusion_limits(
        load_system(system_file), plant.get("patient", "adolescent#001"),
        float(plant.get("max_basal_multiple", MAX_BASAL_MULTIPLE)),
        float(plant.get("gain_safety_factor", 1.0)))
    return ",".join(repr(float(v)) for v in (*lo, *hi))


def patient_infusion_limits(system: System, patient: str,
                            max_basal_multiple: float = MAX_BASAL_MULTIPLE,
                            safety_factor: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """:attr:`PatientPlant.limits` of ``patient`` without building the patient."""
    info = patient_info(patient)
    k_model = mapping.check_vh_structure(system.A, system.B, system.C)
    scale = mapping.model_unit(k_model, info["tdi_u_per_day"], safety_factor)
    basal = info["basal_u_per_min"]
    return infusion_limits(basal, scale, max_basal_multiple * basal)


# ----- the plant ------------------------------------------------------------------------------

class PatientPlant:
    """One virtual patient stepped 5 min at a time; same interface as ``Plant``."""

    def __init__(self, system: System, patient: str, scenario: PatientScenario, steps: int,
                 seed: int = -1,
                 max_basal_multiple: float = MAX_BASAL_MULTIPLE,
                 safety_factor: float = 1.0) -> None:
        if not max_basal_multiple >= 1.0:
            raise ValueError("max_basal_multiple must be >= 1")
        k_model = mapping.check_vh_structure(system.A, system.B, system.C)
        self._start(system, patient, scenario, steps, seed)
        self.scale = mapping.model_unit(k_model, self.info["tdi_u_per_day"], safety_factor)
        self.max_rate = max_basal_multiple * self.basal
        self.k_i = mapping.vh_gain(self.info["tdi_u_per_day"], safety_factor)
        self.last_u = np.zeros(system.m)

    def _start(self, system: System, patient: str, scenario: PatientScenario, steps: int,
               seed: int) -> None:
        """The patient at its basal steady state, its sensor, its meals, the first sample."""
        from simglucose.sensor.cgm import CGMSensor

        for name in ("simglucose.patient.t1dpatient", "simglucose.sensor.cgm"):
            logging.getLogger(name).setLevel(logging.WARNING)
        self.system = system
        self.info = patient_info(patient)
        self.seed = scenario.seed if seed < 0 else seed
        self.basal = self.info["basal_u_per_min"]
        self.patient = make_patient(patient)
        self.sensor = CGMSensor.withName(scenario.sensor, seed=self.seed)
        if float(self.sensor.sample_time) != float(system.sample_time_min):
            raise ValueError(f"sensor {scenario.sensor} samples every "
                             f"{self.sensor.sample_time:g} min, the model every "
                             f"{system.sample_time_min:g} min")
        self.minutes = round(system.sample_time_min)
        self.meals = scenario.meals(steps, system.sample_time_min, self.seed)
        self._meal_at: dict[int, float] = {}
        for minute, grams in self.meals:  # meals in the same minute add up
            self._meal_at[minute] = self._meal_at.get(minute, 0.0) + grams
        self.announcements = (announcements(self.meals, scenario.carb_error, self.seed)
                              if scenario.announce else [])
        self.t = 0
        self.reading = float(self.sensor.measure(self.patient))
        self.bg = float(self.patient.observation.Gsub)
        self.x = np.zeros(0)
        self.last_rate = self.basal
        self.saturated = False  # the last command was outside what the pump can deliver

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """What this patient's pump can infuse, in model units: rates 0 .. max_rate."""
        return infusion_limits(self.basal, self.scale, self.max_rate)

    def disturbance(self, t: int) -> np.ndarray:
        """Carbohydrate [g] announced during step t (one entry per disturbance input)."""
        lo, hi = t * self.minutes, (t + 1) * self.minutes
        g = sum(v for k, v in self._meal_at.items() if lo <= k < hi)
        return np.full(self.system.p, float(g))

    def glucose(self) -> float:
        """The patient's (true) blood glucose in mg/dL."""
        return self.bg

    def cgm(self) -> float:
        """The current CGM reading in mg/dL (simglucose's sensor model, seeded noise)."""
        return self.reading

    def advance(self, u: np.ndarray) -> np.ndarray:
        """Deliver u(t) (model units) for one step; returns ``x`` (empty)."""
        u = np.asarray(u, dtype=float).reshape(self.system.m)
        wanted = mapping.to_rate(u[0], self.basal, self.scale)
        rate = mapping.clip_rate(wanted, self.max_rate)
        self.saturated = not np.isclose(rate, wanted, rtol=1e-9, atol=1e-12)
        self._infuse(rate)
        self.last_u = np.array([mapping.to_model(rate, self.basal, self.scale)])
        return self.x

    def _infuse(self, rate: float) -> None:
        """``rate`` U/min for one step (meals eaten as scheduled), then one CGM sample."""
        from simglucose.patient.t1dpatient import Action

        start = self.t * self.minutes
        for k in range(self.minutes):
            self.patient.step(Action(CHO=self._meal_at.get(start + k, 0.0), insulin=rate))
        self.t += 1
        self.reading = float(self.sensor.measure(self.patient))
        self.bg = float(self.patient.observation.Gsub)
        self.last_rate = rate


class ClinicalPatientPlant(PatientPlant):
    """A virtual patient whose pump delivers in the clinical units of a design file
    (``aps-design identify``): each step's input is ``(temp-basal deviation [U/h above the
    design's basal], bolus [U])``, already quantized and limited by the pump (the pump node's
    :class:`aps_common.pump_model.PumpModel`). The patient receives the rate
    ``basal + u/60 + bolus/5`` U/min for the step; the meals of the scenario are announced
    (``announce: true``) with the seeded carb-counting error of :mod:`aps_plant.announce`."""

    input_dim = 2

    def __init__(self, system: System, patient: str, scenario: PatientScenario, steps: int,
                 seed: int, basal_u_per_min: float) -> None:
        self._start(system, patient, scenario, steps, seed)
        self.basal = float(basal_u_per_min)  # the design's basal: the pump's reference
        self.last_rate = self.basal
        self.last_u = np.zeros(2)

    def advance(self, u: np.ndarray) -> np.ndarray:
        """Deliver ``(u [U/h], bolus [U])`` for one step; returns ``x`` (empty)."""
        u = np.asarray(u, dtype=float).reshape(2)
        self._infuse(max(0.0, self.basal + u[0] / 60.0 + u[1] / self.minutes))
        self.last_u = u
        return self.x
