"""Foxglove bridge, ``aps-bag serve``, /diagnostics and the 3-D scene (issue 13).

The graph runs through ``aps-run`` (separate OS processes, a leased ROS_DOMAIN_ID); a
Foxglove protocol client written from the protocol (``aps_viz.wsclient``, not the SDK) connects to
the bridge. What it receives is decoded with rosbags' CDR decoder from the schema the server
advertised and compared with the bag of the same run, read with mcap_ros2 (aps_bag's reader).
Waits are on conditions with deadlines.
"""

from __future__ import annotations

import asyncio
import subprocess
import sys

import numpy as np
import pytest
from aps_viz.wsclient import PLAY, Client
from conftest import ROOT, wait_until

PAPER = str(ROOT / "offline/configs/paper.yaml")
STEPS = 24
DELIMITER = "=" * 80
#: The first schedule is lost (the pump runs on basal until the next one: fallback) and two
#: meals outside W push the state out of C∞ (the controller reports it).
FAULTS = """name: viz
seed: 1
links:
  controller_to_pump: {drop_steps: [0]}
disturbance:
  - {step: 8, w: [40.0]}
  - {step: 9, w: [40.0]}
"""


def typestore_from_schema(name: str, schema: str):
    """A rosbags type store knowing ``name`` from a complete ros2msg definition."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    chunks = schema.split(DELIMITER + "\n")
    types = dict(get_types_from_msg(chunks[0], name))
    for chunk in chunks[1:]:
        head, _, body = chunk.partition("\n")
        pkg, _, tname = head.removeprefix("MSG:").strip().rpartition("/")
        types.update(get_types_from_msg(body, f"{pkg.split('/')[0]}/msg/{tname}"))
    store.register(types)
    return store


def measurement_values(m) -> tuple:
    return (int(m.step), int(m.sequence), int(m.transmission_index),
            [(int(s.step), float(s.glucose_mg_dl)) for s in m.samples])


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """One run with the bridge (and FAULTS); a client subscribed before the run starts (the
    harness waits for it: --viz-wait-clients 1) and reading until the bridge closes."""
    tmp = tmp_path_factory.mktemp("viz")
    out = tmp / "run"
    faults = tmp / "faults.yaml"
    faults.write_text(FAULTS)
    proc = subprocess.Popen(
        [sys.executable, "-m", "aps_bringup.run", "--config", PAPER, "--steps", str(STEPS),
         "--out", str(out), "--viz", "--viz-port", "0", "--viz-wait-clients", "1",
         "--faults", str(faults)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    topics = ["/cgm/measurement", "/viz/scene", "/diagnostics", "/clock"]
    try:
        port_file = out / "bridge.port"
        wait_until(lambda: port_file.is_file() or proc.poll() is not None, "the bridge's port file",
                   90, poll_s=0.05)
        assert proc.poll() is None, proc.communicate()[0]
        port = int(port_file.read_text())

        async def session() -> Client:
            c = await Client.connect(f"ws://127.0.0.1:{port}")
            await c.wait_advertised(topics)
            await c.subscribe(topics)
            await c.receive_until(lambda got: False, timeout_s=180)  # until the bridge stops
            return c
        client = asyncio.run(session())
        stdout, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stdout
    return out, client.got


def test_bridge_serves_measurements_as_recorded(live) -> None:
    from aps_bag.bagfile import BagReader

    out, got = live
    ch = got.channels["/cgm/measurement"]
    assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == (
        "cdr", "ros2msg", "aps_msgs/msg/CgmMeasurement")
    store = typestore_from_schema(ch["schemaName"], ch["schema"])
    live_msgs = [(t, measurement_values(store.deserialize_cdr(d, ch["schemaName"])))
                 for t, d in got.messages["/cgm/measurement"]]
    bag = [(m.log_time, measurement_values(d))
           for m, d in BagReader(out / "bag").decoded(["/cgm/measurement"])]
    assert len(bag) > 0
    assert live_msgs == bag
    # the server's time follows /clock (the Time capability)
    assert got.times and max(got.times) == max(t for t, _ in got.messages["/clock"])


def test_bridge_scene_carries_the_invariant_set(live) -> None:
    import json

    from aps_bag.bagfile import BagReader
    from aps_offline.design import load_design

    out, got = live
    assert got.channels["/viz/scene"]["schemaName"] == "foxglove.SceneUpdate"
    scenes = [json.loads(d) for _, d in got.messages["/viz/scene"]]
    assert len(scenes) >= STEPS + 1  # at least one per plant state
    ents = {}  # what the viewer holds: the latest entity of each id
    for sc in scenes:
        ents.update({e["id"]: e for e in sc["entities"]})
    assert "invariant_set" in {e["id"] for e in scenes[0]["entities"]}  # the first is full
    pts = np.array([[p["x"], p["y"], p["z"]] for p in ents["invariant_set"]["triangles"][0]["points"]])
    V = load_design(PAPER).C.vertices()
    # the scale is the one the state sphere tells: compare in model units through the state
    states = [d for _, d in BagReader(out / "bag").decoded(["/plant/state"])]
    x_last = np.array(states[-1].state[:3])
    sphere = ents["state"]["spheres"][0]["pose"]["position"]
    p_last = np.array([sphere["x"], sphere["y"], sphere["z"]])
    scale = np.linalg.norm(p_last) / np.linalg.norm(x_last)
    assert np.allclose(p_last, scale * x_last)
    mesh = np.unique(np.round(pts / scale, 6), axis=0)
    assert mesh.shape == np.unique(np.round(V, 6), axis=0).shape
    for v in V:  # every vertex of C∞ is a mesh point, and every mesh point a vertex
        assert np.min(np.linalg.norm(mesh - v, axis=1)) < 1e-6
    for p in mesh:
        assert np.min(np.linalg.norm(V - p, axis=1)) < 1e-6
    # one transmission mark per CGM transmission, at the state of its step; the path has a
    # segment per step
    tx_steps = sorted(int(k.split("/")[1]) for k in ents if k.startswith("tx/"))
    cgm = [d for _, d in BagReader(out / "bag").decoded(["/cgm/measurement"])]
    assert tx_steps == [int(d.step) for d in cgm]
    for d in cgm:
        mark = ents[f"tx/{d.step}"]["spheres"][0]["pose"]["position"]
        assert np.allclose([mark["x"], mark["y"], mark["z"]],
                           scale * np.array(states[int(d.step)].state[:3]))
    assert sorted(int(k.split("/")[1]) for k in ents if k.startswith("path/")) == list(
        range(1, STEPS + 1))


def test_bag_serve_plays_every_measurement_with_recorded_times(live) -> None:
    from aps_bag.bagfile import BagReader

    out, _ = live
    bag = out / "bag"
    reader = BagReader(bag)
    want = [(m.log_time, m.data) for m in reader.messages(["/cgm/measurement"])]
    t0, t1 = reader.time_range()
    proc = subprocess.Popen([sys.executable, "-m", "aps_bag.cli", "serve", str(bag), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()  # "serving BAG (...) on ws://HOST:PORT"
        assert line.startswith("serving "), (line, proc.stderr.read() if proc.poll() else "")
        url = line.split(" on ")[-1].strip()

        async def session() -> Client:
            c = await Client.connect(url)
            await c.wait_advertised(["/cgm/measurement"])
            info = c.got.server_info
            assert "playbackControl" in info["capabilities"]
            assert (info["dataStartTime"]["sec"] * 10**9 + info["dataStartTime"]["nsec"],
                    info["dataEndTime"]["sec"] * 10**9 + info["dataEndTime"]["nsec"]) == (t0, t1)
            await c.subscribe(["/cgm/measurement"])
            await c.playback(PLAY, speed=1e4, request_id="play-1")  # 5-min steps in 30 ms
            got = c.got.messages["/cgm/measurement"]
            await c.receive_until(lambda g: len(got) >= len(want) and any(
                p["status"] == "ended" for p in g.playback), timeout_s=60)
            # seek back to the third message and play again: from there to the end
            await c.playback(PLAY, speed=1e4, seek_ns=want[2][0], request_id="seek-1")
            await c.receive_until(lambda g: len(got) >= 2 * len(want) - 2, timeout_s=60)
            await c.close()
            return c
        c = asyncio.run(session())
    finally:
        proc.send_signal(2)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    got = c.got.messages["/cgm/measurement"]
    assert got[:len(want)] == want  # every message, in order, recorded log times and bytes
    assert got[len(want):] == want[2:]
    replies = {p["request_id"]: p for p in c.got.playback}
    assert replies["play-1"]["status"] == "playing"
    assert replies["seek-1"]["did_seek"] and replies["seek-1"]["time"] == want[2][0]


def test_diagnostics_in_bag_follow_fallback_and_invariant(live) -> None:
    from aps_bag.bagfile import BagReader
    from aps_msgs.msg import PumpDelivery

    out, got = live
    r = BagReader(out / "bag")
    assert r.topics["/diagnostics"].type == "diagnostic_msgs/msg/DiagnosticArray"
    step_ns = 300 * 10**9
    by_node: dict[str, dict[int, tuple[int, dict]]] = {}
    for m, d in r.decoded(["/diagnostics"]):
        assert m.log_time == d.header.stamp.sec * 10**9 + d.header.stamp.nanosec
        for s in d.status:
            node = s.name.split(":")[0]
            step = m.log_time // step_ns
            assert step not in by_node.get(node, {}), f"two reports of {node} at step {step}"
            by_node.setdefault(node, {})[step] = (s.level[0] if isinstance(s.level, bytes)
                                                 else int(s.level),
                                                 {kv.key: kv.value for kv in s.values})
    # lockstep: one array per finished step and node
    assert sorted(by_node["plant"]) == list(range(STEPS + 1))
    for node in ("cgm", "controller", "pump"):
        assert sorted(by_node[node]) == list(range(STEPS)), node
    # pump: WARN exactly at the steps it delivered the basal fallback
    fallback = {d.step for _, d in r.decoded(["/pump/delivery"])
                if d.source == PumpDelivery.SOURCE_FALLBACK}
    assert fallback, "the fault plan should cause a fallback"
    assert {t for t, (lvl, _) in by_node["pump"].items() if lvl == 1} == fallback
    assert all(lvl == 0 for t, (lvl, _) in by_node["pump"].items() if t not in fallback)
    # controller: ERROR exactly while its latest estimate is outside C∞
    outside, inside_now = set(), True
    estimates = {d.step: d.inside_invariant for _, d in r.decoded(["/controller/estimate"])}
    for t in range(STEPS):
        inside_now = estimates.get(t, inside_now)
        if not inside_now:
            outside.add(t)
    assert outside, "the meals outside W should push the estimate out of C∞"
    assert {t for t, (lvl, _) in by_node["controller"].items() if lvl == 2} == outside
    # CGM: transmissions counted as the bag counts them
    tx = len(list(r.messages(["/cgm/measurement"])))
    assert int(by_node["cgm"][STEPS - 1][1]["transmissions"]) == tx
    # the bridge forwarded them live too
    assert len(got.messages["/diagnostics"]) == r.topics["/diagnostics"].count


def test_layout_reads_what_the_bridge_serves(live) -> None:
    import json

    from aps_bag.bagfile import BagReader
    from aps_viz.snapshot import evaluate, layout_topics, plot_panels, split_path

    out, got = live
    layout = json.loads((ROOT / "viz/aps.foxglove-layout.json").read_text())
    assert layout_topics(layout) <= set(got.channels)  # every panel's topic is advertised
    panels = plot_panels(layout)
    assert {t for t, _ in panels.values()} >= {"Glucose (mg/dL)"}
    first = {}
    for m, d in BagReader(out / "bag").decoded():
        first.setdefault(m.topic, d)
    for _, paths in panels.values():
        for _, p in paths:
            topic, fields = split_path(p)
            vals = evaluate(first[topic], fields)  # the path fits the message definition
            assert vals and all(np.isfinite(float(v)) for v in vals), p


# ----- lifecycle ---------------------------------------------------------------------------
def test_inactive_pump_logic_refuses_schedules_and_infuses_basal() -> None:
    from aps_offline.system import load_system
    from aps_pump.buffer import PumpLogic, ScheduleData

    system = load_system(PAPER)
    logic = PumpLogic(system.U, system.m)
    sched = ScheduleData(0, 0, system.m, (1.0, 2.0, 3.0), 3, 1, "self-triggered", b"")
    logic.suspend()
    assert logic.offer(sched) == "pump not active: schedule refused"
    d = logic.deliver(0)
    assert d.fallback and np.all(d.u == 0)
    logic.resume()
    assert logic.offer(ScheduleData(1, 1, system.m, (1.0, 2.0), 3, 2, "self-triggered",
                                    b"")) is None
    assert not logic.deliver(1).fallback
    logic.suspend()  # deactivated with a plan in the buffer: the plan is not delivered
    d = logic.deliver(2)
    assert d.fallback and np.all(d.u == 0)


def test_pump_node_accepts_schedules_only_when_active() -> None:
    import os

    import rclpy
    from aps_bringup.processes import DomainLease
    from aps_common.topics import SCHEDULE
    from aps_msgs.msg import InsulinSchedule

    lease = DomainLease()
    os.environ.update(ROS_DOMAIN_ID=str(lease.domain_id),
                      ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    rclpy.init(args=["--ros-args", "-p", f"system_file:={PAPER}"])
    try:
        from aps_pump.pump_node import PumpNode

        node = PumpNode()
        events: list[str] = []
        node.event = lambda step, kind, reason, topic="": events.append(reason)

        def subscribed(n) -> bool:
            return any(sub.topic_name == SCHEDULE for sub in n.subscriptions)

        def offer(seq: int) -> None:
            node._on_schedule(InsulinSchedule(step=0, start_step=0, input_dim=1,
                                              inputs=[1.0, 1.0], next_transmission_step=2,
                                              sequence=seq, policy="self-triggered"))
        refused = "schedule rejected: pump not active: schedule refused"
        assert node.lifecycle_state == "unconfigured"
        assert not subscribed(node)  # unconfigured: no schedule can arrive
        node.trigger_configure()
        assert node.lifecycle_state == "inactive" and subscribed(node)
        offer(2)
        assert events == [refused] and node.logic.buffer == {}
        node.trigger_activate()
        assert node.active
        offer(3)
        assert len(events) == 1 and sorted(node.logic.buffer) == [0, 1]
        node.trigger_deactivate()
        assert node.lifecycle_state == "inactive" and node.logic.buffer == {}
        offer(4)
        assert events == [refused] * 2
        node.trigger_cleanup()
        assert node.lifecycle_state == "unconfigured" and not subscribed(node)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        lease.release()


def test_harness_drives_transitions_in_order(live) -> None:
    import json

    out, _ = live
    log = json.loads((out / "summary.json").read_text())["lifecycle"]
    assert [(e["node"], e["transition"]) for e in log] == [
        ("pump", "configure"), ("controller", "configure"), ("pump", "activate"),
        ("controller", "activate"), ("controller", "deactivate"), ("pump", "deactivate"),
        ("controller", "cleanup"), ("pump", "cleanup")]
    assert all(e["success"] for e in log)
    for node in ("pump", "controller"):
        lines = [ln.split("lifecycle: ")[1] for ln in
                 (out / f"{node}.log").read_text().splitlines() if "lifecycle: " in ln]
        assert lines == ["configure -> inactive", "activate -> active",
                         "deactivate -> inactive", "cleanup -> unconfigured"], node


def test_bag_serve_bad_input_is_one_line_exit_2(live, tmp_path) -> None:
    import socket

    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    bag = live[0] / "bag"
    cases = [[str(tmp_path / "nope")], [str(bag), "--port", "70000"],
             [str(bag), "--speed", "0"], [str(bag), "--port", str(busy.getsockname()[1])]]
    for args in cases:
        p = subprocess.run([sys.executable, "-m", "aps_bag.cli", "serve", *args], check=False,
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, (args, p.stderr)
        assert p.stderr.startswith("aps-bag: error: ") and p.stderr.count("\n") == 1, p.stderr
    busy.close()


def test_controller_node_plans_only_when_active() -> None:
    """Deactivated mid-run, the controller sends no schedule and no request (the pump then
    runs out of plan and infuses basal); active again, it plans."""
    import os

    import rclpy
    from aps_bringup.processes import DomainLease
    from aps_msgs.msg import CgmMeasurement, CgmSample

    lease = DomainLease()
    os.environ.update(ROS_DOMAIN_ID=str(lease.domain_id),
                      ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    rclpy.init(args=["--ros-args", "-p", f"system_file:={PAPER}", "-p", "mode:=realtime"])
    try:
        from aps_common.topics import SCHEDULE, TRANSMISSION_REQUEST
        from aps_controller.controller_node import ControllerNode

        node = ControllerNode()
        events: list[str] = []
        node.event = lambda step, kind, reason, topic="": events.append(reason)

        def measure(step: int, seq: int) -> None:
            node._on_measurement(CgmMeasurement(
                step=step, sequence=seq,
                samples=[CgmSample(step=k, glucose_mg_dl=110.0) for k in range(step + 1)]))

        node.trigger_configure()
        node.trigger_activate()
        measure(0, 0)
        assert node.counts[SCHEDULE] == 1 and node.counts[TRANSMISSION_REQUEST] == 1
        node.trigger_deactivate()
        measure(1, 1)
        assert node.counts[SCHEDULE] == 1 and node.counts[TRANSMISSION_REQUEST] == 1
        assert events == ["controller not active: no schedule planned"]
        node.trigger_activate()
        measure(2, 2)
        assert node.counts[SCHEDULE] == 2
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        lease.release()


def test_bridge_reports_a_client_that_subscribes_after_discovery(tmp_path) -> None:
    """`--viz-wait-clients`: the harness starts the run when the bridge's ready report counts
    the clients. A client subscribing is no DDS event, so the bridge must report it on its
    own: here nothing matches after the client subscribes, and the report must still come
    (it did not: the run waited for its 600 s connect timeout, the client for 180 s)."""
    import os
    import threading

    import rclpy
    from aps_bringup.processes import DomainLease
    from aps_common.graph_node import READY_STEP
    from aps_common.topics import DATA_QOS, sync_topic
    from aps_msgs.msg import StepSync
    from aps_viz.bridge_node import CLIENTS_KEY, BridgeNode
    from rclpy.experimental import EventsExecutor

    lease = DomainLease()
    os.environ.update(ROS_DOMAIN_ID=str(lease.domain_id),
                      ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    port_file = tmp_path / "bridge.port"
    rclpy.init(args=["--ros-args", "-p", "port:=0", "-p", f"port_file:={port_file}",
                     "-p", "wait_for_clients:=1"])
    beats: list[int] = []
    lock = threading.Lock()
    executor = EventsExecutor()  # as the bridge runs (aps_common.node_main.run_node)
    stop = threading.Event()
    spinner = None

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    try:
        node = BridgeNode()
        probe = rclpy.create_node("probe")

        def on_sync(msg: StepSync) -> None:
            if msg.step == READY_STEP:
                with lock:
                    beats.append(dict(zip(msg.topics, msg.published_counts))[CLIENTS_KEY])
        probe.create_subscription(StepSync, sync_topic("bridge"), on_sync, DATA_QOS)
        executor.add_node(node)
        executor.add_node(probe)
        spinner = threading.Thread(target=spin, daemon=True)
        spinner.start()
        # Our own subscription matching the bridge's sync topic is the last DDS event.
        wait_until(lambda: bool(beats), "the bridge's report of our subscription", 30, poll_s=0.05)
        assert beats[-1] == 0

        async def client() -> None:
            c = await Client.connect(f"ws://127.0.0.1:{int(port_file.read_text())}")
            await c.wait_advertised(["/cgm/measurement"])
            await c.subscribe(["/cgm/measurement"])
            wait_until(lambda: beats[-1] == 1, "a report counting the client", 20, poll_s=0.05)
            await c.close()
        asyncio.run(client())
    finally:
        stop.set()
        if spinner is not None:
            spinner.join(timeout=10)
        executor.shutdown()
        rclpy.try_shutdown()
        lease.release()
