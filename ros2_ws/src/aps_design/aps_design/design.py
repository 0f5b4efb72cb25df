"""Per-patient identification experiments and the clinical robust design (no ROS).

For one virtual patient (all from simglucose's steady state on basal, Insulet pump):

1. **Insulin experiment** (identification, day A, no meals, noise-free BG): a correction bolus
   of 40/CF U at 1 h, temp basal 2 x basal 9-11 h, suspension 16-18 h. Fit (K, p1, p2) of the
   paper's structure (:func:`aps_design.model.fit_insulin`).
2. **Meal experiment** (identification, day B): 40, 60 and 50 g at 2, 8 and 15 h, each with
   the bolus carbs/CR; the meal channel is fitted to BG minus the insulin channel's response.
3. **Validation** (day C, different times, sizes and excursions): 50 g at 7:30, 75 g at
   12:30, 65 g at 19:00 with boluses, a 0.5 x basal temp basal 15-17 h and a 2 x basal one
   22-23 h; NRMSE of the full model on BG, and of the insulin channel on day A.
4. **Residual experiment** (W, ``residual_days`` days, GuardianRT CGM noise): simglucose's
   RandomScenario meals (seed ``seed``, not the study's), announced with a uniform ±20 %
   carb-counting error, bolus by :class:`aps_controller.bolus.BolusCalculator`, basal
   otherwise. The residual is ``r = CGM - Gb - e`` (e = 0: no temp basal here).

**The robust system** (what ``aps-offline`` sees), state ``z = (e, r)``, input ``u`` [U/h of
temp basal above basal], disturbance ``w`` [mg/dL]::

    e(t+1) = pe e(t) + ke u(t)      insulin effect of the controller's own deviations from basal
    r(t+1) = w(t)                   glucose residual: CGM - Gb - e, whatever else acts (meals
                                    after their bolus, model error, sensor noise)
    y = e + r                       glucose deviation from Gb

``e`` is the first-order reduction of the identified insulin channel: the same steady-state
gain ``G0 = K / ((1-p1)(1-p2)^2)`` and the same mean response time
``M = 3 + p1/(1-p1) + 2 p2/(1-p2)`` steps, so ``pe = 1 - 1/M``, ``ke = G0 (1 - pe)``. The
state is known exactly to the controller (e from the delivered insulin, r from the CGM), so
the invariance argument needs no estimator. Sets: X = {70 - Gb <= e + r <= 250 - Gb,
r in W} (the band is configurable); U = [-basal, min(pump max_basal, m x basal) - basal] in
U/h (no negative insulin; m = 4 by default, the pump's own limit of 30 U/min never binds);
W = the central ``coverage`` quantile interval of the residual (default 0.99). When C∞ is
empty at that coverage the design lowers the coverage over :data:`COVERAGES` and records the
coverage it reached. It prefers the highest coverage at which basal is robustly admissible,
i.e. (e, r) = (0, clip(0, w_lo, w_hi)) in C∞: otherwise the guarantee can only be kept by
running the patient permanently below basal (C∞ demands e > 0 when w_lo < 70 - Gb). When no
coverage admits basal, the highest coverage with C∞ and α >= 1 is kept, status
``ok-below-basal``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from datetime import datetime

import numpy as np

from .experiment import STEPS_PER_DAY, Plan, run_plan
from .model import InsulinModel, fit_insulin, fit_meal, nrmse

BAND_MG_DL = (70.0, 250.0)
COVERAGES = (0.99, 0.98, 0.95, 0.9, 0.85, 0.8, 0.75, 0.7, 0.65, 0.6, 0.55, 0.5)
CARB_ERROR = 0.2
#: The CGM may sleep at most this many steps (safe_time's j_max): 30 min.
ALPHA_CAP = 6


def _versions() -> dict[str, str]:
    from importlib.metadata import version

    # The patient ODE's right-hand side is aps_plant.patient_ode's (simglucose's equations
    # on floats, same dopri5): recorded so a design says which evaluation made it.
    return {**{p: version(p) for p in ("simglucose", "numpy", "scipy")},
            "patient_rhs": "aps_plant.patient_ode"}


def plans(info: dict) -> dict[str, Plan]:
    """The three fixed experiment days (insulin, meal, validation) for one patient."""
    b, cf, cr = info["basal_u_per_min"], info["cf_mg_dl_per_u"], info["cr_g_per_u"]
    n = STEPS_PER_DAY
    ins = (Plan.basal_only(n, b, "insulin: bolus 40/CF at 1 h, 2x basal 9-11 h, suspend 16-18 h")
           .bolus(12, 40.0 / cf).temp_basal(108, 24, 2 * b).temp_basal(192, 24, 0.0))
    meal = Plan.basal_only(n, b, "meals 40/60/50 g at 2/8/15 h with bolus carbs/CR")
    for s, g in ((24, 40.0), (96, 60.0), (180, 50.0)):
        meal.meal(s, g).bolus(s, g / cr)
    val = Plan.basal_only(n, b, "validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, "
                          "0.5x basal 15-17 h, 2x basal 22-23 h")
    for s, g in ((90, 50.0), (150, 75.0), (228, 65.0)):
        val.meal(s, g).bolus(s, g / cr)
    val.temp_basal(180, 24, 0.5 * b).temp_basal(264, 12, 2 * b)
    return {"insulin": ins, "meal": meal, "validation": val}


def residual_plan(info: dict, days: int, seed: int) -> tuple[Plan, list[dict]]:
    """The W experiment: RandomScenario meals (seed), announced with a seeded ±20 % error,
    IOB-aware boluses computed at run time from the CGM (so the plan's boluses are filled in
    by :func:`run_residual`)."""
    import logging

    from simglucose.simulation.scenario_gen import RandomScenario

    logging.getLogger("simglucose.simulation.scenario_gen").setLevel(logging.WARNING)
    sc = RandomScenario(start_time=datetime(2025, 1, 1), seed=seed)
    rng = np.random.default_rng(seed)
    plan = Plan.basal_only(days * STEPS_PER_DAY, info["basal_u_per_min"],
                           f"residual: {days} days RandomScenario(seed={seed}), "
                           f"announced ±{CARB_ERROR:.0%}, IOB-aware bolus, GuardianRT")
    meals = []
    for d in range(days):
        day = sc.scenario if d == 0 else sc.create_scenario()
        for t, g in zip(day["meal"]["time"], day["meal"]["amount"]):
            s = d * STEPS_PER_DAY + int(t) // 5
            ann = float(g) * (1.0 + rng.uniform(-CARB_ERROR, CARB_ERROR))
            plan.meal(s, float(g))
            meals.append({"step": s, "carbs_g": float(g), "announced_g": ann})
    return plan, meals


def run_residual(patient: str, info: dict, days: int, seed: int) -> dict:
    """Run the W experiment step by step (the bolus needs the CGM at meal time)."""
    import logging

    from aps_common.pump_model import PumpModel
    from aps_controller.bolus import BolusCalculator
    from aps_plant.patient import make_patient
    from simglucose.patient.t1dpatient import Action
    from simglucose.sensor.cgm import CGMSensor

    for name in ("simglucose.patient.t1dpatient", "simglucose.sensor.cgm"):
        logging.getLogger(name).setLevel(logging.WARNING)
    plan, meals = residual_plan(info, days, seed)
    ann = {m["step"]: m["announced_g"] for m in meals}
    pump = PumpModel.named()
    calc = BolusCalculator(info["cr_g_per_u"], info["cf_mg_dl_per_u"], pump)
    p = make_patient(patient)
    sensor = CGMSensor.withName("GuardianRT", seed=seed)
    b = info["basal_u_per_min"]
    cgm = [float(sensor.measure(p))]
    bg = [float(p.observation.Gsub)]
    for t in range(plan.steps):
        bol = calc.bolus(ann[t], cgm[-1]) if t in ann else 0.0
        if bol:
            plan.bolus(t, bol)
        rate = pump.basal(b) + pump.bolus_rate(bol / 5.0)
        calc.record((rate - b) * 5.0)
        for k in range(5):
            p.step(Action(CHO=float(plan.carbs_g[t]) if k == 0 else 0.0, insulin=rate))
        cgm.append(float(sensor.measure(p)))
        bg.append(float(p.observation.Gsub))
    return {"cgm": np.array(cgm), "bg": np.array(bg), "plan": plan, "meals": meals}


def first_order(im: InsulinModel) -> tuple[float, float]:
    """(pe, ke) of the first-order reduction: same steady-state gain, same mean time."""
    M = 3.0 + im.p1 / (1 - im.p1) + 2 * im.p2 / (1 - im.p2)
    pe = 1.0 - 1.0 / M
    return pe, im.steady_state_gain() * (1.0 - pe)


def identify_patient(patient: str, seed: int = 1000, residual_days: int = 5) -> dict:
    """Run the experiments and fit the models of one patient (deterministic)."""
    from aps_plant.patient import patient_info

    t0 = time.perf_counter()
    info = patient_info(patient)
    b = info["basal_u_per_min"]
    pl = plans(info)
    runs = {k: run_plan(patient, v) for k, v in pl.items()}
    gb = float(runs["insulin"]["bg"][0])

    def dev(k: str) -> tuple[np.ndarray, np.ndarray]:
        r = runs[k]
        return r["bg"] - gb, (r["insulin_u_per_min"] - b) * 60.0

    y, u = dev("insulin")
    im = fit_insulin(y, u)
    ym, um = dev("meal")
    mm = fit_meal(ym - im.simulate(um), pl["meal"].carbs_g)
    yv, uv = dev("validation")
    yv_hat = im.simulate(uv) + mm.simulate(pl["validation"].carbs_g)
    res = run_residual(patient, info, residual_days, seed)
    return {
        "patient": patient, "info": info, "gb_mg_dl": gb, "insulin": im, "meal": mm,
        "nrmse": {"insulin_day_fit": nrmse(y, im.simulate(u)),
                  "meal_day_fit": nrmse(ym, im.simulate(um) + mm.simulate(pl["meal"].carbs_g)),
                  "validation_day": nrmse(yv, yv_hat)},
        "residual": res["cgm"] - gb, "residual_meals": res["meals"],
        "experiments": {k: {"description": v.description, "events": v.events}
                        for k, v in pl.items()}
        | {"residual": {"description": res["plan"].description, "days": residual_days,
                        "seed": seed, "cgm_sensor": "GuardianRT", "pump": "Insulet"}},
        "identify_s": time.perf_counter() - t0,
    }


def robust_doc(ident: dict, coverage: float, band: tuple[float, float] = BAND_MG_DL,
               max_basal_multiple: float = 4.0, pump: str = "Insulet") -> dict:
    """The system document (aps-offline's YAML schema) of the robust design."""
    from aps_common.pump_model import PumpModel

    gb, info = ident["gb_mg_dl"], ident["info"]
    pe, ke = first_order(ident["insulin"])
    basal_h = info["basal_u_per_min"] * 60.0
    pm = PumpModel.named(pump)
    umax = min(pm.max_basal * 60.0, max_basal_multiple * basal_h) - basal_h
    lo, hi = (float(v) for v in np.quantile(ident["residual"],
                                            [(1 - coverage) / 2, (1 + coverage) / 2]))
    ylo, yhi = band[0] - gb, band[1] - gb
    return {
        "name": ident["patient"], "sample_time_min": 5,
        "A": [[pe, 0.0], [0.0, 0.0]], "B": [[ke], [0.0]], "E": [[0.0], [1.0]],
        "C": [[1.0, 1.0]],
        "state": {"H": [[1.0, 1.0], [-1.0, -1.0], [0.0, 1.0], [0.0, -1.0]],
                  "h": [yhi, -ylo, hi, -lo]},
        "input": {"lower": [-basal_h], "upper": [umax]},
        "disturbance": {"lower": [lo], "upper": [hi]},
    }


@dataclass
class DesignResult:
    """One patient's design: the system document, C∞ size, α and timings."""

    doc: dict
    coverage: float
    facets: int
    vertices: int
    alpha: int
    design_s: float
    status: str


def design_sets(ident: dict, band: tuple[float, float] = BAND_MG_DL,
                max_basal_multiple: float = 4.0, coverages: tuple[float, ...] = COVERAGES,
                alpha_cap: int = ALPHA_CAP) -> DesignResult:
    """C∞ and α with aps-offline, at the highest coverage in ``coverages`` that has them."""
    from aps_offline.invariant import max_rci
    from aps_offline.safe_time import safe_time
    from aps_offline.system import system_from_dict

    t0 = time.perf_counter()
    last = "empty"
    fallback: DesignResult | None = None
    for cov in coverages:
        doc = robust_doc(ident, cov, band, max_basal_multiple)
        if doc["disturbance"]["upper"][0] - doc["disturbance"]["lower"][0] >= band[1] - band[0]:
            last = "W wider than the band"
            continue
        s = system_from_dict(doc)
        res = max_rci(s, time_budget_s=10.0)
        if not res.converged:
            last = res.status
            continue
        a = safe_time(s, res.set, j_max=alpha_cap).alpha
        if a < 1:
            last = "alpha = 0"
            continue
        C = res.set.minimal()
        lo, hi = doc["disturbance"]["lower"][0], doc["disturbance"]["upper"][0]
        rest = np.array([0.0, min(max(0.0, lo), hi)])
        if C.contains_point(rest):
            return DesignResult(doc, cov, C.n_constraints, len(C.vertices()), a,
                                time.perf_counter() - t0, "ok")
        if fallback is None:
            fallback = DesignResult(doc, cov, C.n_constraints, len(C.vertices()), a, 0.0,
                                    "ok-below-basal")
    if fallback is not None:
        fallback.design_s = time.perf_counter() - t0
        return fallback
    return DesignResult(robust_doc(ident, coverages[-1], band, max_basal_multiple),
                        coverages[-1], 0, 0, 0, time.perf_counter() - t0, last)
