"""Benchmark of the node graph (issue 3): steps per second and decision latency.

Prints, side by side in one run:
- ``graph_steps_per_s``: one simulated day (288 steps) of the full graph in lockstep, separate
  processes (time from the start signal to the last step; process start-up reported apart);
- ``loop_steps_per_s``: the same loop in one Python process without ROS (aps_bringup.loop);
- ``decision_ms_median`` / ``decision_ms_p99``: the controller's decision latency
  (Controller.decide, self-triggered policy) over ``--solves`` random states in C∞;
- ``decision_with_estimator_ms_median`` / ``_p99``: what the controller does per
  transmission with output feedback (merge the backfilled samples, advance the estimator,
  decide), timed in the closed loop (aps_bringup.loop) over ``3 * --solves`` steps.
Targets: one simulated day in <= 2 s wall; decision p99 <= 2 ms.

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

    graph_run, graph_wall = [], []
    for i in range(args.repeats):
        with tempfile.TemporaryDirectory() as d:
            s = run(RunConfig(system_file=str(PAPER), scenario_file=str(DAY),
                              policy="self-triggered", steps=args.steps, out_dir=d))
        graph_run.append(s["run_s"])
        graph_wall.append(s["wall_s"])
        print(f"graph run {i + 1}: {s['run_s']:.3f} s ({s['wall_s']:.1f} s with start-up)",
              file=sys.stderr)
    loop = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        simulate(design, scen, "self-triggered", args.steps)
        loop.append(time.perf_counter() - t)
    res["graph_day_s_median"] = statistics.median(graph_run)
    res["graph_wall_with_startup_s_median"] = statistics.median(graph_wall)
    res["graph_steps_per_s"] = args.steps / res["graph_day_s_median"]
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
