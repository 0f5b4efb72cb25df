"""The paper's guarantee at several loss levels (the full curve is bench/bench_loss.py).

Runs through the harness (separate processes) with the same loss on each modeled link and the
same seeds for every policy. Whatever is lost, a step the guarantee covers (a robust plan made
from a state inside C∞ at most α steps earlier, applied as made) never leaves C∞ while every
disturbance is inside W; and the pump never delivers outside U.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from aps_bringup.harness import RunConfig, run

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "offline/configs/paper.yaml")
DAY = str(ROOT / "scenarios/paper_day.yaml")
LINKS = ("cgm_to_controller", "controller_to_pump", "controller_to_cgm")
STEPS = 288
SEED = 5


@pytest.mark.parametrize("loss", [0.2, 0.4])
@pytest.mark.parametrize("policy", ["periodic", "self-triggered", "loss-tolerant"])
def test_guarantee_holds_at_loss_level(tmp_path, policy, loss):
    f = tmp_path / "loss.yaml"
    f.write_text(yaml.safe_dump({"name": f"loss{loss}", "seed": SEED,
                                 "links": {k: {"loss": loss} for k in LINKS}}))
    s = run(RunConfig(system_file=PAPER, scenario_file=DAY, policy=policy, steps=STEPS,
                      seed=SEED, out_dir=str(tmp_path / "run"), faults_file=str(f)))
    assert all(code == 0 for code in s["exit_codes"].values()), s["exit_codes"]
    drops = sum(v for k, v in s["faults_injected_by_kind"].items() if k.endswith("_drop"))
    assert drops > 0
    assert s["state_violations"]["inside_W_guaranteed"] == 0
    assert s["state_violations"]["outside_W"] == 0
    assert s["deliveries_outside_U"] == 0
    assert s["deliveries"] == STEPS
