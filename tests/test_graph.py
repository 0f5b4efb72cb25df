"""Integration tests of the node graph: separate OS processes through the launch harness.

Every run gets its own ROS_DOMAIN_ID (the harness's lease) and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. The expectations come from the offline design
(α computed here) and from the paper, not from the code under test.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from aps_bringup.harness import RunConfig, run
from aps_bringup.loop import simulate
from aps_bringup.processes import DomainLease, ros_env
from aps_offline.design import load_design
from aps_offline.schedule import extend_schedule
from aps_plant.scenario import load_scenario
from conftest import ROOT

PAPER = str(ROOT / "offline/configs/paper.yaml")
DAY = str(ROOT / "scenarios/paper_day.yaml")
STEPS = 288


@pytest.fixture(scope="module")
def design():
    return load_design(PAPER)


def _run(tmp_path: Path, policy: str, steps: int = STEPS, **kw) -> dict:
    return run(RunConfig(system_file=PAPER, scenario_file=kw.pop("scenario", DAY),
                         policy=policy, steps=steps, out_dir=str(tmp_path / policy), **kw))


def _in_set(C, x: np.ndarray) -> bool:
    P = C.normalized()
    return bool(np.all(P.H @ x <= P.h + 1e-6 * np.max(np.abs(P.h))))


def test_self_triggered_day(paper_run, design):
    s = paper_run("self-triggered")  # the session's shared run (tests/conftest.py)
    alpha = design.alpha
    assert alpha == 3  # the paper's safe time
    tx = s["transmission_steps"]
    assert s["transmissions"] == len(tx)
    assert math.ceil(STEPS / alpha) <= s["transmissions"] <= math.ceil(STEPS / alpha) + 1
    assert tx[0] == 0
    assert all(0 < b - a <= alpha for a, b in itertools.pairwise(tx))
    assert s["state_violations_total"] == 0 and s["fallback_steps"] == 0
    assert s["periodic_transmissions"] == STEPS
    assert s["reduction_percent"] == pytest.approx(100 * (1 - len(tx) / STEPS), abs=1e-3)
    # Independent check of the trace: every true state inside C∞, every input inside U.
    trace = __import__("json").loads((Path(s["out_dir"]) / "trace.json").read_text())
    assert len(trace["state"]) == STEPS + 1
    assert all(_in_set(design.C, np.asarray(x)) for x in trace["state"])
    U = design.system.U.normalized()
    assert all(np.all(U.H @ np.asarray(u) <= U.h + 1e-9) for u in trace["input"][:STEPS])
    # The plant integrated exactly what the pump delivered.
    sysm = design.system
    for t in range(STEPS):
        x1 = sysm.step(np.asarray(trace["state"][t]), np.asarray(trace["input"][t]),
                       np.asarray(trace["disturbance"][t]))
        assert np.allclose(x1, trace["state"][t + 1], atol=1e-9)
    # The graph (a CGM sending glucose only, the controller estimating the state) reproduces
    # the paper's full-state loop run in one process without ROS: the controller given the
    # true x(t). Tolerance 1e-6 mg/dL: the QPs are re-solved by Clarabel (relative accuracy
    # ~1e-8) in both.
    ref = simulate(design, load_scenario(DAY), "self-triggered", STEPS, feedback="state")
    assert ref["transmissions"] == tx
    assert np.allclose(ref["state"], trace["state"], rtol=0, atol=1e-6)
    assert np.allclose(ref["input"][:STEPS], trace["input"][:STEPS], rtol=0, atol=1e-6)
    # Output feedback: every estimate is the true state (noise-free sensor, exact estimator),
    # judged on both the same way, and each transmission carried the samples since the last.
    est = {int(k): np.asarray(v) for k, v in trace["estimate"].items()}
    assert sorted(est) == tx
    err = max(float(np.max(np.abs(est[t] - np.asarray(trace["state"][t])))) for t in tx)
    assert err <= 1e-9 and s["estimation_error_max"] == pytest.approx(err, abs=1e-12)
    assert s["state_violations_estimate"] == 0
    assert s["samples"] == STEPS - (STEPS - 1 - tx[-1])  # every sample up to the last tx
    assert s["samples_per_transmission"]["max"] == alpha
    for f in ("summary.json", "trace.json", "params.yaml"):
        assert (Path(s["out_dir"]) / f).is_file()


def test_periodic_day(paper_run):
    s = paper_run("periodic")
    assert s["transmissions"] == STEPS
    assert s["transmission_steps"] == list(range(STEPS))
    assert s["state_violations_total"] == 0 and s["fallback_steps"] == 0


def test_lambda1_schedule(paper_run, design):
    lam1 = [0, 2, 4, 7, 10]
    s = paper_run("lambda1")
    assert s["config"]["schedule"] == lam1 and s["steps"] == 60
    assert s["transmission_steps"] == extend_schedule(lam1, 60)
    assert s["max_gap"] <= design.alpha
    assert s["state_violations_total"] == 0 and s["fallback_steps"] == 0


def test_lockstep_determinism(tmp_path):
    import json

    a = _run(tmp_path / "a", "self-triggered", steps=60, seed=5)
    b = _run(tmp_path / "b", "self-triggered", steps=60, seed=5)
    ta = json.loads((Path(a["out_dir"]) / "trace.json").read_text())
    tb = json.loads((Path(b["out_dir"]) / "trace.json").read_text())
    assert ta == tb
    c = _run(tmp_path / "c", "self-triggered", steps=60, seed=6)
    tc = json.loads((Path(c["out_dir"]) / "trace.json").read_text())
    assert tc["disturbance"] != ta["disturbance"]


def test_realtime_mode(tmp_path, design):
    # 20 steps at 600x: 0.5 s per step on the wall clock, nodes on timers. Timing on a shared
    # machine is not guaranteed, so what must hold is the guarantee itself: no step that a
    # robust plan covered left C∞ (late schedules are refused by the pump, not misapplied).
    s = _run(tmp_path, "self-triggered", steps=20, mode="realtime", rate=600.0)
    tx = s["transmission_steps"]
    assert tx[0] == 0 and all(0 < b - a <= design.alpha for a, b in itertools.pairwise(tx))
    assert s["deliveries"] == 20
    assert s["state_violations"]["inside_W_guaranteed"] == 0
    assert s["deliveries_outside_U"] == 0
    # ... and that check covered most of the run: 0.5 s per step is ~100 times what a
    # decision takes, so even on a loaded machine at most a few late schedules fall back
    guaranteed = 20 - s["unguaranteed_steps"]
    print(f"realtime: {guaranteed} of 20 steps guaranteed, {s['fallback_steps']} fallback")
    assert guaranteed >= 10, (guaranteed, s["fallback_steps"], s["deliveries_not_applied"])


def _node(module: str, params: dict, tmp_path: Path) -> subprocess.CompletedProcess:
    f = tmp_path / "params.yaml"
    name = module.split(".")[0].replace("aps_", "")
    f.write_text(yaml.safe_dump({name: {"ros__parameters": params}}))
    env = ros_env(200 + os.getpid() % 30)
    return subprocess.run([sys.executable, "-m", module, "--ros-args", "-r", f"__node:={name}",
                           "--params-file", str(f)], env=env, capture_output=True, text=True, check=False,
                          timeout=120)


def _refused(proc: subprocess.CompletedProcess, needle: str) -> None:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    out = (proc.stdout + proc.stderr).strip().splitlines()
    lines = [ln for ln in out if "refusing to start" in ln]
    assert len(lines) == 1 and needle in lines[0], out
    assert "Traceback" not in proc.stdout + proc.stderr


def test_schedule_with_gap_4_refused(tmp_path):
    # The controller node's own refusal (at its configure): tests/test_lifecycle.py.
    r = subprocess.run([sys.executable, "-m", "aps_bringup.run", "--policy", "schedule",
                        "--schedule", "0,3,7", "--config", PAPER, "--scenario", DAY,
                        "--out", str(tmp_path / "x")], capture_output=True, text=True, check=False,
                       timeout=120)
    assert r.returncode == 2 and "gap of 4" in r.stderr and len(r.stderr.splitlines()) == 1


# The managed nodes (controller, pump) refuse bad values at their configure transition, not at
# start: tests/test_lifecycle.py.
@pytest.mark.parametrize("module,params,needle", [
    ("aps_cgm.cgm_node", {"system_file": PAPER, "mode": "fast"}, "mode"),
    ("aps_cgm.cgm_node", {"system_file": PAPER, "steps": 0}, "steps"),
    ("aps_plant.plant_node", {"system_file": PAPER, "scenario_file": ""}, "scenario_file"),
    ("aps_plant.plant_node", {"system_file": PAPER, "scenario_file": DAY, "seed": -5}, "seed"),
])
def test_node_parameter_validation(tmp_path, module, params, needle):
    _refused(_node(module, params, tmp_path), needle)


def test_concurrent_runs_get_distinct_domains():
    leases = [DomainLease() for _ in range(3)]
    try:
        assert len({le.domain_id for le in leases}) == 3
    finally:
        for le in leases:
            le.release()
