"""The paper's guarantee at several loss levels (the full curve is bench/bench_loss.py).

Runs through the harness (separate processes) with the same loss on each modeled link and the
same seeds for every policy. Whatever is lost, a step the guarantee covers (a robust plan made
from a state inside C∞ at most α steps earlier, applied as made) never leaves C∞ while every
disturbance is inside W; and the pump never delivers outside U.
"""

from __future__ import annotations

import pytest
import yaml
from aps_bringup.harness import RunConfig, run
from conftest import ROOT

PAPER = str(ROOT / "offline/configs/paper.yaml")
DAY = str(ROOT / "scenarios/paper_day.yaml")
LINKS = ("cgm_to_controller", "controller_to_pump", "controller_to_cgm")
STEPS = 288
SEED = 5
#: The fewest guaranteed steps required of 288: one whole plan (α + 1 = 4 steps) covered.
#: Under random loss of 20-40 % on every link the loop leaves C∞ (a lost schedule pair or a
#: double loss means basal, and this model's dynamics run away under basal) and a plan made
#: outside C∞ promises nothing: seed 5 gives 267 and 35 guaranteed steps for periodic at
#: 0.2 / 0.4, 69 and 11 for self-triggered, 13 and 46 for loss-tolerant. What the
#: loss-tolerant schedule does promise is tested with isolated losses below.
MIN_GUARANTEED = 4


@pytest.mark.parametrize("loss", [0.2, 0.4])
@pytest.mark.parametrize("policy", ["periodic", "self-triggered", "loss-tolerant"])
def test_guarantee_holds_at_loss_level(tmp_path, policy, loss, record_property):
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
    # The check above is only as strong as the share of steps it covers: report it (the
    # record_property and the line printed) and require that it covered whole plans.
    guaranteed = STEPS - s["unguaranteed_steps"]
    record_property("guaranteed_steps", guaranteed)
    print(f"{policy} at loss {loss}: {guaranteed} of {STEPS} steps guaranteed, "
          f"{s['state_violations_total']} outside C∞")
    assert guaranteed >= MIN_GUARANTEED, (guaranteed, s["state_violations"])


#: CGM transmissions dropped at these steps only: isolated losses, more than α apart. With the
#: loss-tolerant policy's gaps of α - 1 = 2 from step 0 the transmissions are on even steps;
#: each loss is retried one step later, which moves them to odd steps, so the drop steps
#: alternate in parity to keep meeting a transmission.
ISOLATED_DROPS = [20, 51, 80, 111, 140, 171, 200, 231, 260]


def test_loss_tolerant_schedule_absorbs_isolated_losses(tmp_path):
    """What the loss-tolerant schedule promises (aps_controller.decision, step 2): one lost
    transmission, retried a step later, still lands inside α, so with isolated losses
    every step stays covered by the guarantee and the pump never falls back. The same
    losses leave steps uncovered under the self-triggered policy (gaps of α)."""
    f = tmp_path / "isolated.yaml"
    f.write_text(yaml.safe_dump({"name": "isolated", "seed": SEED,
                                 "links": {"cgm_to_controller": {"drop_steps": ISOLATED_DROPS}}}))
    out = {}
    for policy in ("loss-tolerant", "self-triggered"):
        s = run(RunConfig(system_file=PAPER, scenario_file=DAY, policy=policy, steps=STEPS,
                          seed=SEED, out_dir=str(tmp_path / policy), faults_file=str(f)))
        assert all(code == 0 for code in s["exit_codes"].values()), s["exit_codes"]
        assert s["state_violations"]["outside_W"] == 0
        assert s["state_violations"]["inside_W_guaranteed"] == 0
        out[policy] = s
    tol, plain = out["loss-tolerant"], out["self-triggered"]
    hits = tol["faults_injected_by_kind"].get("cgm_to_controller_drop", 0)
    assert hits >= 5, tol["faults_injected_by_kind"]
    assert tol["unguaranteed_steps"] == 0, tol["unguaranteed_steps"]
    assert tol["fallback_steps"] == 0
    assert tol["state_violations_total"] == 0
    assert plain["faults_injected_by_kind"].get("cgm_to_controller_drop", 0) > 0
    assert plain["unguaranteed_steps"] > 0
