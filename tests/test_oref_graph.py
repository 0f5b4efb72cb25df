"""Issue 22 through the node graph: the controller node in oref1 mode (a design file and
``--policy oref1``), OpenAPS's oref0 deciding in the controller's process through its Node
worker.

100 steps of adolescent#001 (past the first announced meal, step 90) run through ``aps-run``
(separate processes, the harness's own ROS_DOMAIN_ID, LOCALHOST discovery). The reference is
the in-process study's run of the same policy (``aps_study.clinical.run_one``, no ROS): the
graph must carry oref0's decisions (temp basal and SMB/meal bolus) between processes so the
patient lives the same hours, with a transmission at every step (an OpenAPS rig reads every
CGM sample).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from aps_bag.bagfile import BagReader

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "designs" / "adolescent001.yaml"
SCENARIO = ROOT / "scenarios" / "patient_week.yaml"
STEPS = 100


@pytest.fixture(scope="module")
def graph_run(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("oref_graph")
    proc = subprocess.run(
        [sys.executable, "-m", "aps_bringup.run", "--config", str(DESIGN), "--scenario",
         str(SCENARIO), "--policy", "oref1", "--steps", str(STEPS), "--out", str(out)],
        capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    bag = BagReader(out / "bag")
    msgs: dict[str, list] = {}
    for m, d in bag.decoded(["/controller/schedule", "/pump/delivery"]):
        msgs.setdefault(m.topic, []).append(d)
    return {"summary": json.loads((out / "summary.json").read_text()),
            "trace": json.loads((out / "trace.json").read_text()), "msgs": msgs}


def test_graph_lives_the_same_hours_as_the_in_process_oref1(graph_run: dict) -> None:
    from aps_study.clinical import run_one

    r = run_one(str(DESIGN), str(SCENARIO), "oref1", STEPS, 1, True, traces=True)
    g = np.asarray(graph_run["trace"]["glucose"])
    assert g.shape == (STEPS + 1,)
    # As in test_clinical_graph: U/h <-> U/min conversions differ by an ulp; 1e-6 mg/dL is
    # far above that and far below anything clinical.
    assert np.max(np.abs(g - np.asarray(r["bg"]))) < 1e-6
    assert graph_run["trace"]["transmissions"] == list(range(STEPS))
    s = graph_run["summary"]
    assert s["transmissions"] == STEPS
    assert s["bolus_u"] == pytest.approx(sum(r["trace"]["bolus_u"]), rel=1e-9)
    assert s["bolus_u"] > 0  # the meal at step 90 got a wizard bolus (and SMBs)


def test_schedules_carry_the_oref_policy(graph_run: dict) -> None:
    sched = graph_run["msgs"]["/controller/schedule"]
    assert len(sched) == STEPS
    assert {s.policy for s in sched} == {"oref1"}
    assert all(s.input_dim == 2 and len(s.inputs) == 2 for s in sched)
    assert all(s.next_transmission_step == s.step + 1 for s in sched)
