"""No process outlives its run (issue 23, item 1).

``aps-run`` is ended from outside while its nodes run (SIGKILL, SIGTERM) or while they spin in
a long computation (a design whose safe time is searched up to ``alpha_cap: 100000``: the cgm
and controller compute it while building, so the graph never connects) and ``timeout`` ends
it; every process the run started must be gone 5 s later. The run's processes are found by a
marker in their environment (every descendant inherits it), so a node that left the run's
process group or lost its parent is still found. Separate OS processes, each run on its own
``ROS_DOMAIN_ID`` (the harness's lease).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
APS_RUN = str(Path(sys.executable).with_name("aps-run"))
PAPER = str(ROOT / "offline/configs/paper.yaml")
DAY = str(ROOT / "scenarios/paper_day.yaml")
PATIENT_DAY = str(ROOT / "scenarios/patient_day.yaml")
MARK = "APS_TEST_RUN_MARK"
#: The issue's bound: no process of the run is left this long after its end [s].
GONE_S = 5.0
NODE_MODULES = ("aps_plant.plant_node", "aps_cgm.cgm_node", "aps_controller.controller_node",
                "aps_pump.pump_node", "aps_bag.recorder_node")


def run_processes(mark: str) -> dict[int, str]:
    """pid -> command line of every live process whose environment holds ``MARK=mark``."""
    want = f"{MARK}={mark}".encode()
    found = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if want not in (d / "environ").read_bytes().split(b"\0"):
                continue
            if (d / "stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                continue  # exited, waiting for its reaper
            found[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError):
            continue  # gone meanwhile, or not ours to read
    return found


def cpu_s(pid: int) -> float:
    """User + system CPU time of ``pid`` so far [s] (0 if it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def nodes_of(procs: dict[int, str]) -> dict[str, int]:
    """module -> pid of the node processes among ``procs``."""
    return {m: pid for pid, cmd in procs.items() for m in NODE_MODULES if f"-m {m} " in cmd}


class Stderr:
    """Collects a process's stderr on a thread (tqdm's progress, error lines)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.text = ""
        self._t = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._t.start()

    def _read(self, proc: subprocess.Popen) -> None:
        for chunk in iter(lambda: proc.stderr.read1(4096), b""):
            self.text += chunk.decode(errors="replace")

    def step(self) -> int:
        """The last step tqdm showed (-1 before any)."""
        steps = re.findall(r"\| *(\d+)/\d+ \[", self.text)
        return int(steps[-1]) if steps else -1


def start(args: list[str], mark: str, prefix: list[str] = ()) -> tuple[subprocess.Popen, Stderr]:
    env = dict(os.environ, **{MARK: mark})
    p = subprocess.Popen([*prefix, APS_RUN, *args], env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, start_new_session=True)
    return p, Stderr(p)


def wait_until(cond, timeout_s: float, what: str, p: subprocess.Popen, err: Stderr) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if p.poll() is not None:
            raise AssertionError(f"aps-run ended (code {p.returncode}) before {what}: "
                                 f"{err.text[-1500:]}")
        if time.monotonic() > deadline:
            raise AssertionError(f"not {what} after {timeout_s:g} s: {err.text[-1500:]}")
        time.sleep(0.1)  # polling other processes' state, not synchronization


def assert_all_gone(mark: str, since: float) -> None:
    """Every process of the run is gone within GONE_S of ``since`` (polling); any that is
    left is SIGKILLed so it does not outlive the test either, and named."""
    while True:
        left = run_processes(mark)
        if not left:
            return
        if time.monotonic() - since > GONE_S:
            for pid in left:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            raise AssertionError(f"{len(left)} process(es) of the run left {GONE_S:g} s after "
                                 f"its end: {left}")
        time.sleep(0.05)  # polling /proc


def spinning_design(tmp_path: Path) -> str:
    """adult#001's design with its safe time searched up to 100000 steps: every node that
    loads it computes for hours before it is ready."""
    d = yaml.safe_load((ROOT / "designs/adult001.yaml").read_text())
    d["design"]["alpha_cap"] = 100000
    f = tmp_path / "adult001_spin.yaml"
    f.write_text(yaml.safe_dump(d))
    return str(f)


def wait_spinning(mark: str, p: subprocess.Popen, err: Stderr) -> dict[str, int]:
    """Wait until the cgm and the controller have each computed >= 1 s of CPU (they are
    inside the design's construction) and return the run's nodes."""
    spin = ("aps_cgm.cgm_node", "aps_controller.controller_node")

    def spinning() -> bool:
        nodes = nodes_of(run_processes(mark))
        return all(m in nodes and cpu_s(nodes[m]) >= 1.0 + startup_cpu_s for m in spin)
    wait_until(spinning, 120.0, "the cgm and controller spinning", p, err)
    return nodes_of(run_processes(mark))


#: CPU a node spends importing rclpy, numpy and its packages before it builds [s] (measured
#: about 0.8 s idle); the spinning check asks for one more second than that.
startup_cpu_s = 1.5


@pytest.mark.parametrize("sig", ["SIGKILL", "SIGTERM"])
@pytest.mark.parametrize("composed", [False, True], ids=["processes", "composed"])
def test_no_process_outlives_aps_run_ended_mid_run(tmp_path, sig, composed) -> None:
    """aps-run SIGKILLed or SIGTERMed while its day runs (realtime, 1 s a step; the nodes
    are killed at step >= 3): no process of the run is left after 5 s."""
    mark = uuid.uuid4().hex
    args = ["--config", PAPER, "--scenario", DAY, "--policy", "self-triggered", "--steps",
            "288", "--mode", "realtime", "--rate", "300", "--out", str(tmp_path / "run")]
    p, err = start(args + (["--composed"] if composed else []), mark)
    try:
        wait_until(lambda: err.step() >= 3, 180.0, "at step 3", p, err)
        if not composed:
            nodes = nodes_of(run_processes(mark))
            assert set(nodes) == set(NODE_MODULES), nodes  # the test sees every node
        p.send_signal(getattr(signal, sig))
        p.wait(timeout=30)
        assert_all_gone(mark, time.monotonic())
    finally:
        if p.poll() is None:
            p.kill()


@pytest.mark.skip(reason=(
    "the spinning design (alpha_cap: 100000) is now refused before any node starts (issue 19: "
    "alpha_cap in [1, 288]); the test needs another way to make the cgm and controller spin"))
def test_no_process_outlives_aps_run_killed_while_its_nodes_spin(tmp_path) -> None:
    """SIGKILL while the cgm and controller compute (no harness left to escalate): each gets
    its parent-death SIGTERM inside the computation and leaves within the grace period."""
    mark = uuid.uuid4().hex
    p, err = start(["--config", spinning_design(tmp_path), "--scenario", PATIENT_DAY,
                    "--steps", "12", "--out", str(tmp_path / "run")], mark)
    try:
        wait_spinning(mark, p, err)
        p.kill()
        p.wait(timeout=30)
        assert_all_gone(mark, time.monotonic())
    finally:
        if p.poll() is None:
            p.kill()


@pytest.mark.skip(reason=(
    "the spinning design (alpha_cap: 100000) is now refused before any node starts (issue 19: "
    "alpha_cap in [1, 288]); the test needs another way to make the cgm and controller spin"))
def test_no_process_outlives_timeout_of_aps_run_while_its_nodes_spin(tmp_path) -> None:
    """``timeout 600 aps-run ...`` whose nodes spin, ended by timeout's own expiry path: its
    timer's SIGALRM makes it send SIGTERM to aps-run and then to its whole process group
    (coreutils timeout, not --foreground), exit 124. The nodes, in aps-run's process group,
    get that SIGTERM inside their computation: no process of the run is left after 5 s."""
    mark = uuid.uuid4().hex
    p, err = start(["--config", spinning_design(tmp_path), "--scenario", PATIENT_DAY,
                    "--steps", "12", "--out", str(tmp_path / "run")], mark,
                   prefix=["timeout", "600"])
    try:
        wait_spinning(mark, p, err)
        os.kill(p.pid, signal.SIGALRM)  # what timeout's timer delivers when it expires
        assert p.wait(timeout=30) == 124, err.text[-1500:]
        assert_all_gone(mark, time.monotonic())
    finally:
        if p.poll() is None:
            p.kill()
