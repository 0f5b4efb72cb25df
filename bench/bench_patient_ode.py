"""Benchmark of the patient ODE: aps_plant.patient_ode's right-hand side vs simglucose's own.

The same simulated day (1-min steps, three meals, two boluses, a 1 h suspension) for each
patient of ``--patients``, integrated by simglucose's dopri5 with simglucose's
``T1DPatient.model`` and with :func:`aps_plant.patient_ode.bind`'s, alternating, ``--repeats``
times; prints medians of the thread CPU time per simulated day (less sensitive to the other
load of a shared machine than wall time) and of the wall time, the ratio, and the largest
relative state difference between the two (the trajectories must agree to rounding).

    .venv/bin/python bench/bench_patient_ode.py [--json] [--patients adult#001,child#001]
        [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np
from aps_plant.patient import make_patient
from simglucose.patient.t1dpatient import Action


def day(patient) -> tuple[float, float, np.ndarray]:
    """(CPU s, wall s, states) of one simulated day."""
    basal = patient._params.u2ss * patient._params.BW / 6000
    states = np.empty((1440, 13))
    c0, w0 = time.thread_time(), time.perf_counter()
    for m in range(1440):
        cho = {420: 45.0, 720: 70.0, 1110: 55.0}.get(m, 0.0)
        ins = (0.0 if 180 <= m < 240 else basal) + {421: 4.0, 721: 6.0}.get(m, 0.0)
        patient.step(Action(CHO=cho, insulin=ins))
        states[m] = patient.state
    return time.thread_time() - c0, time.perf_counter() - w0, states


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--patients", default="adolescent#001,adult#001,child#001")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    names = [n for n in args.patients.split(",") if n]
    cpu = {"simglucose": [], "patient_ode": []}
    wall = {"simglucose": [], "patient_ode": []}
    worst = 0.0
    load0 = os.getloadavg()[0]
    for _ in range(args.repeats):
        for name in names:
            c_ref, w_ref, s_ref = day(make_patient(name, fast=False))
            c_new, w_new, s_new = day(make_patient(name))
            cpu["simglucose"].append(c_ref)
            cpu["patient_ode"].append(c_new)
            wall["simglucose"].append(w_ref)
            wall["patient_ode"].append(w_new)
            rel = np.abs(s_new - s_ref) / np.maximum(np.abs(s_ref), 1e-6)
            worst = max(worst, float(rel.max()))
    res = {"patients": names, "repeats": args.repeats,
           "cpu_s_per_day_median": {k: statistics.median(v) for k, v in cpu.items()},
           "wall_s_per_day_median": {k: statistics.median(v) for k, v in wall.items()},
           "max_relative_state_difference": worst,
           "load_average_1min": [load0, os.getloadavg()[0]]}
    res["cpu_speedup"] = (res["cpu_s_per_day_median"]["simglucose"]
                          / res["cpu_s_per_day_median"]["patient_ode"])
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    c, w = res["cpu_s_per_day_median"], res["wall_s_per_day_median"]
    print(f"patient ODE, one day at 1-min steps ({len(names)} patients x {args.repeats}; "
          f"load {load0:.1f} -> {os.getloadavg()[0]:.1f}):")
    print(f"  simglucose model   CPU {c['simglucose']:.3f} s/day  wall {w['simglucose']:.3f} s")
    print(f"  aps_plant.patient_ode CPU {c['patient_ode']:.3f} s/day  wall "
          f"{w['patient_ode']:.3f} s")
    print(f"  CPU speed-up {res['cpu_speedup']:.2f}x; largest relative state difference "
          f"{worst:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
