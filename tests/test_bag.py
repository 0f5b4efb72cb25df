"""Bags of runs: recorder (through the harness), aps-bag tools, replay, crash recovery.

Runs go through the launch harness (separate OS processes, a leased ROS_DOMAIN_ID each). The
bag is read back with readers that are not ours (``mcap`` + ``mcap_ros2``, ``rosbags``) and
compared with what the run itself reported (summary.json, trace.json); type hashes are checked
against rosidl's own files. Waiting is on conditions with deadlines, never on fixed sleeps.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from aps_bringup.harness import HarnessError, RunConfig, run
from aps_bringup.processes import DomainLease, ros_env
from aps_common.topics import DATA_QOS, GRAPH_TOPICS, LATCHED_QOS
from aps_offline.schedule import extend_schedule
from conftest import ROOT, wait_until

PAPER = str(ROOT / "offline/configs/paper.yaml")
DAY = str(ROOT / "scenarios/paper_day.yaml")
TALKER = ROOT.parent / "shared" / "fixtures" / "rosbag2" / "talker"
STEPS = 288
LAMBDA1 = [0, 2, 4, 7, 10]
SHARE = Path(sys.prefix) / "share"
STEP_NS = 300 * 10**9


def _run(out: Path, policy: str, steps: int = STEPS, **kw) -> dict:
    return run(RunConfig(system_file=PAPER, scenario_file=DAY, policy=policy, steps=steps,
                         out_dir=str(out), record=True, connect_timeout_s=120.0, **kw))


@pytest.fixture(scope="module")
def runs(paper_run) -> dict[str, dict]:
    """The session's shared recorded runs (tests/conftest.py; copy a bag before changing it)."""
    return {name: paper_run(name) for name in ("self-triggered", "periodic", "lambda1")}


def _bag(summary: dict) -> Path:
    return Path(summary["out_dir"]) / "bag"


def _rosidl_hash(msgtype: str) -> str:
    pkg, kind, name = msgtype.split("/")
    doc = json.loads((SHARE / pkg / kind / f"{name}.json").read_text())
    return next(h["hash_string"] for h in doc["type_hashes"] if h["type_name"] == msgtype)


def _aps_bag(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aps_bag.cli", *map(str, args)], check=False,
                          capture_output=True, text=True, timeout=timeout)


# ----- schemas -----------------------------------------------------------------------------
def test_schema_definitions_are_complete():
    """rosbags' RIHS01 of our concatenated definition equals rosidl's hash: the definition
    is the type's full text with every dependency."""
    from aps_bag.msgdefs import message_definition, rosbags_type_hash

    for _, msgtype, _ in GRAPH_TOPICS:
        d = message_definition(msgtype)
        assert rosbags_type_hash(msgtype, d) == _rosidl_hash(msgtype), msgtype
        if msgtype.startswith("aps_msgs/"):
            # Dependency sections named as rosbag2 names them (the fixture's Log -> Time).
            assert "\nMSG: builtin_interfaces/Time\n" in d and "/msg/" not in d


# ----- round trip --------------------------------------------------------------------------
def test_round_trip_mcap_and_rosbags(runs):
    s = runs["self-triggered"]
    bag = _bag(s)
    trace = json.loads((Path(s["out_dir"]) / "trace.json").read_text())
    # Nothing lost: the bag's count per topic equals what was published on it.
    assert s["bag_messages_lost"] == 0
    for topic, n in s["published"].items():
        assert s["bag_counts"][topic] == n, topic
    assert s["bag_counts"]["/run/info"] == 1
    assert s["bag_counts"]["/plant/state"] == STEPS + 1
    assert s["bag_counts"]["/pump/delivery"] == STEPS
    assert s["bag_counts"]["/cgm/measurement"] == s["transmissions"]

    # 1. mcap + mcap_ros2 (the Foxglove reader)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    mcap_file = bag / yaml.safe_load((bag / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["relative_file_paths"][0]
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {sc.encoding for sc in summary.schemas.values()} == {"ros2msg"}
        assert {ch.message_encoding for ch in summary.channels.values()} == {"cdr"}
        for ch in summary.channels.values():
            assert yaml.safe_load(ch.metadata["offered_qos_profiles"])
        counts: Counter = Counter()
        tx, states, inputs = [], {}, {}
        for schema, channel, message, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            assert channel.metadata["topic_type_hash"] == _rosidl_hash(schema.name)
            if hasattr(msg, "stamp"):  # log time = simulated time of the message
                stamp = msg.stamp.sec * 10**9 + msg.stamp.nanosec
                assert message.log_time == message.publish_time == stamp
            if channel.topic == "/cgm/measurement":
                tx.append(msg.step)
            elif channel.topic == "/plant/state":
                states[msg.step] = list(msg.state)
                assert message.log_time == msg.step * STEP_NS
            elif channel.topic == "/pump/delivery":
                inputs[msg.step] = list(msg.input)
            elif channel.topic == "/clock":
                assert message.log_time == msg.clock.sec * 10**9 + msg.clock.nanosec
    assert dict(counts) == {t: n for t, n in s["bag_counts"].items() if n}
    assert tx == s["transmission_steps"]
    assert [states[t] for t in sorted(states)] == trace["state"]
    assert [inputs[t] for t in sorted(inputs)] == trace["input"][:STEPS]

    # 2. rosbags (AnyReader over the bag directory: metadata.yaml + MCAP)
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as r:
        assert {c.topic: c.msgcount for c in r.connections} == s["bag_counts"]
        for c in r.connections:
            assert c.digest == _rosidl_hash(c.msgtype)
        cgm = [c for c in r.connections if c.topic == "/cgm/measurement"]
        rb_tx = [r.deserialize(raw, c.msgtype).step for c, _, raw in r.messages(cgm)]
        ps = [c for c in r.connections if c.topic == "/plant/state"]
        rb_states = [r.deserialize(raw, c.msgtype).state.tolist() for c, _, raw in
                     r.messages(ps)]
        assert r.duration == STEPS * STEP_NS + 1  # rosbags counts both ends
    assert rb_tx == s["transmission_steps"]
    assert rb_states == trace["state"]


def test_metadata_is_what_rosbag2_reads(runs):
    s = runs["self-triggered"]
    bag = _bag(s)
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["compression_mode"] == "" and info["compression_format"] == ""
    assert all((bag / p).is_file() for p in info["relative_file_paths"])
    assert [f["path"] for f in info["files"]] == info["relative_file_paths"]
    assert info["starting_time"]["nanoseconds_since_epoch"] == 0
    assert info["duration"]["nanoseconds"] == STEPS * STEP_NS
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert set(topics) == {t for t, _, _ in GRAPH_TOPICS}
    assert info["message_count"] == sum(t["message_count"] for t in topics.values())
    assert info["files"][0]["message_count"] == info["message_count"]
    for name, msgtype, latched in GRAPH_TOPICS:
        tm = topics[name]["topic_metadata"]
        assert tm["type"] == msgtype
        assert tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"] == _rosidl_hash(msgtype)
        qos = tm["offered_qos_profiles"]
        assert isinstance(qos, list) and qos, name  # v9: a YAML list, enum names
        declared = LATCHED_QOS if latched else DATA_QOS  # what the graph's publishers offer
        assert qos[0]["reliability"] == declared.reliability.name.lower()
        assert qos[0]["durability"] == declared.durability.name.lower()
        assert topics[name]["message_count"] == s["bag_counts"][name]
    # rosbags' rosbag2 reader (a reimplementation of rosbag2's metadata parsing) accepts it.
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:
        assert r.message_count == info["message_count"]
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in r.connections}
        assert qos["/run/info"].durability.name == "TRANSIENT_LOCAL"


# ----- aps-bag count / info / report ---------------------------------------------------------
@pytest.mark.parametrize("name", ["periodic", "self-triggered", "lambda1"])
def test_count_equals_run_summary(runs, name):
    s = runs[name]
    p = _aps_bag("count", _bag(s), "--json")
    assert p.returncode == 0, p.stderr
    c = json.loads(p.stdout)
    assert c["transmissions"] == s["transmissions"]
    assert c["steps"] == s["steps"]
    assert c["periodic_transmissions"] == s["periodic_transmissions"]
    assert c["reduction_percent"] == pytest.approx(s["reduction_percent"], abs=1e-4)
    assert c["max_gap"] == s["max_gap"]
    assert c["alpha"] == s["alpha"] == 3
    assert c["all_gaps_within_alpha"] is True and max(c["gaps"]) <= c["alpha"]
    assert c["gap_histogram"] == s["gap_histogram"]
    assert c["transmission_steps"] == s["transmission_steps"]
    if name == "periodic":
        assert c["transmissions"] == STEPS and set(c["gaps"]) == {1}
    if name == "lambda1":
        assert c["transmission_steps"] == extend_schedule(LAMBDA1, 60)
    text = _aps_bag("count", _bag(s))
    assert text.returncode == 0 and f"CGM transmissions:       {s['transmissions']}" in text.stdout


def test_info(runs):
    s = runs["lambda1"]
    p = _aps_bag("info", _bag(s))
    assert p.returncode == 0, p.stderr
    assert "Storage id:        mcap" in p.stdout
    assert "Duration:          18000.000000000s" in p.stdout
    for topic, n in s["bag_counts"].items():
        assert f"Topic: {topic} | " in p.stdout and f"| Count: {n} |" in p.stdout
    d = json.loads(_aps_bag("info", _bag(s), "--json").stdout)
    assert d["messages"] == sum(s["bag_counts"].values())
    bad = _aps_bag("info", "/nonexistent/bag")
    assert bad.returncode == 2 and "no such bag" in bad.stderr and "Traceback" not in bad.stderr


def test_report(runs, tmp_path):
    s = runs["lambda1"]
    p = _aps_bag("report", _bag(s), "--out", tmp_path / "rep", timeout=300)
    assert p.returncode == 0, p.stderr
    pngs = sorted((tmp_path / "rep").glob("*.png"))
    assert [f.stem for f in pngs] == ["gaps", "glucose", "insulin", "invariant_2d",
                                      "invariant_3d"]
    assert all(f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for f in pngs)
    page = (tmp_path / "rep" / "report.html").read_text()
    assert page.count('src="data:image/png;base64,') == len(pngs)
    assert "<th>transmissions</th><td>" + str(s["transmissions"]) + "</td>" in page
    assert "<th>state_violations</th><td>0</td>" in page
    assert "src=\"http" not in page and "<link" not in page  # self-contained


def test_reindex_rebuilds_metadata(runs, tmp_path):
    import shutil

    src = _bag(runs["lambda1"])
    bag = tmp_path / "bag"
    shutil.copytree(src, bag)
    original = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    (bag / "metadata.yaml").unlink()
    p = _aps_bag("reindex", bag)
    assert p.returncode == 0, p.stderr
    rebuilt = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for key in ("version", "storage_identifier", "message_count", "duration", "starting_time",
                "relative_file_paths"):
        assert rebuilt[key] == original[key], key
    by_name = {t["topic_metadata"]["name"]: t for t in rebuilt["topics_with_message_count"]}
    for t in original["topics_with_message_count"]:
        assert by_name[t["topic_metadata"]["name"]] == t


# ----- replay --------------------------------------------------------------------------------
def _context(domain_id: int):
    import rclpy

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    return ctx


def _sync_topic(node: str) -> str:
    from aps_common import topics

    f = getattr(topics, "sync_topic", None)
    return f(node) if f is not None else topics.SYNC


def test_replay_reproduces_insulin_schedules(runs, tmp_path):
    """Replaying a bag's CGM measurements (and /run/info) into a fresh controller gives the
    recorded insulin schedules."""
    import rclpy
    from aps_bag.analysis import load_run
    from aps_msgs.msg import InsulinSchedule, StepSync
    from rclpy.executors import SingleThreadedExecutor

    s = runs["self-triggered"]
    recorded = load_run(_bag(s), ("/controller/schedule", "/run/info")).schedules
    assert len(recorded) == s["transmissions"] > 0
    lease = DomainLease()
    ctx = _context(lease.domain_id)
    proc = None
    try:
        node = rclpy.create_node("replay_check", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        got: list = []
        beats: dict = {}
        node.create_subscription(InsulinSchedule, "/controller/schedule", got.append, DATA_QOS)

        def beat(m: StepSync) -> None:
            if m.step == -1:
                beats.update(zip(m.topics, m.published_counts))
        node.create_subscription(StepSync, _sync_topic("controller"), beat, DATA_QOS)
        params = tmp_path / "params.yaml"
        params.write_text(yaml.safe_dump({"controller": {"ros__parameters": {
            "system_file": PAPER, "policy": "self-triggered", "steps": STEPS,
            "mode": "realtime", "auth_key_file": ""}}}))
        env = ros_env(lease.domain_id)
        log = open(tmp_path / "controller.log", "wb")  # noqa: SIM115
        proc = subprocess.Popen([sys.executable, "-m", "aps_controller.controller_node",
                                 "--ros-args", "-r", "__node:=controller", "--params-file",
                                 str(params)], env=env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        # A managed node makes its topics when configured and plans only once active (as a
        # lifecycle manager would bring it up).
        from aps_bringup.lifecycle import Supervisor

        supervisor = Supervisor(node, ["controller"])
        supervisor.run([("controller", "configure")], lambda: ex.spin_once(timeout_sec=0.05))
        wait_until(lambda: beats.get("pub:/controller/schedule", 0) >= 1 or proc.poll() is not None,
                   "the controller", 120, step=lambda: ex.spin_once(timeout_sec=0.05))
        assert proc.poll() is None, (tmp_path / "controller.log").read_text()
        supervisor.run([("controller", "activate")], lambda: ex.spin_once(timeout_sec=0.05))
        rp = subprocess.Popen([sys.executable, "-m", "aps_bag.cli", "replay", _bag(s),
                               "--topics", "/cgm/measurement", "/run/info", "--rate", "0",
                               "--wait-for-subscribers", "60"], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_until(lambda: len(got) >= len(recorded) or rp.poll() not in (None, 0),
                   "the replayed schedules", 120, step=lambda: ex.spin_once(timeout_sec=0.05))
        out, err = rp.communicate(timeout=60)
        assert rp.returncode == 0, err
        assert json.loads(out)["published"] == {"/cgm/measurement": s["transmissions"],
                                                "/run/info": 1}
        assert len(got) == len(recorded)
        for a, b in zip(got, recorded):
            assert a.step == b.step and a.start_step == b.start_step
            assert a.next_transmission_step == b.next_transmission_step
            assert len(a.inputs) == len(b.inputs)
            np.testing.assert_allclose(np.asarray(a.inputs), np.asarray(b.inputs), atol=1e-6)
        ex.shutdown()
        node.destroy_node()
    finally:
        if proc is not None and proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        rclpy.try_shutdown(context=ctx)
        lease.release()


def test_replay_rosbag2_talker_fixture():
    """A bag rosbag2 itself recorded replays: a subscriber receives its 10 /topic messages."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    assert (TALKER / "metadata.yaml").is_file(), f"fixture missing: {TALKER}"
    lease = DomainLease()
    ctx = _context(lease.domain_id)
    try:
        node = rclpy.create_node("talker_check", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        got: list[str] = []
        node.create_subscription(String, "/topic", lambda m: got.append(m.data), QoSProfile(
            reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL))
        rp = subprocess.Popen([sys.executable, "-m", "aps_bag.cli", "replay", TALKER,
                               "--topics", "/topic", "--rate", "20",
                               "--wait-for-subscribers", "60"], env=ros_env(lease.domain_id),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_until(lambda: len(got) >= 10 or rp.poll() not in (None, 0),
                   "the talker's messages", 90, step=lambda: ex.spin_once(timeout_sec=0.05))
        out, err = rp.communicate(timeout=60)
        assert rp.returncode == 0, err
        assert got == [f"Hello, world! {i}" for i in range(10)]
        assert json.loads(out)["published"] == {"/topic": 10}

        # Start offset, two loops, and /clock published from the bag's log times.
        from mcap.reader import make_reader
        from rosgraph_msgs.msg import Clock

        with open(TALKER / "talker.mcap", "rb") as f:
            msgs = list(make_reader(f).iter_messages())
        start = min(m.log_time for _, _, m in msgs) + 2 * 10**9
        later = [m.log_time for _, c, m in msgs if c.topic == "/topic" and m.log_time >= start]
        assert 0 < len(later) < 10
        clocks: list[int] = []
        node.create_subscription(Clock, "/clock", lambda m: clocks.append(
            m.clock.sec * 10**9 + m.clock.nanosec), QoSProfile(depth=100))
        got.clear()
        rp = subprocess.Popen([sys.executable, "-m", "aps_bag.cli", "replay", TALKER,
                               "--topics", "/topic", "--rate", "50", "--loops", "2",
                               "--start-offset", "2", "--clock",
                               "--wait-for-subscribers", "60"], env=ros_env(lease.domain_id),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_until(lambda: len(got) >= 2 * len(later) or rp.poll() not in (None, 0),
                   "the looped messages", 90, step=lambda: ex.spin_once(timeout_sec=0.05))
        out, err = rp.communicate(timeout=60)
        assert rp.returncode == 0, err
        tail = [f"Hello, world! {i}" for i in range(10 - len(later), 10)]
        assert got == tail + tail
        wait_until(lambda: len(clocks) >= 2 * len(later),
                   "the clock", 30, step=lambda: ex.spin_once(timeout_sec=0.05))
        assert clocks == later + later
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        lease.release()


# ----- recorder killed mid-run -----------------------------------------------------------------
def _recorder_pid(out: Path) -> int | None:
    """The pid of the recorder process the harness started for ``out`` (its params file
    path is unique to the run)."""
    needle = str(out / "params.yaml").encode()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"aps_bag.recorder_node" in cmd and needle in cmd:
            return int(d.name)
    return None


def _plant_states_on_disk(bag: Path) -> int:
    from aps_bag.bagfile import scan_mcap

    files = list(bag.glob("*.mcap"))
    if not files:
        return 0
    scan = scan_mcap(files[0])
    ids = {cid for cid, ch in scan.channels.items() if ch.topic == "/plant/state"}
    return sum(m.channel_id in ids for m in scan.messages)


def _kill_mid_run(tmp_path: Path, sig: int) -> tuple[Path, BaseException | None]:
    """A realtime run (0.1 s per step, 100 steps) whose recorder gets ``sig`` once at least
    10 plant states are on disk in complete chunks."""
    out = tmp_path / "run"
    result: dict = {}

    def target() -> None:
        try:
            result["summary"] = _run(out, "self-triggered", steps=100, mode="realtime",
                                     rate=3000.0, extra_params={"recorder": {
                                         "chunk_bytes": 2048, "flush_period_s": 0.1}})
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            result["error"] = exc

    th = threading.Thread(target=target, daemon=True)
    th.start()
    deadline = time.monotonic() + 180
    while _plant_states_on_disk(out / "bag") < 10:
        assert th.is_alive(), f"run ended before the kill: {result}"
        assert time.monotonic() < deadline, "no plant states recorded"
        time.sleep(0.02)  # polling the file (not synchronization between processes)
    pid = _recorder_pid(out)
    assert pid is not None
    os.kill(pid, sig)
    th.join(timeout=120)
    assert not th.is_alive()
    return out / "bag", result.get("error")


def _contiguous_steps(bag: Path, topic: str = "/plant/state") -> list[int]:
    from aps_bag.analysis import load_run

    steps = sorted(load_run(bag, (topic,)).states)
    assert steps == list(range(len(steps)))
    return steps


def test_sigterm_mid_run_finishes_the_bag(tmp_path):
    bag, err = _kill_mid_run(tmp_path, signal.SIGTERM)
    assert isinstance(err, HarnessError) and "'recorder' exited with code 0" in str(err)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as r:  # a complete file: summary, index, footer
        counts = {c.topic: c.msgcount for c in r.connections}
        n = sum(1 for _ in r.messages())
    assert counts == {t["topic_metadata"]["name"]: t["message_count"]
                      for t in info["topics_with_message_count"]}
    assert n == info["message_count"] > 0
    steps = _contiguous_steps(bag)
    assert 10 <= len(steps) < 101  # stopped mid-run


def test_sigkill_mid_run_leaves_readable_chunks_and_reindex(tmp_path):
    from mcap.exceptions import McapError
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    bag, err = _kill_mid_run(tmp_path, signal.SIGKILL)
    assert isinstance(err, HarnessError) and "'recorder' exited with code -9" in str(err)
    assert not (bag / "metadata.yaml").exists()
    (mcap_file,) = bag.glob("*.mcap")
    # The mcap library's own stream reader reads the complete chunks, then hits the cut.
    readable = 0
    with open(mcap_file, "rb") as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                readable += isinstance(rec, Message)
        except (McapError, EOFError, ValueError):
            pass
    assert readable > 0
    p = _aps_bag("reindex", bag)
    assert p.returncode == 0, p.stderr
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["message_count"] == readable
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as r:  # the repaired file opens in any reader
        assert sum(c.msgcount for c in r.connections) == readable
    steps = _contiguous_steps(bag)
    assert 10 <= len(steps) < 101
    c = json.loads(_aps_bag("count", bag, "--json").stdout)
    # The bag ends mid-run: it says so, and counts over the steps it holds completely.
    assert c["incomplete"] is True and c["damaged_files"] == [mcap_file.name]
    assert 1 <= c["steps"] <= len(steps) and c["last_step_covered"] == c["steps"] - 1
    from mcap_ros2.reader import read_ros2_messages

    tx = [int(m.ros_msg.step) for m in read_ros2_messages(str(mcap_file),
                                                         topics=["/cgm/measurement"])]
    assert c["transmissions"] == len([t for t in tx if t < c["steps"]])


# ----- aps-run ---------------------------------------------------------------------------------
def test_aps_run_records_by_default(tmp_path):
    from aps_bringup.run import build_parser

    assert build_parser().parse_args(["--no-bag"]).no_bag is True
    out = tmp_path / "latest"
    p = subprocess.run([sys.executable, "-m", "aps_bringup.run", "--config", PAPER,
                        "--scenario", DAY, "--steps", "12", "--out", str(out)],
                       check=False, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["bag_messages_lost"] == 0
    assert (out / "bag" / "metadata.yaml").is_file()
    assert f"bag: {out / 'bag'}" in p.stdout


# ----- bags of the format before output feedback ------------------------------------------------

#: aps_msgs/msg/CgmMeasurement as it was recorded before the CGM sent glucose samples (the
#: historical definition, kept here as the bag's schema would carry it).
OLD_CGM_DEFINITION = """builtin_interfaces/Time stamp
int64 step
float64 glucose_mg_dl
float64[] state
uint32 transmission_index
uint64 sequence
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def test_old_format_bag_still_opens(tmp_path):
    """A bag with the old CgmMeasurement (glucose + state): `aps-bag count` reads it (one
    sample per transmission), and replay refuses to publish it as the new type."""
    from aps_bag.analysis import count, load_run, measurement_format, samples_of
    from aps_bag.replay import Player
    from mcap_ros2.writer import Writer

    bag = tmp_path / "old"
    bag.mkdir()
    steps = [0, 3, 6, 9]
    with open(bag / "old_0.mcap", "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("aps_msgs/msg/CgmMeasurement", OLD_CGM_DEFINITION)
        for i, k in enumerate(steps):
            ns = k * 300 * 10**9
            w.write_message("/cgm/measurement", schema, {
                "stamp": {"sec": k * 300, "nanosec": 0}, "step": k,
                "glucose_mg_dl": 110.0 + k, "state": [0.0, 0.0, float(k)],
                "transmission_index": i, "sequence": i}, log_time=ns, publish_time=ns)
        w.finish()
    c = count(bag)
    assert c["transmissions"] == len(steps) and c["transmission_steps"] == steps
    assert c["measurement_format"] == "state" and c["samples"] == len(steps)
    assert c["gaps"] == [3, 3, 3]
    data = load_run(bag, ("/cgm/measurement",))
    assert [samples_of(m) for m in data.measurements] == [[(k, 110.0 + k)] for k in steps]
    assert all(measurement_format(m) == "state" for m in data.measurements)
    # The CLI as a user runs it.
    out = subprocess.run([str(ROOT / ".venv/bin/aps-bag"), "count", str(bag)],
                         capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 0 and "format state" in out.stdout, out.stdout + out.stderr
    # Raw replay of the old bytes as today's type would hand subscribers garbage: skipped.
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        player = Player(bag, context=ctx)
        assert "/cgm/measurement" in player.skipped and not player.pubs
        assert "older format" in player.skipped["/cgm/measurement"]
        player.node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
