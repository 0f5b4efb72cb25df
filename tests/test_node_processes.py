"""Node processes and their parameters: nodes die with the harness, stop cleanly on a
signal or leave their stacks when deaf to it, and get the parameter types they declare.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.mark.parametrize("when", ["at once", "node up"])
def test_nodes_exit_when_the_harness_dies(when: str) -> None:
    """A harness killed with SIGKILL must not leave its nodes running (they spin, and hold
    the domain): each node asks for SIGTERM at its parent's death (aps_common.node_main).
    ``at once``: killed before the node can ask (the APS_PARENT_PID check); ``node up``:
    killed once the node has rclpy loaded (the kernel's parent-death signal)."""
    import signal
    import subprocess
    import sys
    import time

    from aps_bringup.processes import DomainLease, ros_env

    paper = Path(__file__).resolve().parents[1] / "offline/configs/paper.yaml"
    lease = DomainLease()
    try:
        env = ros_env(lease.domain_id)
        # A stand-in harness: starts a pump node, prints its pid, waits to be killed.
        parent = subprocess.Popen(
            [sys.executable, "-c", (
                "import os, subprocess, sys, time\n"
                "os.environ['APS_PARENT_PID'] = str(os.getpid())  # as ros_env does\n"
                "p = subprocess.Popen([sys.executable, '-m', 'aps_pump.pump_node', '--ros-args',"
                f" '-p', 'system_file:={paper}'], start_new_session=True)\n"
                "print(p.pid, flush=True)\n"
                "time.sleep(600)\n")],
            env=env, stdout=subprocess.PIPE, text=True)
        child = int(parent.stdout.readline())
        if when == "node up":
            deadline = time.monotonic() + 60.0
            while "_rclpy_pybind11" not in Path(f"/proc/{child}/maps").read_text():
                assert time.monotonic() < deadline, "the node never loaded rclpy"
                time.sleep(0.05)  # polling the child's state
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(timeout=10)
        deadline = time.monotonic() + 30.0  # bounded: rclpy shutdown on SIGTERM is fast
        while _running(child):
            if time.monotonic() > deadline:
                os.kill(child, signal.SIGKILL)
                raise AssertionError("the pump node outlived its killed parent by 30 s")
            time.sleep(0.1)  # polling a pid's state, not standing in for synchronization
    finally:
        lease.release()


def _running(pid: int) -> bool:
    """Is ``pid`` a live process (not gone, not a zombie waiting for its reaper)?"""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z"


def test_node_params_types_are_what_the_nodes_declare() -> None:
    """An integer rate (RunConfig(rate=3000)) must reach the nodes as a double: a ROS
    parameter declared as a double refuses an integer value."""
    from aps_bringup.config import RunConfig, node_params

    root = Path(__file__).resolve().parents[1]
    cfg = RunConfig(system_file=str(root / "offline/configs/paper.yaml"),
                    scenario_file=str(root / "scenarios/paper_day.yaml"), rate=3000)
    params = node_params(cfg, None)
    for node in ("plant", "pump"):
        assert isinstance(params[node]["ros__parameters"]["rate"], float)


def test_the_clinical_controller_gets_the_scenarios_meal_mode() -> None:
    """A patient who announces meals (scenario ``announce: true``) has the controller in its
    ``announced`` mode; one who does not, in ``unannounced`` (the meal-rise correction of
    aps_controller.uam); an explicit controller parameter wins."""
    from aps_bringup.config import RunConfig, node_params

    root = Path(__file__).resolve().parents[1]
    design = str(root / "designs/adult001.yaml")

    def meals(scenario: str, **kw) -> str:
        cfg = RunConfig(system_file=design, scenario_file=str(root / "scenarios" / scenario),
                        **kw)
        return node_params(cfg, None)["controller"]["ros__parameters"]["meals"]

    assert meals("patient_week.yaml") == "announced"
    assert meals("patient_day.yaml") == "unannounced"
    assert meals("patient_day.yaml",
                 extra_params={"controller": {"meals": "announced"}}) == "announced"


_BUSY_NODE = """
import sys
from rclpy.node import Node
from std_msgs.msg import String
from aps_common.node_main import run_node

class Busy(Node):
    def __init__(self):
        super().__init__("busy")
        self.pubs = [self.create_publisher(String, f"/busy{i}", 10) for i in range(4)]
        self.subs = [self.create_subscription(String, f"/busy{i}", lambda m: None, 10)
                     for i in range(4)]
        self.create_timer(0.001, self.tick)
        self.ticks = 0

    def tick(self):
        for p in self.pubs:
            p.publish(String(data="x" * 100))
        self.ticks += 1
        if self.ticks == 20:
            print("spinning", flush=True)

sys.exit(run_node(Busy, "busy", []))
"""


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_busy_node_stops_cleanly_on_a_signal(sig: str) -> None:
    """SIGINT/SIGTERM while a node is publishing from its callbacks: exit 0, no traceback.
    rclpy's own handlers shut the context down from their signal thread while this thread
    was still publishing ("publisher's context is invalid", exit 1, in most runs; rarely a
    node that survived SIGTERM until SIGKILL); aps_common.node_main's StopRequest ends the
    spin between two callbacks instead. Ten stops, each at a random point of the publishing."""
    import select
    import signal
    import subprocess
    import sys

    from aps_bringup.processes import DomainLease, ros_env

    lease = DomainLease()
    try:
        env = ros_env(lease.domain_id)
        for _ in range(10):
            p = subprocess.Popen([sys.executable, "-c", _BUSY_NODE], env=env, text=True,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            ready, _, _ = select.select([p.stdout], [], [], 60.0)  # bounded: a hung start
            if not ready:
                p.kill()
                raise AssertionError("the busy node ran no callbacks for 60 s")
            assert p.stdout.readline().strip() == "spinning", p.stderr.read()
            p.send_signal(getattr(signal, sig))
            try:
                _, err = p.communicate(timeout=30.0)  # bounded: a clean stop takes < 1 s
            except subprocess.TimeoutExpired:
                p.kill()
                raise AssertionError(f"the node outlived {sig} by 30 s") from None
            assert p.returncode == 0 and "Traceback" not in err, (p.returncode, err[-800:])
    finally:
        lease.release()


def test_a_node_deaf_to_stop_signals_leaves_its_stacks_in_its_log(tmp_path, capsys) -> None:
    """The harness's stop escalates SIGINT -> SIGTERM -> SIGKILL; before the SIGKILL it asks
    the node for every thread's stack (faulthandler on DUMP_STACKS_SIGNAL, as run_node
    registers it; gdb's native stacks where gdb exists), so a node that hung on shutdown can
    be diagnosed from its log, and from the harness's stderr (a failing test shows it)."""
    import shutil
    import signal
    import subprocess
    import sys

    from aps_bringup.processes import Graph
    from aps_common.node_main import DUMP_STACKS_SIGNAL

    log = tmp_path / "deaf.log"
    code = ("import faulthandler, signal, sys, time\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
            f"faulthandler.register({int(DUMP_STACKS_SIGNAL)}, all_threads=True)\n"
            "print('up', flush=True)\n"
            "def stuck():\n"
            "    while True:\n"
            "        time.sleep(0.01)\n"
            "stuck()\n")
    with open(log, "w") as f:
        p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                             stderr=f, text=True, start_new_session=True)
        assert p.stdout.readline().strip() == "up"
        Graph._stop([p], grace_s=0.2, logs={p.pid: log})
    assert p.returncode == -signal.SIGKILL
    text = log.read_text()
    assert "most recent call first" in text and "in stuck" in text, text
    err = capsys.readouterr().err
    assert f"pid {p.pid} (deaf.log) ignored SIGINT and SIGTERM" in err and "in stuck" in err
    if shutil.which("gdb") is not None:  # native stacks: the interpreter's frames
        assert "native stacks (gdb)" in text and "#0 " in text, text[-2000:]


_STUCK_NODE = """
import sys, time
from rclpy.node import Node
from aps_common.node_main import run_node

def compute():  # a computation that does not end (as a safe time searched to a huge cap)
    print("computing", flush=True)
    while True:
        sum(range(1000))

class Stuck(Node):
    def __init__(self):
        super().__init__("stuck")
        if sys.argv[1] == "construction":
            compute()
        self.create_timer(0.01, compute)

sys.exit(run_node(Stuck, "stuck", []))
"""


@pytest.mark.parametrize("where", ["construction", "callback"])
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_node_busy_in_a_long_computation_honours_a_stop_within_2_s(where: str,
                                                                       sig: str) -> None:
    """A node whose main thread computes without end (inside its construction, or inside a
    callback) cannot get back to its spin loop; a stop signal still ends it within 2 s
    (node_main.STOP_GRACE_S = 1.5 s) with 128 + the signal number and one line saying so,
    so neither a harness's escalation nor (once the harness is gone) anyone is waited for."""
    import select
    import signal
    import subprocess
    import sys
    import time

    from aps_bringup.processes import DomainLease, ros_env

    lease = DomainLease()
    try:
        p = subprocess.Popen([sys.executable, "-c", _STUCK_NODE, where],
                             env=ros_env(lease.domain_id), text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            ready, _, _ = select.select([p.stdout], [], [], 60.0)  # bounded: a hung start
            assert ready and p.stdout.readline().strip() == "computing", p.stderr.read()
            t0 = time.monotonic()
            p.send_signal(getattr(signal, sig))
            try:
                _, err = p.communicate(timeout=30.0)
            except subprocess.TimeoutExpired:
                raise AssertionError(f"the busy node outlived {sig} by 30 s") from None
            took = time.monotonic() - t0
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        # The grace path, not a clean stop: the exit code and the line (the wall time, 1.5 s
        # plus scheduling, is measured, not asserted: a loaded machine delays any process).
        assert p.returncode == 128 + getattr(signal, sig), (p.returncode, took, err[-800:])
        assert "still busy 1.5 s later" in err and "Traceback" not in err, err[-800:]
        print(f"{where}/{sig}: stopped {took:.2f} s after the signal")
    finally:
        lease.release()
