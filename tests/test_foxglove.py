"""Bags as Foxglove reads them: every message decoded with Foxglove's own npm packages.

``tools/foxglove-check/decode.mjs`` (installed by ``make foxglove-check``: ``npm ci`` of the
pinned @mcap/core, @mcap/support, @foxglove/rosmsg and @foxglove/rosmsg2-serialization) reads a
bag the way the Foxglove app does: each ``ros2msg`` schema parsed by ``@foxglove/rosmsg``, each
CDR message decoded by ``@foxglove/rosmsg2-serialization``'s MessageReader. A recorded run's bag
must decode with 0 errors, and the values decoded there (not by our readers) must equal the
run's summary. Schemas are written as rosbag2 writes them (``MSG: pkg/Type``); a bag with the
long names this project wrote before (``MSG: std_msgs/msg/Header``) fails in Foxglove, which
the last test shows the check catches.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
from aps_bringup.harness import RunConfig, run

ROOT = Path(__file__).resolve().parents[1]
CHECK = ROOT / "tools" / "foxglove-check"
TALKER = ROOT.parent / "shared" / "fixtures" / "rosbag2" / "talker"
PAPER = str(ROOT / "offline/configs/paper.yaml")
DAY = str(ROOT / "scenarios/paper_day.yaml")
STEPS = 288


def decode(bag: Path, dump: Path | None = None) -> tuple[int, dict]:
    """Run the Foxglove check on ``bag``: (exit status, its report)."""
    node = shutil.which("node")
    assert node is not None, "node (Node.js 20) is needed: the Foxglove check runs on it"
    assert (CHECK / "node_modules" / "@foxglove" / "rosmsg2-serialization").is_dir(), \
        "Foxglove's packages are not installed: run `make foxglove-check`"
    cmd = [node, str(CHECK / "decode.mjs"), str(bag)] + (["--dump", str(dump)] if dump else [])
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert p.stdout.strip(), p.stderr
    return p.returncode, json.loads(p.stdout)


def test_rosbag2_fixture_decodes():
    """The check reads a bag rosbag2 itself recorded (talker: std_msgs/String, rosout)."""
    rc, rep = decode(TALKER)
    assert rc == 0 and rep["errors"] == 0, rep["first_errors"]
    assert rep["topics"]["/topic"]["count"] == 10 and rep["topics"]["/rosout"]["count"] == 10


def test_dependency_sections_are_named_as_rosbag2_names_them():
    """The dependency sections of our complete definitions are named as in the bag rosbag2
    recorded (rcl_interfaces/msg/Log there: ``MSG: builtin_interfaces/Time``), and every
    field of each section is the installed .msg's."""
    from aps_bag.bagfile import BagReader
    from aps_bag.msgdefs import message_definition

    def sections(text: str) -> list[str]:
        return [ln for ln in text.splitlines() if ln.startswith("MSG: ")]

    theirs = BagReader(TALKER).definition("rcl_interfaces/msg/Log")
    assert sections(message_definition("rcl_interfaces/msg/Log")) == sections(theirs) == \
        ["MSG: builtin_interfaces/Time"]
    diag = message_definition("diagnostic_msgs/msg/DiagnosticArray")
    assert sorted(sections(diag)) == ["MSG: builtin_interfaces/Time",
                                      "MSG: diagnostic_msgs/DiagnosticStatus",
                                      "MSG: diagnostic_msgs/KeyValue", "MSG: std_msgs/Header"]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[dict, dict, list[dict]]:
    """One recorded self-triggered day, decoded by the Foxglove check."""
    out = tmp_path_factory.mktemp("foxglove") / "run"
    s = run(RunConfig(system_file=PAPER, scenario_file=DAY, policy="self-triggered",
                      steps=STEPS, out_dir=str(out), record=True, connect_timeout_s=120.0))
    dump = out / "decoded.jsonl"
    rc, rep = decode(out / "bag", dump)
    assert rc == 0, rep["first_errors"]
    msgs = [json.loads(line) for line in dump.read_text().splitlines()]
    return s, rep, msgs


def test_every_message_decodes(recorded):
    s, rep, msgs = recorded
    assert rep["errors"] == 0, rep["first_errors"]
    # Every message of every topic the bag holds, /diagnostics included.
    assert {t: v["count"] for t, v in rep["topics"].items()} == \
        {t: n for t, n in s["bag_counts"].items() if n}
    assert rep["messages"] == len(msgs) == sum(s["bag_counts"].values())
    assert rep["topics"]["/diagnostics"]["count"] > 0
    assert rep["topics"]["/diagnostics"]["type"] == "diagnostic_msgs/msg/DiagnosticArray"


def test_decoded_values_equal_the_summary(recorded):
    s, _, msgs = recorded
    by = {}
    for m in msgs:
        by.setdefault(m["topic"], []).append(m["message"])
    tx = by["/cgm/measurement"]
    assert len(tx) == s["transmissions"]
    assert sorted(int(m["step"]) for m in tx) == s["transmission_steps"]
    assert sum(len(m["samples"]) for m in tx) == s["samples"]
    states = by["/plant/state"]
    assert len(states) == STEPS + 1
    glucose = [m["glucose_mg_dl"] for m in states]
    assert min(glucose) == s["glucose_min_mg_dl"] and max(glucose) == s["glucose_max_mg_dl"]
    deliveries = by["/pump/delivery"]
    assert len(deliveries) == s["deliveries"]
    assert sum(m["source"] == 1 for m in deliveries) == s["fallback_steps"]
    assert all(len(m["auth_tag"]) == 32 for m in deliveries + tx)  # HMAC-SHA256 tags
    (info,) = by["/run/info"]
    assert (info["policy"], int(info["steps"]), info["alpha"]) == \
        (s["policy"], s["steps"], s["alpha"])
    assert len(by["/controller/schedule"]) == s["schedules"]
    # Diagnostics: each array names its node's status, with a header stamp Foxglove can plot.
    diag = by["/diagnostics"]
    assert all(m["header"]["stamp"].keys() == {"sec", "nanosec"} for m in diag)
    assert {st["name"].split(":")[0] for m in diag for st in m["status"]} >= \
        {"plant", "cgm", "controller", "pump"}


def test_long_dependency_names_fail_in_foxglove(tmp_path):
    """The check can fail: DiagnosticArray with the dependency sections named
    ``MSG: std_msgs/msg/Header`` (what this project wrote before) is refused by Foxglove's
    parser on every message, as the Foxglove app refused the bags of `make run`."""
    from aps_bag.msgdefs import message_definition
    from mcap_ros2.writer import Writer

    typ = "diagnostic_msgs/msg/DiagnosticArray"
    good = message_definition(typ)
    long_names = "\n".join(
        line.replace("/", "/msg/", 1) if line.startswith("MSG: ") else line
        for line in good.split("\n"))
    assert "MSG: std_msgs/msg/Header" in long_names
    bag = tmp_path / "old"
    bag.mkdir()
    for name, definition in (("good", good), ("long", long_names)):
        with open(bag / f"{name}.mcap", "wb") as f:
            w = Writer(f)
            schema = w.register_msgdef(typ, definition)
            for k in range(3):
                w.write_message(f"/{name}", schema, {
                    "header": {"stamp": {"sec": k, "nanosec": 0}, "frame_id": ""},
                    "status": []}, log_time=k, publish_time=k)
            w.finish()
    rc, rep = decode(bag)
    assert rc == 1
    assert rep["topics"]["/good"] == {"type": typ, "count": 3, "errors": 0}
    assert rep["topics"]["/long"] == {"type": typ, "count": 3, "errors": 3}
    assert "std_msgs/Header" in rep["first_errors"][0]["error"]
