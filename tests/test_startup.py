"""Start-up (issue 14): the compiled-QP and design caches, and the composed graph.

The cache tests compare what a cache hit gives with what a fresh computation gives (the
controller's decisions, C∞ and α), and check in a fresh interpreter that a warm start does
not import cvxpy (nor the invariant-set code). The composed run is compared with the
separate-process run of the same configuration, not with stored numbers.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from aps_bringup.harness import HarnessError, RunConfig, run
from aps_controller.decision import Controller
from aps_offline.design import cached_design, compute_design, design_key
from aps_offline.system import load_system
from conftest import ROOT

PAPER = str(ROOT / "offline/configs/paper.yaml")
DAY = str(ROOT / "scenarios/paper_day.yaml")
STATES = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, -1.0], [-3.0, 0.5, 2.0]])


def _decisions(ctrl: Controller) -> list[np.ndarray]:
    out = [ctrl.decide(k, x).inputs for k, x in enumerate(STATES)]
    out.append(ctrl.planner.plan(STATES[1], ctrl.alpha, hard_steps=0))  # the softened QP
    return out


@pytest.fixture(scope="module")
def design():
    return compute_design(load_system(PAPER))


def _write_system(tmp_path: Path, w_scale: float) -> str:
    doc = yaml.safe_load(Path(PAPER).read_text())
    dist = doc["disturbance"]
    dist["upper"] = [float(v) * w_scale for v in np.atleast_1d(dist["upper"])]
    path = tmp_path / f"w{w_scale}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def test_warm_start_from_qp_cache_needs_no_cvxpy(tmp_path, design):
    cache = tmp_path / "qp"
    fresh = _decisions(Controller(design.system, design.C, design.alpha, "self-triggered"))
    cold = Controller(design.system, design.C, design.alpha, "self-triggered",
                      qp_cache_dir=cache)
    assert [np.array_equal(a, b) for a, b in zip(_decisions(cold), fresh)] == [True] * 4
    assert cold.planner.cache_hits == 0 and len(list(cache.glob("*.npz"))) == 2
    # A new interpreter: the controller logic from the cache, no cvxpy import.
    code = f"""
import json, sys
import numpy as np
from aps_controller.decision import Controller
from aps_offline.design import compute_design
from aps_offline.system import load_system
d = compute_design(load_system({PAPER!r}))
c = Controller(d.system, d.C, d.alpha, "self-triggered", qp_cache_dir={str(cache)!r})
S = np.array({STATES.tolist()!r})
out = [c.decide(k, x).inputs.tolist() for k, x in enumerate(S)]
out.append(c.planner.plan(S[1], c.alpha, hard_steps=0).tolist())
print(json.dumps({{"cvxpy": "cvxpy" in sys.modules, "hits": c.planner.cache_hits,
                  "inputs": out}}))
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    warm = json.loads(res.stdout.strip().splitlines()[-1])
    assert warm["cvxpy"] is False
    assert warm["hits"] == 2
    assert [np.array_equal(np.array(a), b) for a, b in zip(warm["inputs"], fresh)] == [True] * 4


def test_changed_design_misses_qp_cache(tmp_path, design):
    cache = tmp_path / "qp"
    Controller(design.system, design.C, design.alpha, "self-triggered",
               qp_cache_dir=cache).decide(0, STATES[0])
    other = compute_design(load_system(_write_system(tmp_path, 0.5)))
    assert not np.array_equal(other.C.h, design.C.h) or other.C.H.shape != design.C.H.shape
    ctrl = Controller(other.system, other.C, other.alpha, "self-triggered", qp_cache_dir=cache)
    ctrl.decide(0, STATES[0])
    assert ctrl.planner.cache_hits == 0
    # Another rho is another QP, the same design and rho again a hit.
    rho = Controller(design.system, design.C, design.alpha, "self-triggered", rho=0.5,
                     qp_cache_dir=cache)
    rho.decide(0, STATES[0])
    same = Controller(design.system, design.C, design.alpha, "self-triggered",
                      qp_cache_dir=cache)
    same.decide(0, STATES[0])
    assert (rho.planner.cache_hits, same.planner.cache_hits) == (0, 1)
    assert len(list(cache.glob("*.npz"))) == 3


def test_design_cache_hit_equals_computation(tmp_path, design):
    cache = tmp_path / "design"
    system = load_system(PAPER)
    first = cached_design(system, cache)  # computes and stores
    hit = cached_design(load_system(PAPER), cache)
    for d in (first, hit):
        assert np.array_equal(d.C.H, design.C.H) and np.array_equal(d.C.h, design.C.h)
        assert (d.alpha, d.alpha_capped) == (design.alpha, design.alpha_capped)
    m = design.C.minimal()
    assert np.array_equal(hit.C.minimal().H, m.H) and np.array_equal(hit.C.minimal().h, m.h)
    other = load_system(_write_system(tmp_path, 0.5))
    assert design_key(other) != design_key(system)
    assert len(list(cache.glob("*.npz"))) == 1
    # Warm, in a new interpreter: no invariant-set code, no LP solver, no cvxpy imported.
    code = ("import sys\nfrom aps_offline.design import load_design\n"
            f"d = load_design({PAPER!r})\n"
            "print(d.alpha, [m for m in ('aps_offline.invariant', 'highspy', 'cvxpy') "
            "if m in sys.modules])")
    env = {**__import__("os").environ, "APS_CACHE_DIR": str(tmp_path / "root")}
    for _ in range(2):
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=120, check=True, env=env)
    assert res.stdout.split()[-2:] == [str(design.alpha), "[]"]


def test_composed_run_equals_separate_processes(tmp_path):
    steps = 24
    out = {}
    for composed in (False, True):
        d = tmp_path / ("composed" if composed else "separate")
        s = run(RunConfig(system_file=PAPER, scenario_file=DAY, policy="self-triggered",
                          steps=steps, out_dir=str(d), record=True, composed=composed))
        out[composed] = (s, json.loads((d / "trace.json").read_text()))
    (sep, ts), (comp, tc) = out[False], out[True]
    assert ts["step"] == tc["step"] == list(range(steps + 1))
    assert ts["transmissions"] == tc["transmissions"] and ts["fallback"] == tc["fallback"]
    for key in ("state", "disturbance", "glucose", "cgm"):
        np.testing.assert_allclose(np.array(tc[key], dtype=float),
                                   np.array(ts[key], dtype=float), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(tc["input"][:-1], dtype=float),
                               np.array(ts["input"][:-1], dtype=float), rtol=0, atol=1e-9)
    assert tc["estimate"].keys() == ts["estimate"].keys()
    for k in ts["estimate"]:
        np.testing.assert_allclose(tc["estimate"][k], ts["estimate"][k], rtol=0, atol=1e-9)
    # The same messages, published and recorded (the readiness heartbeats on the sync
    # topics differ in number: composed nodes connect sooner).
    assert comp["published"] == sep["published"]
    data = [t for t in sep["bag_counts"] if not t.startswith("/sim/sync/")]
    assert {t: comp["bag_counts"][t] for t in data} == {t: sep["bag_counts"][t] for t in data}
    assert comp["bag_messages_lost"] == sep["bag_messages_lost"] == 0
    assert comp["exit_codes"] == dict.fromkeys(sep["exit_codes"], 0)


def test_composed_refuses_node_kills(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "aps_bringup.run", "--composed", "--steps", "288",
         "--faults", str(ROOT / "scenarios/faults/kill-controller.yaml"),
         "--out", str(tmp_path / "run")], capture_output=True, text=True, timeout=120,
        check=False)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--composed" in lines[0] and "kill" in lines[0]
    assert "Traceback" not in res.stderr


def test_container_rejects_unknown_node():
    res = subprocess.run([sys.executable, "-m", "aps_bringup.container", "--nodes",
                          "plant,pancreas"], capture_output=True, text=True, timeout=60,
                         check=False)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "pancreas" in res.stderr


def test_composed_node_refusing_its_parameters_fails_the_run(tmp_path):
    with pytest.raises(HarnessError, match="node 'controller' refused to start: .*policy"):
        run(RunConfig(system_file=PAPER, scenario_file=DAY, steps=6, out_dir=str(tmp_path),
                      composed=True, extra_params={"controller": {"policy": "bogus"}}))


def _config_systems():
    import glob

    for f in sorted(glob.glob(str(ROOT / "offline/configs/*.yaml"))
                    + glob.glob(str(ROOT / "designs/*.yaml"))):
        try:
            yield f, load_system(f)
        except ValueError:
            continue  # not a system file (designs/summary files and the like)


def test_start_up_shortcuts_give_what_the_general_path_gives():
    """The box shortcuts taken at start-up (no LP, no Qhull) against the general methods, on
    every system of the repository: an interval's vertices against its support LPs, a box
    W's bounds (the plant's disturbance box) against its vertices."""
    from aps_offline.polytope import Polytope
    from aps_plant.scenario import _box

    n_interval = n_box = 0
    for f, s in _config_systems():
        for P in (s.X, s.U, s.W):
            if P.dim == 1:
                fresh = Polytope(P.H, P.h)
                lp = np.array([[-fresh.support(np.array([-1.0]))],
                               [fresh.support(np.array([1.0]))]])
                assert np.array_equal(Polytope(P.H, P.h).vertices(), lp), f
                n_interval += 1
        if s.W.box() is not None:
            V = Polytope(s.W.H, s.W.h).vertices()  # Qhull, or the interval checked above
            lo, up = _box(Polytope(s.W.H, s.W.h))
            assert np.array_equal(lo, V.min(axis=0)) and np.array_equal(up, V.max(axis=0)), f
            n_box += 1
    assert n_interval >= 10 and n_box >= 10
