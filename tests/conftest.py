"""Set-up shared by several test files: graph runs read by more than one file.

A graph run takes tens of seconds of two cores; the same paper-model runs (a self-triggered
and a periodic day, the λ1 schedule) are read by tests/test_graph.py, tests/test_bag.py and
tests/test_bad_input.py. :func:`paper_run` makes each once per test session, also under
pytest-xdist (``make test`` runs the files on two workers): the first worker to ask runs it
while holding a lock file under the session's base temporary directory, which every worker
shares, and the others read its ``summary.json``. Every reader gets the summary as that file
holds it (the same for all), with ``out_dir``; the run's directory is shared, so a test that
changes a file of it copies it first.

It also holds what the test files share (they import it: ``from conftest import ROOT``;
pytest puts this folder on ``sys.path``): the repository's paths, the one polling helper
(:func:`wait_until`) and the search for a run's processes (:func:`run_processes`: every
process whose environment holds a marker the test set, so a process that left its group or
lost its parent is still found; :func:`assert_all_gone`).
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "offline" / "configs"
SCENARIOS = ROOT / "scenarios"
#: The paper's system file and its one-day scenario (the main job's run), as paths and as the
#: strings a RunConfig takes.
PAPER_PATH = CONFIGS / "paper.yaml"
DAY_PATH = SCENARIOS / "paper_day.yaml"
PAPER = str(PAPER_PATH)
DAY = str(DAY_PATH)
#: A patient's design file and a patient scenario (the clinical graph).
DESIGN = ROOT / "designs" / "adolescent001.yaml"
PATIENT_WEEK = SCENARIOS / "patient_week.yaml"
#: The λ1 schedule of the paper (a transmission at steps 0, 2, 4, 7, 10, then every 3).
LAMBDA1 = [0, 2, 4, 7, 10]
#: The shared runs: name -> RunConfig arguments (all on the paper's model and day, recorded).
PAPER_RUNS = {
    "self-triggered": {"policy": "self-triggered", "steps": 288},
    "periodic": {"policy": "periodic", "steps": 288},
    "lambda1": {"policy": "schedule", "steps": 60, "schedule": LAMBDA1},
}


def _shared_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory every xdist worker of this session sees (the session's base temporary
    directory; under xdist each worker's is a child of it)."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    d = base / "shared_runs"
    d.mkdir(parents=True, exist_ok=True)
    return d


@pytest.fixture(scope="session")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], dict]:
    """``paper_run(name)``: the summary of the shared run ``name`` (:data:`PAPER_RUNS`),
    made on first use in this session (any worker), with ``out_dir`` its directory."""
    from aps_bringup.harness import RunConfig, run

    shared = _shared_dir(tmp_path_factory)
    memo: dict[str, dict] = {}

    def get(name: str) -> dict:
        if name not in memo:
            out = shared / name
            failed = shared / f"{name}.failed"
            with open(shared / f"{name}.lock", "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
                done = out / "summary.json"
                if failed.is_file():  # made once: a failed run fails its readers, not reruns
                    pytest.fail(f"the shared run {name!r} failed: {failed.read_text()}")
                if not done.is_file():  # summary.json is written last by the harness
                    try:
                        run(RunConfig(system_file=PAPER, scenario_file=DAY, out_dir=str(out),
                                      record=True, connect_timeout_s=120.0,
                                      **PAPER_RUNS[name]))
                    except Exception as exc:
                        failed.write_text(f"{type(exc).__name__}: {exc}")
                        raise
                memo[name] = {**json.loads(done.read_text()), "out_dir": str(out)}
        return memo[name]

    return get


def wait_until(cond: Callable[[], Any], what: str, timeout_s: float = 60.0, *,
               step: Callable[[], None] | None = None, poll_s: float = 0.01,
               proc: subprocess.Popen | None = None) -> Any:
    """Call ``cond`` until it returns something true and return that; between calls run
    ``step`` (e.g. spin an executor, which waits for the next event itself) or sleep
    ``poll_s``. Fails (AssertionError naming ``what``) after ``timeout_s`` s, or as soon as
    ``proc`` has exited."""
    deadline = time.monotonic() + timeout_s
    while True:
        v = cond()
        if v:
            return v
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"{what}: process exited with {proc.returncode} first")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        if step is not None:
            step()
        else:
            time.sleep(poll_s)


#: The environment variable that marks every process of one run (inherited by every
#: descendant): ``{MARK: mark}`` in the environment of the process the test starts.
MARK = "APS_TEST_RUN_MARK"
#: Issue 23's bound: no process of a run is left this long after its end [s].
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


def end_run(proc: subprocess.Popen, sig: int, mark: str) -> None:
    """Send ``sig`` to ``proc`` (the process the test started for the run), let it end (30 s)
    and :func:`assert_all_gone`: every process of the run, whatever became of its parent."""
    proc.send_signal(sig)
    proc.wait(timeout=30)
    assert_all_gone(mark, time.monotonic())


def reap(proc: subprocess.Popen) -> None:
    """Kill ``proc`` if a failed test left it running, and wait for it (the ``finally`` of a
    test that started a run)."""
    if proc.poll() is None:
        proc.kill()
        proc.wait(timeout=10)
