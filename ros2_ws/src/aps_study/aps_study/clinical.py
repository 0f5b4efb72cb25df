"""``aps-study`` (flag form): the clinical controller on the 30 simglucose patients over several days.

Per (patient, policy) one in-process closed loop (the same logic classes the nodes use: the
clinical decision, the bolus calculator, the pump model), 5-min steps, simglucose's ODE at
1-min steps, GuardianRT CGM, the patient's design file from ``aps-design identify``:

* ``periodic``, ``self-triggered``, ``adaptive``: :class:`aps_controller.clinical_decision.
  ClinicalController` (robust state z, predictor x̂, zone cost, PLGS); an announced meal is a
  transmission too (the controller asks for a sample to dose the bolus, IOB-aware,
  :mod:`aps_controller.bolus`).
* ``fixed-K`` (K = 2..12): the same controller transmitting every K steps whatever the
  state (:mod:`aps_common.policy`; an announced meal still wakes it).
* ``bb``: simglucose's own ``BBController`` (basal, and at an announced meal its bolus from the
  announced carbs), through the same pump model; it reads the CGM every step.
* ``basal``: the basal rate only.
* ``oref0``, ``oref1``: OpenAPS's oref0 0.7.1 ``determine-basal`` (oref1: super micro-boluses
  enabled) every 5 min through one long-lived Node worker per process
  (:mod:`aps_controller.oref_policy`, :mod:`aps_controller.oref_worker`); a meal is a carb
  entry and a bolus-wizard bolus. A worker that cannot answer fails the run (never basal).

The runs go to the study engine (:func:`aps_study.client.map_local`, an embedded Dask
LocalCluster); ``aps-study run`` with a study file of ``model: clinical`` runs the same
:func:`run_one` per task into a resumable dataset.

Writes to ``--out``: ``study.csv`` / ``study.md`` (per patient, cohort medians, paired
differences against periodic and against bb), ``study.json`` (rows, medians, paired, the
command, seeds, versions, timings), ``traces/`` (BG, CGM, insulin, transmissions per run, with
``--traces``) and figures. Glucose metrics by the international consensus (Battelino et al.
2019) on simglucose's BG over all samples: TIR 70-180, < 70, < 54, > 180, > 250 (% of
samples), CV (%). Exit codes: 0 ok, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from .figures import pyplot, save, write_bar_figures
from .frontend import (
    cell,
    comma_list,
    command_line,
    file_stem,
    medians,
    runs,
    trace_name,
    versions,
    write_csv,
)
from .paired import by_patient
from .paired import table as paired_table
from .paths import repo_root

#: The default policies; ``--policies`` also takes every fixed-K (:mod:`aps_common.policy`)
#: and OpenAPS's oref0 / oref1 (they need Node and `make pkgs`'s npm ci).
POLICIES = ("periodic", "self-triggered", "adaptive", "bb", "basal")
OREF = ("oref0", "oref1")
#: Reference controllers that are not the clinical controller.
REFERENCES = ("bb", "basal") + OREF
COLUMNS = ("patient", "policy", "tir_70_180_pct", "below_70_pct", "below_54_pct",
           "above_180_pct", "above_250_pct", "cv_pct", "mean_bg_mg_dl", "transmissions",
           "reduction_pct", "outside_cinf_steps", "residual_exit_steps",
           "outside_unexplained_steps", "plgs_decisions", "insulin_u_per_day",
           "bolus_u_per_day", "decisions", "min_bg_mg_dl",
           # a sleeping CGM (aps_common.sleep_metrics); time below on BG is below_70/54_pct
           "transmissions_per_day", "detection_delay_median_min", "detection_delay_max_min",
           "low_excursions", "undetected_lows", "unguarded_band_exits", "guard_wakes",
           "cgm_below_70_pct", "cgm_below_54_pct")
OUTCOMES = ("tir_70_180_pct", "below_70_pct", "below_54_pct", "above_250_pct",
            "transmissions")
STEPS_PER_DAY = 288
#: The packages whose versions study.json records.
VERSIONS = ("simglucose", "numpy", "scipy", "clarabel", "highspy")


def valid_policy(policy: str) -> bool:
    """A policy ``aps-study`` runs: the clinical controller's (fixed-K included) or a
    reference."""
    from aps_common.policy import is_clinical

    return policy in REFERENCES or is_clinical(policy)


def run_one(design_file: str, scenario_file: str, policy: str, steps: int, seed: int,
            announce: bool, traces: bool = False, settings: dict | None = None) -> dict:
    """One patient under one policy for ``steps`` 5-min steps: ``{"row", "trace", "timing"}``."""
    import logging

    from aps_cgm.guard import GuardTube
    from aps_common.glycemia import consensus_metrics
    from aps_common.pump_model import PumpModel
    from aps_common.sleep_metrics import sleep_metrics
    from aps_controller.clinical_decision import ClinicalSettings
    from aps_controller.clinical_loop import ClinicalLoop, load_clinical
    from aps_plant.announce import announcements
    from aps_plant.patient import load_patient_scenario, make_patient
    from simglucose.patient.t1dpatient import Action
    from simglucose.sensor.cgm import CGMSensor

    for name in ("simglucose.patient.t1dpatient", "simglucose.sensor.cgm",
                 "simglucose.controller.basal_bolus_ctrller"):
        logging.getLogger(name).setLevel(logging.WARNING)
    t_setup, cpu0 = time.perf_counter(), time.process_time()
    des, C, alpha = load_clinical(design_file)
    sc = load_patient_scenario(scenario_file)
    meals = sc.meals(steps, 5.0, seed)
    ann = {a.step: a for a in announcements(meals, sc.carb_error, seed)} if announce else {}
    meal_at: dict[int, float] = {}
    for minute, grams in meals:
        meal_at[minute] = meal_at.get(minute, 0.0) + grams
    patient = make_patient(des.patient)
    sensor = CGMSensor.withName(sc.sensor, seed=seed)
    pump = PumpModel.named(des.pump)
    basal = des.basal_u_per_h / 60.0  # U/min
    bb = None
    if policy == "bb":
        from simglucose.controller.basal_bolus_ctrller import BBController

        bb = BBController()
    oref = None
    if policy in OREF:
        from aps_controller.oref_policy import OrefPolicy

        oref = OrefPolicy(des.basal_u_per_h, des.cf, des.cr, pump, smb=policy == "oref1")
    cgm = float(sensor.measure(patient))
    bg = [float(patient.observation.Gsub)]
    cgms = [cgm]
    loop = ClinicalLoop(des, C, alpha, None if policy in REFERENCES else policy, cgm,
                        ClinicalSettings(**(settings or {})), pump, meals_announced=announce)
    for a in ann.values():
        loop.announce(a.step, a.announced_g)
    band = tuple(float(v) for v in des.doc["design"]["band_mg_dl"])
    guard = GuardTube()
    woken: list[int] = []  # steps the guard woke the CGM
    tubes: dict[int, tuple[float, float]] = {}  # each step's interval, as the CGM held it
    W = des.system().W.vertices().ravel()
    w_lo, w_hi = float(W.min()), float(W.max())
    tol = C.tol() * 10
    buffer: list[float] = []
    buf_start = 0
    tx: list[int] = []
    rates: list[float] = []
    boluses: list[float] = []
    statuses: list[str] = []
    dec_times: list[float] = []
    dec_cpu: list[float] = []
    oref_times: list[float] = []
    outside = exits = unexplained = 0
    inside_prev = C.contains_point(loop.z, 1e-6)
    t_ode = t_dec = t_est = 0.0
    setup_s = time.perf_counter() - t_setup
    for t in range(steps):
        a = ann.get(t)
        bolus = 0.0
        u = 0.0  # temp basal above basal [U/h]
        if loop.ctrl is not None:
            if loop.ctrl.guard and not loop.due(t) and guard.leaves(t, cgm):
                loop.wake(t)  # the CGM-side guard: the sample left the tube
                woken.append(t)
            if loop.due(t):
                t0, c0 = time.perf_counter(), time.thread_time()
                d = loop.decide(t, cgm)
                t_dec += time.perf_counter() - t0
                dec_times.append(d.solve_time_s)
                dec_cpu.append(time.thread_time() - c0)
                tx.append(t)
                statuses.append(d.status)
                buffer, buf_start, bolus = [float(v) for v in d.inputs], t, d.bolus_u
                guard.set(t + 1, d.tube)
                if traces:
                    tubes.update(guard.tube)
            k = t - buf_start
            u = buffer[k] if 0 <= k < len(buffer) else 0.0
        elif bb is not None:
            from collections import namedtuple

            obs = namedtuple("obs", ["CGM"])(cgm)
            act = bb.policy(obs, 0, False, patient_name=des.patient,
                            meal=(a.announced_g / 5.0 if a is not None else 0.0), sample_time=5)
            u = (act.basal - basal) * 60.0
            bolus = act.bolus * 5.0
            tx.append(t)
        elif oref is not None:
            # oref0's decision time (the worker's round trip) is kept apart from our
            # controller's decision latency (a Node process, not a QP solve).
            t0 = time.perf_counter()
            rate_abs, bolus = oref.step(t, cgm, a.announced_g if a is not None else None)
            oref_times.append(time.perf_counter() - t0)
            u = (rate_abs / 60.0 - basal) * 60.0
            tx.append(t)
        rate_basal = pump.basal(basal + u / 60.0)
        rate_bolus = pump.bolus_rate(bolus / 5.0)
        rate = rate_basal + rate_bolus
        t0 = time.perf_counter()
        for m in range(5):
            patient.step(Action(CHO=meal_at.get(5 * t + m, 0.0), insulin=rate))
        cgm = float(sensor.measure(patient))
        t_ode += time.perf_counter() - t0
        t0 = time.perf_counter()
        loop.delivered(t, rate_basal, rate_bolus)
        loop.add_sample(t + 1, cgm)
        w = loop.catch_up(t + 1)[-1]  # the graph's controller advances the same way
        t_est += time.perf_counter() - t0
        exit_w = not (w_lo - tol <= w <= w_hi + tol)
        exits += exit_w
        inside = C.contains_point(loop.z, 1e-6)
        if not inside:
            outside += 1
            if inside_prev and not exit_w:
                unexplained += 1
        inside_prev = inside
        bg.append(float(patient.observation.Gsub))
        cgms.append(cgm)
        rates.append(rate)
        boluses.append(rate_bolus * 5.0)
    bgv = np.asarray(bg)
    days = steps / STEPS_PER_DAY
    row = {
        "patient": des.patient, "policy": policy, **consensus_metrics(bgv),
        "transmissions": len(tx), "reduction_pct": 100.0 * (1.0 - len(tx) / steps),
        "outside_cinf_steps": outside, "residual_exit_steps": exits,
        "outside_unexplained_steps": unexplained,
        "plgs_decisions": int(sum(s == "plgs" for s in statuses)),
        "insulin_u_per_day": float(np.sum(rates) * 5.0 / days),
        "bolus_u_per_day": float(np.sum(boluses) / days),
        "decisions": len(dec_times),
        "min_bg_mg_dl": float(np.min(bgv)),
        "transmissions_per_day": len(tx) / days,
        **sleep_metrics(bgv, cgms, tx, band),
        "guard_wakes": guard.wakes,
    }
    trace = None
    if traces:
        trace = {"patient": des.patient, "policy": policy, "bg": bg, "cgm": cgms,
                 "rate_u_per_min": rates, "bolus_u": boluses, "transmissions": tx,
                 "status": statuses, "meals": meals, "guard_wake_steps": woken,
                 "tube": [[k, lo, hi] for k, (lo, hi) in sorted(tubes.items())],
                 "announced": [[a.step, a.announced_g] for a in ann.values()]}
    return {"row": row, "trace": trace, "bg": bg, "gaps": np.diff(tx).astype(int).tolist(),
            "cpu_s": time.process_time() - cpu0,
            "timing": {"setup_s": setup_s, "ode_s": t_ode, "decision_s": t_dec,
                       "estimator_s": t_est, "decision_times_s": dec_times,
                       "decision_cpu_s": dec_cpu, "oref_decision_s": oref_times,
                       "solver_fallbacks": loop.ctrl.solver_fallbacks if loop.ctrl else 0}}


# ----- tables ---------------------------------------------------------------------------------

def paired(rows: list[dict], policies: list[str], base: str) -> dict:
    """Per policy: median over patients of (policy - base), and patients worse/better."""
    return by_patient(rows, policies, base, OUTCOMES)


def write_tables(out: Path, rows: list[dict], policies: list[str], meta: dict) -> dict:
    """study.csv, study.md; returns the medians and paired differences."""
    cols = COLUMNS[2:]
    med = medians(rows, policies, cols)
    pair = {b: paired(rows, policies, b) for b in ("periodic", "bb", "oref1")}
    write_csv(out / "study.csv", COLUMNS, rows)
    meals = (f"announced (carb error ±{meta['carb_error']:.0%})" if meta["announce"]
             else "unannounced")
    L = [f"# Study: {meta['n_patients']} patients x {meta['days']:g} days, meals {meals}",
         "", (f"Scenario `{meta['scenario']}`, seed {meta['seed']}, designs `{meta['designs']}`. "
              "Glucose metrics on simglucose's BG, all samples; medians over patients."), "",
         "| policy | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for p in policies:
        L.append(f"| {p} | " + " | ".join(cell(med[p][c]) for c in cols) + " |")
    for base, pr in pair.items():
        if not pr:
            continue
        L += ["", (f"## Paired with {base} (median over patients of policy - {base}; "
                   "patients worse/better)"), "", *paired_table(pr)]
    L += ["", "## Per patient", "", "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    L += ["| " + " | ".join(cell(r[c]) for c in COLUMNS) + " |" for r in rows]
    L += ["", f"Reproduce: `{meta['command']}`", ""]
    (out / "study.md").write_text("\n".join(L))
    return {"medians": med, "paired": pair}


def write_figures(out: Path, rows: list[dict], bgs: dict, policies: list[str]) -> None:
    """fig_tir.png (per patient), fig_transmissions.png, fig_glucose.png (median day)."""
    write_bar_figures(out, rows, policies)
    fig, ax = pyplot().subplots(figsize=(9, 4))
    for p in policies:
        arr = np.array([b for (q, pol), b in bgs.items() if pol == p])
        if arr.size == 0:
            continue
        days = (arr.shape[1] - 1) // STEPS_PER_DAY
        day = arr[:, :days * STEPS_PER_DAY].reshape(arr.shape[0], days, STEPS_PER_DAY)
        ax.plot(np.arange(STEPS_PER_DAY) * 5 / 60, np.median(day, axis=(0, 1)), label=p)
    for lvl in (54, 70, 180, 250):
        ax.axhline(lvl, color="k", lw=0.5, ls=":")
    ax.set_xlabel("hour of day")
    ax.set_ylabel("median BG [mg/dL] (patients x days)")
    ax.legend(fontsize=8)
    save(fig, out / "fig_glucose.png")


# ----- command line ---------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    """The ``aps-study`` argument parser (default paths relative to the repository)."""
    root = repo_root()
    p = argparse.ArgumentParser(prog="aps-study", description=__doc__.splitlines()[0])
    p.add_argument("--designs", default=str(root / "designs"), help="aps-design output dir")
    p.add_argument("--scenario", default=str(root / "scenarios" / "patient_week.yaml"))
    p.add_argument("--patients", default="all", help="all, a group or a comma list")
    p.add_argument("--policies", default=",".join(POLICIES),
                   help=f"comma list among {', '.join(POLICIES + OREF)} or fixed-K")
    p.add_argument("--days", type=float, default=7.0)
    p.add_argument("--seed", type=int, default=-1, help="-1: the scenario's")
    ann = p.add_mutually_exclusive_group()
    ann.add_argument("--announce", dest="announce", action="store_true", default=None)
    ann.add_argument("--no-announce", dest="announce", action="store_false")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default=str(root / "runs" / "study"))
    p.add_argument("--traces", action="store_true", help="write traces/ per run")
    p.add_argument("--settings", default="{}",
                   help="JSON overrides of ClinicalSettings, e.g. '{\"q_lo\": 5}'")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--quiet", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aps-study``."""
    from aps_offline.system import ConfigError
    from aps_plant.patient import load_patient_scenario, select_patients

    args = build_parser().parse_args(argv)
    policies = comma_list(args.policies)
    try:
        bad = [p for p in policies if not valid_policy(p)]
        if bad or not policies:
            raise ConfigError("--policies", f"must be among {', '.join(POLICIES + OREF)} or fixed-K "
                              f"(K = 2..12), got {bad[0] if bad else 'none'}")
        if not args.days > 0 or args.workers < 1:
            raise ConfigError("--days/--workers", "must be > 0 / >= 1")
        sc = load_patient_scenario(args.scenario)
        patients = select_patients(args.patients)
        try:
            settings = json.loads(args.settings)
            from aps_controller.clinical_decision import ClinicalSettings

            ClinicalSettings(**settings)
        except (json.JSONDecodeError, TypeError) as exc:
            raise ConfigError("--settings", f"not valid ClinicalSettings JSON ({exc})") from None
        files = {p: Path(args.designs) / (file_stem(p) + ".yaml") for p in patients}
        missing = [str(f) for f in files.values() if not f.is_file()]
        if missing:
            raise ConfigError("--designs", f"no design file {missing[0]} (run aps-design "
                              "identify --patient all --out DIR)")
    except ValueError as exc:
        print(f"aps-study: error: {exc}", file=sys.stderr)
        return 2
    announce = sc.announce if args.announce is None else args.announce
    seed = sc.seed if args.seed < 0 else args.seed
    steps = round(args.days * STEPS_PER_DAY)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = runs(patients, policies)
    t0 = time.monotonic()
    from aps_controller.oref_worker import OrefWorkerError

    from .client import map_local

    try:
        res = dict(zip(jobs, map_local(
            run_one, [(str(files[p]), args.scenario, pol, steps, seed, announce, args.traces,
                       settings) for p, pol in jobs], args.workers, "patient-runs",
            progress=not args.quiet)))
    except OrefWorkerError as exc:
        # A run whose oref0 worker could not decide fails the study (never basal instead).
        print(f"aps-study: error: {exc}", file=sys.stderr)
        return 1
    wall = time.monotonic() - t0
    rows = [res[j]["row"] for j in jobs]
    if args.traces:
        (out / "traces").mkdir(exist_ok=True)
        for (p, pol) in jobs:
            (out / "traces" / trace_name(p, pol)).write_text(
                json.dumps(res[(p, pol)]["trace"]))
    tim = {k: float(sum(res[j]["timing"][k] for j in jobs))
           for k in ("setup_s", "ode_s", "decision_s", "estimator_s")}
    dts = np.concatenate([res[j]["timing"]["decision_times_s"] for j in jobs
                          if res[j]["timing"]["decision_times_s"]] or [np.zeros(1)])
    dcpu = np.concatenate([res[j]["timing"]["decision_cpu_s"] for j in jobs
                           if res[j]["timing"]["decision_cpu_s"]] or [np.zeros(1)])
    by_policy = {}
    for pol in policies:
        ds = [x for j in jobs if j[1] == pol for x in res[j]["timing"]["decision_cpu_s"]]
        dw = [x for j in jobs if j[1] == pol for x in res[j]["timing"]["decision_times_s"]]
        if ds:
            by_policy[pol] = {"n": len(ds), "wall_median_ms": float(np.median(dw) * 1e3),
                              "wall_p99_ms": float(np.percentile(dw, 99) * 1e3),
                              "cpu_median_ms": float(np.median(ds) * 1e3),
                              "cpu_p99_ms": float(np.percentile(ds, 99) * 1e3)}
    meta = {"command": command_line("aps-study", argv, sys.argv),
            "scenario": Path(args.scenario).name, "designs": Path(args.designs).name,
            "seed": seed, "days": steps / STEPS_PER_DAY, "announce": announce,
            "settings": settings,
            "carb_error": sc.carb_error, "policies": policies, "n_patients": len(patients),
            "workers": args.workers, "wall_s": round(wall, 2),
            "patient_days": len(jobs) * steps / STEPS_PER_DAY,
            "patient_days_per_min": len(jobs) * steps / STEPS_PER_DAY / wall * 60.0,
            "worker_time_s": {k: round(v, 2) for k, v in tim.items()},
            "worker_cpu_s": round(float(sum(res[j]["cpu_s"] for j in jobs)), 2),
            "decision_ms": {"median": float(np.median(dts) * 1e3),
                            "p99": float(np.percentile(dts, 99) * 1e3), "n": int(dts.size),
                            "cpu_median": float(np.median(dcpu) * 1e3),
                            "cpu_p99": float(np.percentile(dcpu, 99) * 1e3),
                            "load_average": os.getloadavg()[0], "by_policy": by_policy,
                            # decisions whose DAQP solve failed and Clarabel's was used
                            "solver_fallbacks": int(sum(res[j]["timing"]["solver_fallbacks"]
                                                        for j in jobs))},
            "cpu_count": os.cpu_count(), "versions": versions(VERSIONS)}
    ot = [x for j in jobs for x in res[j]["timing"].get("oref_decision_s", [])]
    if ot:  # OpenAPS decisions (the Node worker's round trip), apart from ours
        meta["oref_decision_ms"] = {"n": len(ot), "median": float(np.median(ot) * 1e3),
                                    "p99": float(np.percentile(ot, 99) * 1e3)}
    summ = write_tables(out, rows, policies, meta)
    from collections import Counter

    # Gaps between transmissions [steps], over all patients, per policy.
    summ["gap_histogram"] = {pol: {str(k): v for k, v in sorted(Counter(
        g for j in jobs if j[1] == pol for g in res[j]["gaps"]).items())} for pol in policies}
    from .pareto import figure as pareto_figure
    from .pareto import markdown as pareto_markdown
    from .pareto import pareto

    summ["pareto"] = par = pareto(rows, policies)
    (out / "pareto.md").write_text("\n".join(
        ["# Transmissions per day against glucose outcomes (medians over patients)", "",
         *pareto_markdown(par), "", f"Reproduce: `{meta['command']}`", ""]))
    (out / "study.json").write_text(json.dumps({"meta": meta, "rows": rows, **summ}, indent=1))
    if not args.no_figures:
        write_figures(out, rows, {j: res[j]["bg"] for j in jobs}, policies)
        pareto_figure(out / "fig_pareto.png", par)
    for pol in policies:
        m = summ["medians"][pol]
        print(f"{pol:>15s}: TIR {m['tir_70_180_pct']:.1f} %, <70 {m['below_70_pct']:.2f} %, "
              f"<54 {m['below_54_pct']:.2f} %, >250 {m['above_250_pct']:.1f} %, "
              f"transmissions {m['transmissions']:.0f}, outside C∞ {m['outside_cinf_steps']:.0f}"
              f" (unexplained {m['outside_unexplained_steps']:.0f})")
    print(f"{len(jobs)} runs, {meta['patient_days']:g} patient-days in {wall:.1f} s "
          f"({meta['patient_days_per_min']:.1f} patient-days/min); worker time: "
          + ", ".join(f"{k} {v:.1f} s" for k, v in tim.items())
          + f"; decision p99 {meta['decision_ms']['p99']:.2f} ms; table {out / 'study.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
