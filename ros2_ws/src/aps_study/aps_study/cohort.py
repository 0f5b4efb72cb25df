"""``aps-cohort``: the paper's controller on all 30 simglucose virtual patients.

Every (patient, policy) pair runs the in-process loop (:func:`aps_bringup.loop.simulate`: the
node logic without ROS) with a :class:`aps_plant.patient.PatientPlant` as the plant, in
parallel worker processes of the study engine (:func:`aps_study.client.map_local`, an
embedded Dask LocalCluster; ``aps-study run`` with a study file of ``model: patient`` runs the
same tasks into a resumable dataset). Writes to ``--out``:

* ``cohort.csv`` and ``cohort.md``: one row per patient and policy, the cohort medians, and
  how often the linear model's band was left and what the controller did then;
* ``cohort.json``: the rows plus everything a rerun needs (command line, system and scenario
  text, seed, the meals, the per-patient unit mapping, package versions);
* ``traces/<patient>_<policy>.json``: per-step BG, CGM, state estimate, insulin, decisions;
* ``fig_tir.png``, ``fig_transmissions.png``, ``fig_glucose.png``.

Glucose metrics use simglucose's BG over the steps + 1 samples of a run (t = 0..steps).
Exit codes: 0 ok, 2 bad input.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from aps_common.glycemia import consensus_metrics

from .figures import pyplot, save, write_bar_figures
from .frontend import cell, comma_list, command_line, medians, runs, trace_name, versions, write_csv
from .paired import by_patient
from .paired import table as paired_table

POLICIES = ("periodic", "self-triggered", "loss-tolerant")
#: Columns of the table, in order (the issue's list first, then the honest-reporting extras).
COLUMNS = ("patient", "policy", "tir_70_180_pct", "below_70_pct", "below_54_pct",
           "above_250_pct", "mean_bg_mg_dl", "transmissions", "reduction_pct",
           "outside_cinf_steps", "fallback_steps", "band_above_steps", "band_below_steps",
           "outside_decisions", "outside_suspended_steps", "outside_max_rate_steps",
           "suspended_steps", "max_rate_steps", "saturated_steps", "insulin_u",
           "min_bg_mg_dl", "max_bg_mg_dl")
MEDIAN_COLUMNS = COLUMNS[2:]
#: The linear model's state box is ±30 mg/dL around 110: CGM outside [80, 140] leaves it.
BAND_MG_DL = 30.0
#: The packages whose versions cohort.json records.
VERSIONS = ("simglucose", "numpy", "scipy", "cvxpy", "clarabel", "pandas")


# ----- one run --------------------------------------------------------------------------------

@functools.lru_cache(maxsize=4)
def _design(config: str):
    from aps_offline.design import load_design

    return load_design(config)


def run_one(config: str, scenario_file: str, patient: str, policy: str, steps: int,
            seed: int = -1, estimator: str = "kalman", max_basal_multiple: float = 4.0,
            gain_safety_factor: float = 1.0) -> dict:
    """One patient under one policy: ``{"row": metrics, "trace": per-step record}``."""
    from aps_bringup.loop import simulate
    from aps_plant.patient import PatientPlant, load_patient_scenario

    design = _design(config)
    sc = load_patient_scenario(scenario_file)
    plant = PatientPlant(design.system, patient, sc, steps, seed,
                         max_basal_multiple, gain_safety_factor)
    rec = {"bg": [plant.bg], "cgm": [plant.cgm()], "rate_u_per_h": [], "saturated": [],
           "status": {}}

    def on_step(t, p, d, dl) -> None:
        rec["bg"].append(p.bg)
        rec["cgm"].append(p.cgm())
        rec["rate_u_per_h"].append(p.last_rate * 60.0)
        rec["saturated"].append(bool(p.saturated))
        if d is not None:
            rec["status"][t] = d.status

    tr = simulate(design, None, policy, steps, plant=plant, on_step=on_step,
                  estimator=estimator)
    trace = {"patient": patient, "policy": policy, "steps": steps, "seed": plant.seed,
             "meals": plant.meals, "basal_u_per_h": plant.basal * 60.0,
             "max_rate_u_per_h": plant.max_rate * 60.0,
             # the controller's estimate: a patient has no state in model coordinates
             "state": tr["estimate_all"] + [tr["estimate_all"][-1]],
             "input": tr["input"], "fallback": tr["fallback"],
             "transmissions": tr["transmissions"], "bg": rec["bg"], "cgm": rec["cgm"],
             "rate_u_per_h": rec["rate_u_per_h"], "saturated": rec["saturated"],
             "status": [rec["status"].get(t) for t in range(steps)]}
    return {"row": metrics(trace, design), "trace": trace,
            "mapping": {"patient": patient, **plant.info, "model_unit_u_per_min": plant.scale,
                        "k_i_mg_dl_per_u_per_min": plant.k_i}}


#: The consensus metrics the cohort table reports (aps_common.glycemia).
COHORT_METRICS = ("tir_70_180_pct", "below_70_pct", "below_54_pct", "above_250_pct",
                  "mean_bg_mg_dl")


def metrics(trace: dict, design) -> dict:
    """The table row of one run, computed from its trace alone."""
    bg = np.asarray(trace["bg"], dtype=float)
    cgm = np.asarray(trace["cgm"], dtype=float)
    steps = int(trace["steps"])
    tx = len(trace["transmissions"])
    states = np.asarray(trace["state"], dtype=float)
    outside = [bool(not design.C.contains_point(x, 1e-6)) for x in states]
    rate = np.asarray(trace["rate_u_per_h"], dtype=float)
    suspended = rate <= 0.0
    at_max = np.isclose(rate, trace["max_rate_u_per_h"])
    out_t = np.array(outside[:steps])  # state at t outside C∞, rate delivered during step t
    status = trace["status"]
    return {
        "patient": trace["patient"], "policy": trace["policy"],
        **{k: v for k, v in consensus_metrics(bg).items() if k in COHORT_METRICS},
        "transmissions": tx,
        "reduction_pct": 100.0 * (1.0 - tx / steps),
        "outside_cinf_steps": int(sum(outside)),
        "fallback_steps": int(sum(bool(f) for f in trace["fallback"][:steps])),
        "band_above_steps": int(np.sum(cgm > 110.0 + BAND_MG_DL)),
        "band_below_steps": int(np.sum(cgm < 110.0 - BAND_MG_DL)),
        "outside_decisions": int(sum(s == "outside" for s in status)),
        "outside_suspended_steps": int(np.sum(out_t & suspended)),
        "outside_max_rate_steps": int(np.sum(out_t & at_max)),
        "suspended_steps": int(np.sum(suspended)),
        "max_rate_steps": int(np.sum(at_max)),
        "saturated_steps": int(sum(trace["saturated"])),
        "insulin_u": float(np.sum(rate) / 12.0),
        "min_bg_mg_dl": float(np.min(bg)), "max_bg_mg_dl": float(np.max(bg)),
    }


def paired(rows: list[dict], policies: list[str], base: str = "periodic") -> dict:
    """Per policy other than ``base``: the median over patients of (policy - base) and how
    many patients did worse, for the glucose outcomes."""
    return by_patient(rows, policies, base, ("tir_70_180_pct", "below_70_pct", "below_54_pct",
                                             "above_250_pct", "mean_bg_mg_dl",
                                             "transmissions"))


# ----- output ---------------------------------------------------------------------------------

def write_tables(out: Path, rows: list[dict], med: dict, policies: list[str], meta: dict) -> None:
    """cohort.csv and cohort.md."""
    write_csv(out / "cohort.csv", COLUMNS,
              [*rows, *({"patient": "median", "policy": pol, **med[pol]} for pol in policies)])
    steps = meta["steps"]
    title = (f"# Cohort: {len(rows) // max(len(policies), 1)} virtual patients x "
             f"{len(policies)} policies, {steps} steps ({steps * 5 / 60:g} h) each")
    setup = (f"System `{meta['config']}` (α = {meta['alpha']}), scenario `{meta['scenario']}`, "
             f"seed {meta['seed']}, estimator `{meta['estimator']}`, pump limit "
             f"{meta['max_basal_multiple']:g} x basal, gain safety factor "
             f"{meta['gain_safety_factor']:g}. Meals (minute, g): {meta['meals']}.")
    legend = ("Glucose columns from simglucose's BG; `outside_cinf_steps`: steps whose state "
              "estimate is outside C∞; `band_above`/`band_below`: CGM above 140 / below 80 "
              "mg/dL (the model's ±30 mg/dL box); `outside_decisions`: transmissions answered "
              "with the softened one-step plan; `outside_suspended`/`outside_max_rate`: steps "
              "outside C∞ with the pump at 0 / at its maximum; `suspended`/`max_rate`/"
              "`saturated`: steps the pump delivered 0, its maximum, or not what the controller "
              "asked.")
    lines = [title, "", setup, "", legend, "", "## Cohort medians", ""]
    lines += ["| policy | " + " | ".join(MEDIAN_COLUMNS) + " |",
              "|---|" + "---|" * len(MEDIAN_COLUMNS)]
    for pol in policies:
        lines.append(f"| {pol} | " + " | ".join(cell(med[pol][c]) for c in MEDIAN_COLUMNS)
                     + " |")
    pair = paired(rows, policies)
    if pair:
        n = len({r["patient"] for r in rows})
        note = ("Median over patients of (policy - periodic); worse/better: patients whose "
                "outcome got worse/better.")
        lines += ["", f"## Paired with periodic ({n} patients, same meals and sensor noise)", "",
                  note, "", *paired_table(pair)]
    samples = steps + 1
    lines += ["", "## Where the linear model's band is left", "",
              f"Of the {samples} samples per run (cohort medians): CGM above 140 mg/dL "
              + ", ".join(f"{pol} {med[pol]['band_above_steps']:.0f}" for pol in policies)
              + "; below 80 mg/dL "
              + ", ".join(f"{pol} {med[pol]['band_below_steps']:.0f}" for pol in policies)
              + "; state estimate outside C∞ "
              + ", ".join(f"{pol} {med[pol]['outside_cinf_steps']:.0f}" for pol in policies)
              + ". Each transmission of a state outside C∞ is answered with a softened one-step "
              "plan and a request for the next sample (self-triggering pauses): "
              + ", ".join(f"{pol} {med[pol]['outside_decisions']:.0f}" for pol in policies)
              + " such decisions. While outside, the pump was suspended for "
              + ", ".join(f"{pol} {med[pol]['outside_suspended_steps']:.0f}" for pol in policies)
              + " steps and at its maximum for "
              + ", ".join(f"{pol} {med[pol]['outside_max_rate_steps']:.0f}" for pol in policies)
              + " steps; over the whole run it delivered something other than the controller's "
              "command (suspended or at the maximum) at "
              + ", ".join(f"{pol} {med[pol]['saturated_steps']:.0f}" for pol in policies)
              + f" of {steps} steps."]
    lines += ["", "## Per patient", "", "| " + " | ".join(COLUMNS) + " |",
              "|" + "---|" * len(COLUMNS)]
    for r in rows:
        lines.append("| " + " | ".join(cell(r[c]) for c in COLUMNS) + " |")
    lines += ["", f"Reproduce: `{meta['command']}`", ""]
    (out / "cohort.md").write_text("\n".join(lines))


def write_figures(out: Path, traces: list[dict], rows: list[dict], policies: list[str]) -> None:
    """Per-patient TIR and transmissions, and the cohort's BG over time, per policy."""
    write_bar_figures(out, rows, policies)
    fig, axes = pyplot().subplots(len(policies), 1, figsize=(9, 2.6 * len(policies)), sharex=True,
                             squeeze=False)
    for ax, pol in zip(axes[:, 0], policies):
        bg = np.array([t["bg"] for t in traces if t["policy"] == pol])
        h = np.arange(bg.shape[1]) * 5 / 60
        ax.fill_between(h, np.percentile(bg, 10, axis=0), np.percentile(bg, 90, axis=0),
                        alpha=0.3, label="10-90 %")
        ax.plot(h, np.median(bg, axis=0), label="median")
        for lvl in (70, 180):
            ax.axhline(lvl, color="k", lw=0.6, ls=":")
        ax.axhspan(80, 140, color="g", alpha=0.08, label="110 ± 30")
        ax.set_ylabel(f"{pol}\nBG [mg/dL]")
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("hours")
    save(fig, out / "fig_glucose.png")


# ----- command line ---------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    """The ``aps-cohort`` argument parser."""
    p = argparse.ArgumentParser(prog="aps-cohort", description=__doc__.splitlines()[0])
    p.add_argument("--config", default="offline/configs/paper.yaml", help="system YAML file")
    p.add_argument("--scenario", default="scenarios/patient_day.yaml",
                   help="patient meal scenario")
    p.add_argument("--patients", default="all",
                   help="all, adolescent, adult, child or a comma-separated list")
    p.add_argument("--policies", default=",".join(POLICIES), help="comma-separated policies")
    p.add_argument("--steps", type=int, default=288, help="steps of 5 min (288 = one day)")
    p.add_argument("--seed", type=int, default=-1, help="meal and CGM seed (-1: scenario's)")
    p.add_argument("--estimator", default="kalman", choices=("kalman", "deadbeat"))
    p.add_argument("--max-basal-multiple", type=float, default=4.0,
                   help="pump limit as a multiple of the patient's basal rate")
    p.add_argument("--gain-safety-factor", type=float, default=1.0,
                   help="F in the van Heusden gain (1: plain 1800 rule)")
    p.add_argument("--workers", type=int, default=2, help="worker processes")
    p.add_argument("--out", default="runs/cohort", help="output directory")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aps-cohort``."""
    from aps_offline.system import ConfigError, load_system
    from aps_plant import mapping
    from aps_plant.patient import load_patient_scenario, select_patients

    args = build_parser().parse_args(argv)
    policies = comma_list(args.policies)
    try:
        if args.steps < 1:
            raise ConfigError("--steps", "must be >= 1")
        if args.workers < 1:
            raise ConfigError("--workers", "must be >= 1")
        bad = [p for p in policies if p not in POLICIES]
        if bad or not policies:
            raise ConfigError("--policies", f"must be among {', '.join(POLICIES)}")
        system = load_system(args.config)
        mapping.check_vh_structure(system.A, system.B, system.C)
        sc = load_patient_scenario(args.scenario)
        patients = select_patients(args.patients)
    except ValueError as exc:
        print(f"aps-cohort: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    (out / "traces").mkdir(parents=True, exist_ok=True)
    seed = sc.seed if args.seed < 0 else args.seed
    jobs = runs(patients, policies)
    config, scenario = str(Path(args.config).resolve()), str(Path(args.scenario).resolve())
    t0 = time.monotonic()
    from .client import map_local

    res = map_local(run_one, [(config, scenario, p, pol, args.steps, seed, args.estimator,
                               args.max_basal_multiple, args.gain_safety_factor)
                              for p, pol in jobs], args.workers, "patient-runs",
                    progress=not args.quiet)
    results = dict(zip(jobs, res))
    wall = time.monotonic() - t0
    ordered = [results[j] for j in jobs]
    rows = [r["row"] for r in ordered]
    traces = [r["trace"] for r in ordered]
    med = medians(rows, policies, MEDIAN_COLUMNS)
    for r in ordered:
        t = r["trace"]
        (out / "traces" / trace_name(t["patient"], t["policy"])).write_text(json.dumps(t))
    meta = {
        "command": command_line("aps-cohort", argv, sys.argv),
        "config": args.config, "scenario": args.scenario, "steps": args.steps, "seed": seed,
        "policies": policies, "patients": patients, "estimator": args.estimator,
        "max_basal_multiple": args.max_basal_multiple,
        "gain_safety_factor": args.gain_safety_factor, "alpha": _design(config).alpha,
        "meals": traces[0]["meals"] if traces else [],
        "config_yaml": Path(args.config).read_text(), "scenario_yaml": sc.text,
        "mapping": {r["mapping"]["patient"]: r["mapping"] for r in ordered},
        "versions": versions(VERSIONS), "workers": args.workers, "wall_s": round(wall, 3),
        "patient_days": len(jobs) * args.steps / 288.0, "cpu_count": os.cpu_count(),
    }
    write_tables(out, rows, med, policies, meta)
    (out / "cohort.json").write_text(json.dumps(
        {"meta": meta, "rows": rows, "medians": med, "paired": paired(rows, policies)},
        indent=1))
    if not args.no_figures:
        write_figures(out, traces, rows, policies)
    for pol in policies:
        m = med[pol]
        print(f"{pol:>15s}: median TIR {m['tir_70_180_pct']:.1f} %, <70 {m['below_70_pct']:.1f} "
              f"%, <54 {m['below_54_pct']:.1f} %, >250 {m['above_250_pct']:.1f} %, mean BG "
              f"{m['mean_bg_mg_dl']:.0f} mg/dL, transmissions {m['transmissions']:.0f} "
              f"({m['reduction_pct']:.1f} % fewer), outside C∞ {m['outside_cinf_steps']:.0f} "
              "steps")
    print(f"{len(jobs)} runs, {meta['patient_days']:g} patient-days in {wall:.1f} s "
          f"({meta['patient_days'] / wall * 60:.1f} patient-days per wall minute, "
          f"{args.workers} workers); table: {out / 'cohort.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
