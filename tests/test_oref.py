"""Issue 22: OpenAPS oref0 / oref1 through the long-lived Node worker.

The reference is oref0's own command-line chain on the same JSON files, each tool a separate
``node`` process as an OpenAPS rig runs them: ``oref0-get-profile`` (profile),
``oref0-calculate-iob`` (IOB), ``oref0-meal`` (COB), ``oref0-determine-basal`` (the
suggestion). The decision inputs are recorded from closed-loop runs of simglucose patients
(oref0 and oref1, meals announced, one child whose boluses take it low so zero temps and
SMBs both occur) and every recorded suggestion must equal the CLI's exactly (as parsed JSON).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("simglucose")
from aps_controller.oref_worker import OrefWorker, OrefWorkerError, oref0_dir

ROOT = Path(__file__).resolve().parents[1]
OREF = oref0_dir()
BIN = OREF / "node_modules" / ".bin"

if not (BIN / "oref0-determine-basal").exists():  # pragma: no cover - make pkgs installs it
    pytest.fail(f"oref0 is not installed in {OREF} (make pkgs runs npm ci there)",
                pytrace=False)


def cli(args: list[str], cwd: Path) -> dict:
    """One oref0 CLI run in ``cwd`` (TZ=UTC as the worker); its stdout as JSON."""
    p = subprocess.run([str(BIN / args[0]), *args[1:]], cwd=cwd, capture_output=True,
                       text=True, env={**os.environ, "TZ": "UTC"}, timeout=60, check=False)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout)


def write(d: Path, name: str, doc) -> str:
    (d / name).write_text(json.dumps(doc))
    return name


def record(patient: str, policy: str, steps: int, every: int) -> tuple[list, object]:
    """Run ``patient`` under ``policy`` for ``steps`` steps (meals announced, seed 1) and keep
    (request, reply) of every ``every``-th decision and of the first decisions that gave an
    SMB, a zero temp, a high temp or had carbs on board."""
    from aps_common.pump_model import PumpModel
    from aps_controller.clinical_model import PatientDesign
    from aps_controller.oref_policy import OrefPolicy
    from aps_plant.announce import announcements
    from aps_plant.patient import load_patient_scenario, make_patient
    from simglucose.patient.t1dpatient import Action
    from simglucose.sensor.cgm import CGMSensor

    des = PatientDesign.load(ROOT / "designs" / (patient.replace("#", "") + ".yaml"))
    sc = load_patient_scenario(ROOT / "scenarios" / "patient_week.yaml")
    meals = sc.meals(steps, 5.0, 1)
    ann = {a.step: a for a in announcements(meals, sc.carb_error, 1)}
    meal_at: dict[int, float] = {}
    for minute, g in meals:
        meal_at[minute] = meal_at.get(minute, 0.0) + g
    pat, sensor = make_patient(des.patient), CGMSensor.withName(sc.sensor, seed=1)
    pol = OrefPolicy(des.basal_u_per_h, des.cf, des.cr, PumpModel.named(des.pump),
                     smb=policy == "oref1", worker=OrefWorker())
    kinds = {"smb": lambda s, r: bool(s.get("units")),
             "zero": lambda s, r: s.get("rate") == 0 and s.get("duration", 0) > 0,
             "high": lambda s, r: s.get("rate", 0) > r["profile"]["current_basal"],
             "cob": lambda s, r: (pol.last_reply["meal"].get("mealCOB") or 0) > 0}
    seen: set[str] = set()
    out = []
    cgm = float(sensor.measure(pat))
    for t in range(steps):
        a = ann.get(t)
        rate, bolus = pol.step(t, cgm, a.announced_g if a else None)
        s, r = pol.last_reply["suggested"], pol.last_request
        new = {k for k, f in kinds.items() if k not in seen and f(s, r)}
        if t % every == 0 or new:
            seen |= new
            out.append((r, pol.last_reply))
        for m in range(5):
            pat.step(Action(CHO=meal_at.get(5 * t + m, 0.0), insulin=rate / 60.0 + bolus / 5.0))
        cgm = float(sensor.measure(pat))
    pol.worker.close()
    assert seen == set(kinds), f"the run gave no decision of kind {set(kinds) - seen}"
    return out, pol


@pytest.fixture(scope="module")
def recorded():
    """child#008 under oref1 (its meal boluses take it low: zero temps, and SMBs after the
    meal), from midnight to past breakfast."""
    return {("child#008", "oref1"): record("child#008", "oref1", steps=130, every=20)}


def test_recorded_runs_cover_the_interesting_decisions(recorded) -> None:
    """The recorded inputs include a meal bolus and carbs on board, SMBs, zero and high
    temps (record() fails otherwise)."""
    recs, pol = recorded[("child#008", "oref1")]
    assert pol.smb_u > 0 and pol.wizard_u > 0
    assert 6 <= len(recs) <= 16


def test_worker_equals_oref0_cli_chain(recorded, tmp_path: Path) -> None:
    """oref1's recorded decisions, and oref0's on the same histories (its own profile, no
    SMB), equal oref0's CLI chain on the same files."""
    from aps_controller.oref_policy import profile_inputs

    recs, pol = recorded[("child#008", "oref1")]
    d = tmp_path / "rig"
    d.mkdir()
    (d / "autotune").mkdir()  # oref0-determine-basal allows SMBs only with autotune/
    w = OrefWorker()
    cases = list(recs)
    try:
        for inputs in (pol.inputs, profile_inputs(pol.basal, pol.profile["sens"],
                                                  pol.profile["carb_ratio"], smb=False)):
            f = {k: write(d, k + ".json", v) for k, v in inputs.items()}
            prof = cli(["oref0-get-profile", f["settings"], f["bg_targets"], f["isf"],
                        f["basal_profile"], f["preferences"], f["carb_ratios"]], d)
            assert prof == w.request("profile", **inputs)["profile"]
        assert pol.profile == w.request("profile", **pol.inputs)["profile"]
        for req, _ in recs[::2]:
            req0 = {**req, "profile": prof, "microbolus": False}
            cases.append((req0, w.request("determine", **req0)))
    finally:
        w.close()
    for req, rep in cases:
        write(d, "profile.json", req["profile"])
        write(d, "pumphistory.json", req["pumphistory"])
        write(d, "clock.json", req["clock"])
        write(d, "glucose.json", req["glucose"])
        write(d, "basalprofile.json", req["profile"]["basalprofile"])
        write(d, "carbhistory.json", req["carbhistory"])
        write(d, "currenttemp.json", req["currenttemp"])
        iob = cli(["oref0-calculate-iob", "pumphistory.json", "profile.json", "clock.json"], d)
        assert iob[0] == rep["iob"]
        write(d, "iob.json", iob)
        meal = cli(["oref0-meal", "pumphistory.json", "profile.json", "clock.json",
                    "glucose.json", "basalprofile.json", "carbhistory.json"], d)
        assert meal == rep["meal"]
        write(d, "meal.json", meal)
        args = ["oref0-determine-basal", "iob.json", "currenttemp.json", "glucose.json",
                "profile.json", "--meal", "meal.json", "--currentTime", req["clock"]]
        if req["microbolus"]:
            args.append("--microbolus")
        assert cli(args, d) == rep["suggested"], (req["microbolus"], req["clock"])
    assert any(req["microbolus"] for req, _ in cases) and not all(
        req["microbolus"] for req, _ in cases)


def test_numeric_timestamps_decide_as_iso_strings(recorded) -> None:
    """The policy's epoch-ms pump-history times give the suggestions ISO strings give."""
    import datetime as dt

    def to_iso(ms: int) -> str:
        return dt.datetime.fromtimestamp(ms / 1000, dt.UTC).strftime(
            "%Y-%m-%dT%H:%M:%S+00:00")

    w = OrefWorker()
    try:
        for recs, _ in recorded.values():
            for req, rep in recs[::3]:
                iso_req = json.loads(json.dumps(req))
                for r in iso_req["pumphistory"]:
                    r["timestamp"] = to_iso(r["timestamp"])
                for r in iso_req["carbhistory"]:
                    r["created_at"] = to_iso(r["created_at"])
                got = w.request("determine", **iso_req)
                assert got["suggested"] == rep["suggested"]
                assert got["meal"] == rep["meal"]
                # IOB equal; its lastTemp echoes the record's timestamp as it was written.
                a, b = dict(got["iob"]), dict(rep["iob"])
                ta, tb = a.pop("lastTemp"), b.pop("lastTemp")
                assert a == b
                if "timestamp" in tb:
                    assert to_iso(tb.pop("timestamp")) == ta.pop("timestamp")
                assert ta == tb
    finally:
        w.close()


def _determine_request(recorded) -> dict:
    recs, _ = recorded[("child#008", "oref1")]
    return recs[len(recs) // 2][0]


def test_killed_worker_is_restarted_with_the_same_answer(recorded) -> None:
    req = _determine_request(recorded)
    w = OrefWorker()
    try:
        first = w.request("determine", **req)
        pid = w.pid
        os.kill(pid, signal.SIGKILL)
        w.proc.wait()  # the worker is gone before the next request
        again = w.request("determine", **req)
        assert w.starts == 2 and w.pid != pid
        for k in ("suggested", "iob", "meal"):
            assert again[k] == first[k]
    finally:
        w.close()


def test_worker_that_keeps_dying_fails_loudly(recorded, tmp_path: Path) -> None:
    req = _determine_request(recorded)
    w = OrefWorker(command=["node", "-e", "process.exit(7)"])
    with pytest.raises(OrefWorkerError, match=r"died on request 'determine' 2 times \(exit 7\)"):
        w.request("determine", **req)
    assert w.starts == 2


def test_worker_error_reply_raises(recorded) -> None:
    req = dict(_determine_request(recorded))
    req["profile"] = {k: v for k, v in req["profile"].items() if k != "current_basal"}
    w = OrefWorker()
    try:
        with pytest.raises(OrefWorkerError, match="could not get current basal"):
            w.request("determine", **req)
        assert w.request("ping")["pong"] is True  # the worker survives a bad request
    finally:
        w.close()


def test_study_run_fails_instead_of_basal(tmp_path: Path, monkeypatch) -> None:
    """aps-study with an oref policy and no oref0 installed: the run fails with the reason
    (exit 1, one line), no table written."""
    empty = tmp_path / "no_oref0"
    empty.mkdir()
    env = {**os.environ, "APS_OREF0_DIR": str(empty)}
    out = tmp_path / "study"
    p = subprocess.run([str(ROOT / ".venv" / "bin" / "aps-study"), "--patients", "adult#001",
                        "--policies", "oref0", "--days", "0.05", "--workers", "1",
                        "--out", str(out), "--quiet", "--no-figures"],
                       capture_output=True, text=True, env=env, timeout=300, check=False)
    assert p.returncode == 1, p.stderr
    # One line: the reason, not the worker's "Compute Failed" log with the task's traceback
    # (nor the scheduler's port warning).
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("aps-study: error: ") and "oref0" in lines[0]
    assert not (out / "study.json").exists()


def test_oref_policies_are_study_policies() -> None:
    """Flag form and study files take oref0/oref1 (the clinical model's reference policies)."""
    from aps_study.clinical import build_parser, valid_policy
    from aps_study.spec import _policy_ok

    assert valid_policy("oref0") and valid_policy("oref1") and not valid_policy("oref2")
    assert _policy_ok("clinical", "oref1") and not _policy_ok("patient", "oref1")
    assert "oref1" in build_parser().format_help()
