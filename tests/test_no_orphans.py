"""No process outlives its run (issue 23, item 1).

``aps-run`` is ended from outside while its nodes run (SIGKILL, SIGTERM) or while they spin in
a computation that never ends (the fault plan's ``stall``: the cgm and the controller busy-loop
inside a step's callback) and ``timeout`` or SIGKILL ends it; every process the run started
must be gone 5 s later. The run's processes are found by a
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
from conftest import (
    MARK,
    NODE_MODULES,
    assert_all_gone,
    cpu_s,
    end_run,
    nodes_of,
    reap,
    run_processes,
)

ROOT = Path(__file__).resolve().parents[1]
APS_RUN = str(Path(sys.executable).with_name("aps-run"))
PAPER = str(ROOT / "offline/configs/paper.yaml")
DAY = str(ROOT / "scenarios/paper_day.yaml")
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


#: The nodes the spinning runs stall (aps_common.faults ``stall``), and after which step.
SPIN = ("aps_cgm.cgm_node", "aps_controller.controller_node")
STALL_STEP = 3


def stall_faults(tmp_path: Path) -> str:
    """A fault file that stalls the cgm and the controller after step 3: each spins in a
    busy loop inside its step's callback (a computation that never ends) until a signal
    ends it."""
    f = tmp_path / "stall.yaml"
    f.write_text(yaml.safe_dump({"name": "stall", "stall": [
        {"node": "cgm", "at_step": STALL_STEP}, {"node": "controller", "at_step": STALL_STEP}]}))
    return str(f)


def wait_spinning(mark: str, out: Path, p: subprocess.Popen, err: Stderr) -> dict[str, int]:
    """Wait until the cgm and the controller have both stalled (their logs say so) and each
    has computed 0.5 s of CPU since (they spin, not wait), and return the run's nodes."""
    logs = {"aps_cgm.cgm_node": out / "cgm.log", "aps_controller.controller_node":
            out / "controller.log"}

    def stalled() -> bool:
        return all(f.is_file() and "fault injection: stalled" in f.read_text(errors="replace")
                   for f in logs.values())
    wait_until(stalled, 180.0, "the cgm and controller stalled", p, err)
    nodes = nodes_of(run_processes(mark))
    assert all(m in nodes for m in SPIN), nodes
    at_stall = {m: cpu_s(nodes[m]) for m in SPIN}
    wait_until(lambda: all(cpu_s(nodes[m]) >= at_stall[m] + 0.5 for m in SPIN), 120.0,
               "the cgm and controller spinning", p, err)
    return nodes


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
        end_run(p, getattr(signal, sig), mark)
    finally:
        reap(p)


@pytest.mark.parametrize("end", ["SIGKILL", "timeout"])
def test_no_process_outlives_aps_run_while_its_nodes_spin(tmp_path, end) -> None:
    """aps-run ended while the cgm and the controller spin in a computation (a ``stall``
    fault): no process of the run is left 5 s later.

    ``SIGKILL``: aps-run is killed alone (no harness left to escalate): each node gets its
    parent-death SIGTERM inside the computation and leaves within its grace period.
    ``timeout``: ``timeout 600 aps-run ...`` ended by timeout's own expiry path: its timer's
    SIGALRM makes it send SIGTERM to aps-run and then to its whole process group (coreutils
    timeout, not --foreground), exit 124; the nodes, in aps-run's process group, get that
    SIGTERM inside their computation."""
    mark = uuid.uuid4().hex
    out = tmp_path / "run"
    p, err = start(["--config", PAPER, "--scenario", DAY, "--policy", "self-triggered",
                    "--steps", "12", "--faults", stall_faults(tmp_path), "--out", str(out)],
                   mark, prefix=["timeout", "600"] if end == "timeout" else [])
    try:
        wait_spinning(mark, out, p, err)
        if end == "SIGKILL":
            p.kill()
            p.wait(timeout=30)
        else:
            os.kill(p.pid, signal.SIGALRM)  # what timeout's timer delivers when it expires
            assert p.wait(timeout=30) == 124, err.text[-1500:]
        assert_all_gone(mark, time.monotonic())
    finally:
        reap(p)
