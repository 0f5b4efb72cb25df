"""One task of a study, as a worker runs it: ``execute(task) -> {"row", "trace", ...}``.

A task carries the texts of every file it needs (system, scenario, fault file, design);
they are written once per worker into a content-addressed directory under the temporary
directory, so a worker on another machine needs the project installed and nothing else.

* ``linear``: the in-process loop (:func:`aps_bringup.loop.simulate`, the node logic
  without ROS) on the paper's model, or with ``graph`` one run of the node graph through
  :func:`aps_bringup.harness.run`; the row is computed from the trace by
  :func:`linear_metrics` in both cases (plus the harness's guarantee figures for the graph).
* ``patient``: :func:`aps_study.cohort.run_one` (the loop with a simglucose patient).
* ``clinical``: :func:`aps_study.clinical.run_one` (the clinical controller).
"""

from __future__ import annotations

import hashlib
import os
import socket
import tempfile
import time
from pathlib import Path

import numpy as np


def materialize(text: str | None, suffix: str = ".yaml") -> str | None:
    """A file holding ``text`` (content-addressed, so every task with it shares one)."""
    if text is None:
        return None
    d = Path(tempfile.gettempdir()) / f"aps_study_inputs_{os.getuid()}"
    d.mkdir(parents=True, exist_ok=True)
    f = d / (hashlib.sha256(text.encode()).hexdigest()[:20] + suffix)
    if not f.exists() or f.read_text() != text:
        tmp = f.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, f)  # atomic: concurrent workers never read half a file
    return str(f)


def linear_metrics(trace: dict, design) -> dict:
    """Row of a linear-model run from its trace: transmissions, steps outside C∞ (true state),
    fallback steps, the largest |glucose deviation| [mg/dL] (the first state)."""
    states = [np.asarray(x, dtype=float) for x in trace["state"] if len(x)]
    steps = len(trace["step"]) - 1
    tx = len(trace["transmissions"])
    return {"transmissions": tx,
            "reduction_pct": 100.0 * (1.0 - tx / steps),
            "outside_cinf_steps": int(sum(not design.C.contains_point(x, 1e-6)
                                          for x in states)),
            "fallback_steps": int(sum(bool(f) for f in trace["fallback"][:steps])),
            "max_abs_glucose_dev_mg_dl": float(max(abs(x[0]) for x in states))}


def _linear(task: dict, system_file: str, scenario_file: str) -> tuple[dict, dict]:
    from aps_bringup.loop import simulate
    from aps_controller.decision import Controller
    from aps_controller.qp_cache import cache_dir as qp_cache_dir
    from aps_offline.design import load_design
    from aps_plant.scenario import load_scenario

    design = load_design(system_file)
    opt, ctl = task["options"], task["controller"]
    v_max = float(opt.get("sensor_error_mg_dl", 0.0))
    if task["graph"]:
        from aps_bringup.harness import RunConfig, run

        with tempfile.TemporaryDirectory(prefix="aps_study_graph_") as out:
            cfg = RunConfig(system_file=system_file, scenario_file=scenario_file,
                            policy=task["policy"], steps=task["steps"], seed=task["seed"],
                            out_dir=out, record=False,
                            faults_file=materialize(task["files"]["fault"]),
                            sensor_error_mg_dl=v_max,
                            extra_params={"controller": dict(ctl)} if ctl else {})
            s = run(cfg)
            import json

            trace = json.loads((Path(out) / "trace.json").read_text())
        row = linear_metrics(trace, design)
        steps = task["steps"]
        row.update(guaranteed_percent=100.0 * (steps - s["unguaranteed_steps"]) / steps,
                   inside_w_guaranteed=int(s["state_violations"]["inside_W_guaranteed"]),
                   faults_injected=int(s["faults_injected"]), run_graph_s=float(s["run_s"]))
        return row, trace
    if v_max > 0:  # as the controller node: refuse a CGM error no open-loop plan survives
        from aps_offline.output_feedback import safe_time_with_error

        r = safe_time_with_error(design.system, design.C, v_max)
        if r.alpha < 1:
            raise ValueError(f"alpha({v_max:g} mg/dL) = 0: the {r.estimator} estimator's "
                             "error set does not fit C∞, no open-loop plan is safe")
    # The compiled QPs from the on-disk cache the controller node uses too (a hit is the same
    # arrays a compile gives): a worker's first task then needs no cvxpy import and compile
    # (~1.5 s of CPU, paid by every worker process of every study otherwise).
    ctrl = Controller(design.system, design.C, design.alpha, task["policy"],
                      qp_cache_dir=qp_cache_dir(), horizon_steps=task["steps"],
                      adaptive_max=int(ctl.get("adaptive_max", 0)) or None,
                      rho=float(ctl.get("rho", 1e-2)), tail_steps=int(ctl.get("tail_steps", 0)),
                      schedule_copies=int(ctl.get("schedule_copies", 0)) or None)
    trace = simulate(design, load_scenario(scenario_file), task["policy"], task["steps"],
                     seed=task["seed"], feedback=opt.get("feedback", "output"),
                     estimator=opt.get("estimator", "exact"), sensor_error_mg_dl=v_max,
                     controller=ctrl)
    return linear_metrics(trace, design), trace


def execute(task: dict) -> dict:
    """Run one task: ``{"key", "row", "trace", "wall_s", "started", "finished", "worker",
    "code_version"}`` (``started``/``finished``: the worker's clock, Unix seconds).

    Raises whatever the run raises (the client records it and retries)."""
    from .spec import code_version

    t0, started = time.perf_counter(), time.time()
    files = task["files"]
    scenario_file = materialize(files["scenario"])
    if task["model"] == "linear":
        row, trace = _linear(task, materialize(files["system"]), scenario_file)
    elif task["model"] == "patient":
        from .cohort import run_one

        opt = task["options"]
        res = run_one(materialize(files["system"]), scenario_file, task["patient"],
                      task["policy"], task["steps"], task["seed"],
                      estimator=opt.get("estimator", "kalman"),
                      max_basal_multiple=float(opt.get("max_basal_multiple", 4.0)),
                      gain_safety_factor=float(opt.get("gain_safety_factor", 1.0)))
        row, trace = res["row"], res["trace"]
    else:
        from aps_plant.patient import load_patient_scenario

        from .clinical import run_one

        announce = task["options"].get("announce")
        if announce is None:
            announce = load_patient_scenario(scenario_file).announce
        seed = task["seed"] if task["seed"] >= 0 else load_patient_scenario(scenario_file).seed
        res = run_one(materialize(files["design"]), scenario_file, task["policy"],
                      task["steps"], seed, bool(announce), traces=task["traces"],
                      settings=dict(task["controller"]))
        row, trace = res["row"], res["trace"]
    row = {k: v for k, v in row.items() if k not in ("patient", "policy")}
    return {"key": task["key"], "row": row, "trace": trace if task["traces"] else None,
            "wall_s": time.perf_counter() - t0, "started": started, "finished": time.time(),
            "worker": f"{socket.gethostname()}:{os.getpid()}",
            "code_version": code_version()}
