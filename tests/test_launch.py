"""``ros2 launch aps_bringup graph.launch.py`` and ``ros2 run`` alone give aps-run's run.

``launch`` and ``launch_ros`` are not on PyPI, so no test imports them: the launch file hands
its arguments to :func:`aps_bringup.launch_plan.prepare`, and these tests start exactly the
processes the plan lists -- each node's installed executable with the ROS arguments launch_ros
gives it (``-r __node:=<name> --params-file <file>``), then the supervisor ``aps-start`` --
as separate OS processes on a leased ROS_DOMAIN_ID, wait for the supervisor to exit (as the
launch file's OnProcessExit handler does), then SIGINT the nodes (what the launch's Shutdown
does). The run's summary and every message of its bag must equal ``aps-run``'s for the same
options and seed (HMAC tags aside: every run has fresh keys). The same for ``composed:=true``
and for the README's ``ros2 run`` path with the installed config/graph.yaml.
"""

from __future__ import annotations

import ast
import json
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from aps_bringup.launch_plan import (
    GRAPH_CONFIG,
    LAUNCH_ARGUMENTS,
    graph_config,
    launch_argv,
    node_process,
    prepare,
)
from aps_bringup.processes import DomainLease, ros_env

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
INSTALL = ROOT / "ros2_ws" / "install"
STEPS = 96
SEED = 7
TIMEOUT_S = 300
#: Summary keys that differ between any two runs (wall times, processes, where files are).
VOLATILE = {"wall_s", "run_s", "connect_s", "first_step_s", "domain_id", "exit_codes",
            "config", "memory", "lifecycle", "bag_dir", "out_dir", "loop_latency_ms"}


def _strip(summary: dict) -> dict:
    out = {k: v for k, v in summary.items() if k not in VOLATILE}
    if isinstance(out.get("bag_counts"), dict):
        # The sync topics' counts include the readiness reports (step -1), one per DDS
        # matched-status event a node takes: matches that happen before the node takes the
        # event are one event (the status is taken, not queued), so their number follows
        # discovery timing, not the run. Every step's sync is compared message by message
        # in the bag (_bag_messages).
        out["bag_counts"] = {t: n for t, n in out["bag_counts"].items()
                             if not t.startswith("/sim/sync/")}
    return out


def _without_tags(value):
    """A decoded message without its HMAC tags (each run has its own keys)."""
    if isinstance(value, dict):
        return {k: _without_tags(v) for k, v in value.items() if k != "auth_tag"}
    if isinstance(value, list):
        return [_without_tags(v) for v in value]
    return value


def _bag_messages(bag: Path) -> dict[str, list]:
    from aps_bag.bagfile import BagReader

    out: dict[str, list] = {}
    for m, msg in BagReader(bag).decoded():
        if m.topic.startswith("/sim/sync/") and msg.step < 0:
            # readiness reports: the endpoint counts as discovery happened to match them
            # (and their number: see _strip)
            continue
        value = _without_tags(_plain(msg))
        if m.topic.startswith("/sim/sync/") or m.topic == "/run/info":
            value.pop("sequence", None)  # the publisher's monotonic clock (aps_common.auth)
        if m.topic == "/diagnostics":  # the controller's decision latency is wall time
            for st in value["status"]:
                st["values"] = [kv for kv in st["values"]
                                if not kv["key"].startswith("latency_ms")]
        out.setdefault(m.topic, []).append((m.log_time, value))
    # A topic with several publishers (/diagnostics, /safety/events) holds the messages of one
    # step in the order they arrived: compare them by step, in a fixed order.
    return {t: sorted(v, key=lambda lm: (lm[0], json.dumps(lm[1], sort_keys=True)))
            for t, v in out.items()}


def _plain(msg):
    if hasattr(msg, "__slots__"):
        return {k: _plain(getattr(msg, k)) for k in msg.__slots__}
    if isinstance(msg, (list, tuple)):
        return [_plain(v) for v in msg]
    if isinstance(msg, bytes):
        return list(msg)
    return msg


def _compare(reference: dict, out: Path) -> None:
    """``out``'s summary and bag equal the reference run's."""
    s = json.loads((out / "summary.json").read_text())
    assert _strip(s) == _strip(reference["summary"])
    assert s["bag_messages_lost"] == 0
    bag = _bag_messages(out / "bag")
    assert bag.keys() == reference["bag"].keys()
    for topic, msgs in reference["bag"].items():
        assert bag[topic] == msgs, topic


def _env(lease: DomainLease) -> dict[str, str]:
    env = ros_env(lease.domain_id)
    env.pop("APS_PARENT_PID", None)  # a launcher's nodes do not know who their parent is
    return env


def _installed(package: str, name: str) -> Path:
    """The executable ``ros2 run <package> <name>`` runs (the colcon install tree's)."""
    exe = INSTALL / package / "lib" / package / name
    assert exe.is_file() and os.access(exe, os.X_OK), f"not installed: {exe}"
    return exe


def _executable(package: str, name: str) -> str:
    """What the tests run for ``ros2 run <package> <name>``: the same console-script entry
    point, from the venv (its packages are the editable sources the install tree copies)."""
    _installed(package, name)
    exe = BIN / name
    assert exe.is_file(), f"no {exe}"
    return str(exe)


def _launch(argv: list[str], env: dict[str, str], cwd: Path, nodes: list[list[str]],
            log_dir: Path) -> tuple[int, list[int | None]]:
    """Start ``nodes`` (commands), then ``aps-start argv``; when it exits, SIGINT the nodes.
    Returns the supervisor's exit code and the nodes'."""
    log_dir.mkdir(parents=True, exist_ok=True)
    procs = []
    try:
        for i, cmd in enumerate(nodes):
            with open(log_dir / f"node{i}.log", "wb") as f:
                procs.append(subprocess.Popen(cmd, env=env, cwd=cwd, stdout=f,
                                              stderr=subprocess.STDOUT))
        sup = subprocess.run([_executable("aps_bringup", "aps-start"), *argv], env=env,
                             cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S,
                             check=False)
        (log_dir / "supervisor.log").write_text(sup.stdout + sup.stderr)
        assert sup.returncode == 0, sup.stderr[-3000:]
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = []
        for p in procs:
            try:
                codes.append(p.wait(timeout=30))
            except subprocess.TimeoutExpired:
                p.kill()
                codes.append(p.wait())
    return sup.returncode, codes


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    """aps-run's run, as a user types it."""
    out = tmp_path_factory.mktemp("aps_run") / "run"
    p = subprocess.run([str(BIN / "aps-run"), "--config", "offline/configs/paper.yaml",
                        "--scenario", "scenarios/paper_day.yaml", "--policy", "self-triggered",
                        "--steps", str(STEPS), "--seed", str(SEED), "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    assert p.returncode == 0, p.stderr[-3000:]
    return {"summary": json.loads((out / "summary.json").read_text()),
            "bag": _bag_messages(out / "bag")}


def _values(out: Path, **extra: str) -> dict[str, str]:
    return {"steps": str(STEPS), "seed": str(SEED), "out": str(out), **extra}


# ----- the launch file and what it starts -----------------------------------------------------
def test_launch_file_uses_the_standard_api_and_is_installed():
    src = ROOT / "ros2_ws/src/aps_bringup/launch/graph.launch.py"
    installed = INSTALL / "aps_bringup/share/aps_bringup/launch/graph.launch.py"
    assert installed.is_file() and installed.read_text() == src.read_text()
    tree = ast.parse(src.read_text())
    imported = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                for a in n.names}
    launch_api = {(m, a) for m, a in imported if m.split(".")[0] in ("launch", "launch_ros")}
    assert launch_api == {
        ("launch", "LaunchDescription"), ("launch.actions", "DeclareLaunchArgument"),
        ("launch.actions", "EmitEvent"), ("launch.actions", "LogInfo"),
        ("launch.actions", "OpaqueFunction"), ("launch.actions", "RegisterEventHandler"),
        ("launch.event_handlers", "OnProcessExit"), ("launch.events", "Shutdown"),
        ("launch.substitutions", "LaunchConfiguration"), ("launch_ros.actions", "Node")}
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
               for n in tree.body)
    assert set(LAUNCH_ARGUMENTS) == {"config", "scenario", "policy", "steps", "seed", "mode",
                                     "rate", "out", "composed", "viz", "record"}
    cfg = INSTALL / "aps_bringup/share/aps_bringup/config/graph.yaml"
    assert cfg.is_file() and cfg.read_text() == (ROOT / GRAPH_CONFIG).read_text()


def test_plan_starts_installed_executables(tmp_path):
    plan = prepare(launch_argv(_values(tmp_path / "o", viz="true")))
    assert [n.name for n in plan.nodes] == ["plant", "cgm", "controller", "pump", "recorder",
                                            "bridge"]
    for n in plan.nodes:
        _executable(n.package, n.executable)
        assert Path(n.params_file) == (tmp_path / "o" / "params.yaml").resolve()
    params = yaml.safe_load((tmp_path / "o" / "params.yaml").read_text())
    assert set(params) == {n.name for n in plan.nodes}
    for k in ("cgm", "controller", "pump"):  # the key files, owner-only
        mode = stat.S_IMODE((tmp_path / "o" / f"{k}.key").stat().st_mode)
        assert mode == 0o600, (k, oct(mode))
    # composed: the supervisor alone (it builds the nodes); nothing written for others
    plan = prepare(launch_argv(_values(tmp_path / "c", composed="true")))
    assert plan.nodes == [] and "--composed" in plan.supervisor_args
    assert not (tmp_path / "c" / "params.yaml").exists()


@pytest.mark.parametrize("values, needle", [
    ({"steps": "0"}, "--steps"), ({"policy": "bogus"}, "policy"),
    ({"record": "maybe"}, "record"), ({"config": "nope.yaml"}, "nope.yaml"),
    ({"colour": "red"}, "colour")])
def test_bad_launch_arguments_are_one_line(tmp_path, values, needle):
    with pytest.raises(ValueError) as e:
        prepare(launch_argv({"out": str(tmp_path / "o"), **values}))
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_supervisor_without_keys_is_one_line(tmp_path):
    p = subprocess.run([_executable("aps_bringup", "aps-start"), "--out", str(tmp_path / "o")],
                       cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith("aps-start: error: no key file ") and \
        p.stderr.count("\n") == 1 and "Traceback" not in p.stderr


def test_graph_config_is_aps_runs_defaults():
    """config/graph.yaml holds node_params of aps-run's default run (regenerate:
    ``python -c 'from aps_bringup.launch_plan import write_graph_config as w; w(".")'``)."""
    assert yaml.safe_load((ROOT / GRAPH_CONFIG).read_text()) == graph_config(ROOT)
    assert node_process("pump", "x").package == "aps_pump"


# ----- the same run -------------------------------------------------------------------------
def test_launch_equals_aps_run(reference, tmp_path):
    out = tmp_path / "launch"
    plan = prepare(launch_argv(_values(out)))
    lease = DomainLease()
    try:
        rc, codes = _launch(plan.supervisor_args, _env(lease), ROOT,
                            [[_executable(n.package, n.executable), *n.ros_args()]
                             for n in plan.nodes], tmp_path / "logs")
    finally:
        lease.release()
    assert rc == 0 and codes == [0] * len(plan.nodes), codes
    _compare(reference, out)


def test_composed_launch_equals_aps_run(reference, tmp_path):
    out = tmp_path / "composed"
    plan = prepare(launch_argv(_values(out, composed="true")))
    lease = DomainLease()
    try:
        rc, _ = _launch(plan.supervisor_args, _env(lease), ROOT, [], tmp_path / "logs")
    finally:
        lease.release()
    assert rc == 0
    _compare(reference, out)


def test_ros2_run_with_installed_config_equals_aps_run(reference, tmp_path):
    """The README's path without launch: keys, every node with the installed graph.yaml
    (here with ``-p steps:=96 -p seed:=7``), then ``aps-start`` as the start signal."""
    for d in ("offline", "scenarios"):  # graph.yaml's paths are relative to the repository
        (tmp_path / d).symlink_to(ROOT / d)
    cfg = str(INSTALL / "aps_bringup/share/aps_bringup/config/graph.yaml")
    lease = DomainLease()
    env = _env(lease)
    try:
        keygen = subprocess.run([_executable("aps_bringup", "aps-start"), "--keygen"],
                                cwd=tmp_path, env=env, capture_output=True, text=True,
                                timeout=120, check=False)
        assert keygen.returncode == 0, keygen.stderr
        nodes = []
        for name in ("plant", "cgm", "controller", "pump", "recorder"):
            n = node_process(name, cfg)
            extra = ["-p", f"steps:={STEPS}"] if name != "recorder" else []
            extra += ["-p", f"seed:={SEED}"] if name == "plant" else []
            nodes.append([_executable(n.package, n.executable), "--ros-args",
                          "--params-file", cfg, *extra])
        rc, codes = _launch(["--steps", str(STEPS), "--seed", str(SEED)], env, tmp_path,
                            nodes, tmp_path / "logs")
    finally:
        lease.release()
    assert rc == 0 and codes == [0] * len(nodes), codes
    _compare(reference, tmp_path / "runs" / "latest")
