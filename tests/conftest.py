"""Set-up shared by several test files: graph runs read by more than one file.

A graph run takes tens of seconds of two cores; the same paper-model runs (a self-triggered
and a periodic day, the λ1 schedule) are read by tests/test_graph.py, tests/test_bag.py and
tests/test_bad_input.py. :func:`paper_run` makes each once per test session, also under
pytest-xdist (``make test`` runs the files on two workers): the first worker to ask runs it
while holding a lock file under the session's base temporary directory, which every worker
shares, and the others read its ``summary.json``. Every reader gets the summary as that file
holds it (the same for all), with ``out_dir``; the run's directory is shared, so a test that
changes a file of it copies it first.
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "offline/configs/paper.yaml")
DAY = str(ROOT / "scenarios/paper_day.yaml")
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
