"""Benchmark of the node graph (issues 3, 14): start-up, steps per second, decision latency.

Prints, side by side in one run (medians over ``--repeats``; separate and composed runs
alternate, so both see the same machine load):
- ``separate_first_step_s`` / ``composed_first_step_s``: wall time from the harness call to
  the plant's first closed-loop step (step 1), one process per node vs every node composed
  into the harness process (``RunConfig(composed=True)``, aps_bringup.container); with the
  compiled QPs and the design already in the cache (:mod:`aps_offline.cache`, a fresh
  directory per bench run), as every run after the first finds them;
- ``cold_first_step_s``: the same for the very first separate run (empty cache: the
  controller imports cvxpy and compiles its QPs, every node computes the design);
- ``separate_day_s`` / ``composed_day_s``: one simulated day (``--steps``) in lockstep, from
  the start signal to the last step; ``*_wall_s``: the whole call, start-up and shut-down too;
- ``loop_steps_per_s``: the same loop in one Python process without ROS (aps_bringup.loop);
- ``decision_ms_median`` / ``decision_ms_p99``: the controller's decision latency
  (Controller.decide, self-triggered policy) over ``--solves`` random states in C∞;
- ``decision_with_estimator_ms_median`` / ``_p99``: what the controller does per
  transmission with output feedback (merge the backfilled samples, advance the estimator,
  decide), timed in the closed loop (aps_bringup.loop) over ``3 * --solves`` steps.
Targets: first step <= 2 s separate, <= 1 s composed; a lockstep day <= 1 s separate,
<= 0.3 s composed; decision p99 <= 2 ms. ``load_average_1min_at_start`` and
``load_average_1min`` (at the end) say how busy the machine was.

    .venv/bin/python bench/bench_graph.py [--json] [--repeats 3] [--solves 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from aps_bringup.harness import RunConfig, run
from aps_bringup.loop import simulate
from aps_controller.decision import Controller
from aps_offline.design import load_design
from aps_plant.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "offline/configs/paper.yaml"
DAY = ROOT / "scenarios/paper_day.yaml"


def sample_inside(design, k: int, rng: np.random.Generator) -> np.ndarray:
    """``k`` uniform samples of C∞ by rejection from its bounding box."""
    V = design.C.vertices()
    lo, hi = V.min(axis=0), V.max(axis=0)
    out = []
    while len(out) < k:
        x = rng.uniform(lo, hi)
        if design.C.contains_point(x):
            out.append(x)
    return np.array(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--solves", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=288)
    args = ap.parse_args()
    design = load_design(PAPER)
    scen = load_scenario(DAY)
    res: dict = {"steps": args.steps, "repeats": args.repeats}

    res["load_average_1min_at_start"] = os.getloadavg()[0]
    os.environ["APS_CACHE_DIR"] = tempfile.mkdtemp(prefix="aps_bench_cache_")
    cfg = {"system_file": str(PAPER), "scenario_file": str(DAY), "policy": "self-triggered",
           "steps": args.steps}

    def one(composed: bool) -> dict:
        with tempfile.TemporaryDirectory() as d:
            return run(RunConfig(**cfg, out_dir=d, composed=composed))

    cold = one(False)
    res["cold_first_step_s"] = cold["first_step_s"]
    print(f"cold separate run: first step {cold['first_step_s']:.2f} s", file=sys.stderr)
    runs: dict[str, list[dict]] = {"separate": [], "composed": []}
    for i in range(args.repeats):
        for kind, done in runs.items():
            s = one(kind == "composed")
            done.append(s)
            print(f"{kind} run {i + 1}: first step {s['first_step_s']:.2f} s, day "
                  f"{s['run_s']:.3f} s, {s['wall_s']:.2f} s in all", file=sys.stderr)
    for kind, ss in runs.items():
        res[f"{kind}_first_step_s"] = statistics.median(s["first_step_s"] for s in ss)
        res[f"{kind}_connect_s"] = statistics.median(s["connect_s"] for s in ss)
        res[f"{kind}_day_s"] = statistics.median(s["run_s"] for s in ss)
        res[f"{kind}_wall_s"] = statistics.median(s["wall_s"] for s in ss)
    same = [a["transmission_steps"] == b["transmission_steps"] for a, b in
            zip(runs["separate"], runs["composed"])]
    res["composed_same_transmissions"] = all(same)
    res["graph_day_s_median"] = res["separate_day_s"]
    res["graph_wall_with_startup_s_median"] = res["separate_wall_s"]
    res["graph_steps_per_s"] = args.steps / res["separate_day_s"]
    res["composed_steps_per_s"] = args.steps / res["composed_day_s"]
    loop = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        simulate(design, scen, "self-triggered", args.steps)
        loop.append(time.perf_counter() - t)
    res["loop_day_s_median"] = statistics.median(loop)
    res["loop_steps_per_s"] = args.steps / res["loop_day_s_median"]
    res["graph_over_loop"] = res["graph_day_s_median"] / res["loop_day_s_median"]

    ctrl = Controller(design.system, design.C, design.alpha, "self-triggered")
    ctrl.decide(0, np.zeros(design.system.n))  # build the QP once, as the node does
    xs = sample_inside(design, args.solves, np.random.default_rng(0))
    lat, cpu = [], []
    for k, x in enumerate(xs):
        t, c = time.perf_counter(), time.thread_time()
        ctrl.decide(k, x)
        lat.append(time.perf_counter() - t)
        cpu.append(time.thread_time() - c)
    lat_ms, cpu_ms = np.array(lat) * 1e3, np.array(cpu) * 1e3
    res["decision_solves"] = int(lat_ms.size)
    res["decision_ms_median"] = float(np.median(lat_ms))
    res["decision_ms_p99"] = float(np.percentile(lat_ms, 99))
    # CPU time of this thread: the same percentiles without the preemption a loaded,
    # shared machine adds to wall-clock latency.
    res["decision_cpu_ms_median"] = float(np.median(cpu_ms))
    res["decision_cpu_ms_p99"] = float(np.percentile(cpu_ms, 99))
    est_lat: list[tuple[float, float]] = []
    simulate(design, scen, "self-triggered", 3 * args.solves,
             timings=est_lat)
    est_ms = np.array(est_lat[1:]) * 1e3  # the first builds the QPs: skipped
    res["decision_with_estimator_solves"] = int(est_ms.shape[0])
    res["decision_with_estimator_ms_median"] = float(np.median(est_ms[:, 0]))
    res["decision_with_estimator_ms_p99"] = float(np.percentile(est_ms[:, 0], 99))
    res["decision_with_estimator_cpu_ms_median"] = float(np.median(est_ms[:, 1]))
    res["decision_with_estimator_cpu_ms_p99"] = float(np.percentile(est_ms[:, 1], 99))
    res["load_average_1min"] = os.getloadavg()[0]
    res["target_first_step_separate_le_2s"] = res["separate_first_step_s"] <= 2.0
    res["target_first_step_composed_le_1s"] = res["composed_first_step_s"] <= 1.0
    res["target_day_separate_le_1s"] = res["separate_day_s"] <= 1.0
    res["target_day_composed_le_0_3s"] = res["composed_day_s"] <= 0.3
    res["target_day_le_2s"] = res["graph_day_s_median"] <= 2.0
    res["target_p99_le_2ms"] = res["decision_ms_p99"] <= 2.0
    res["target_p99_with_estimator_le_2ms"] = res["decision_with_estimator_ms_p99"] <= 2.0
    res["target_cpu_p99_with_estimator_le_2ms"] = (
        res["decision_with_estimator_cpu_ms_p99"] <= 2.0)
    res["target_cpu_p99_le_2ms"] = res["decision_cpu_ms_p99"] <= 2.0
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:34s} {v:.4g}" if isinstance(v, float) else f"{k:34s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
