"""Dask worker preload for tests/test_study_dask.py: a gate in front of every study task, so a
test stops a study at an exact point instead of racing tasks that are merely slow.

The gate is the directory named by ``APS_TEST_GATE`` (the workers inherit it; a LocalCluster's
workers get this preload from ``DASK_DISTRIBUTED__WORKER__PRELOAD``). While the directory holds
a file ``closed`` whose text is K, only K task executions pass (each takes a slot file created
with O_EXCL, so no two worker processes take the same one) and every other one waits until
``closed`` is removed; without ``closed`` every task passes. The task itself is the real one
(:func:`aps_study.tasks.execute`), which the client submits by reference.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from aps_study import tasks

_execute = getattr(tasks.execute, "ungated", tasks.execute)  # imported twice: gate once
GATE_ENV = "APS_TEST_GATE"


def close_gate(gate: Path, passing: int) -> None:
    """Let ``passing`` more task executions through ``gate``, hold the others."""
    gate.mkdir(parents=True, exist_ok=True)
    tmp = gate / "closed.tmp"
    tmp.write_text(str(passing))
    tmp.replace(gate / "closed")  # atomic: a worker never reads half of it


def open_gate(gate: Path) -> None:
    """Let every held and later task through."""
    (gate / "closed").unlink(missing_ok=True)


def held(gate: Path) -> int:
    """How many task executions wait at the gate now."""
    return len(list(gate.glob("waiting-*")))


def _wait_at_gate() -> None:
    d = os.environ.get(GATE_ENV)
    if not d:
        return
    gate = Path(d)
    closed = gate / "closed"
    try:
        k = int(closed.read_text())
    except (FileNotFoundError, ValueError):
        return
    for i in range(k):
        try:
            os.close(os.open(gate / f"slot-{i}", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            return
        except FileExistsError:
            continue
    me = gate / f"waiting-{os.getpid()}-{time.monotonic_ns()}"
    me.touch()
    try:
        while closed.exists():
            time.sleep(0.02)  # waiting for the test to open the gate (a file, polled)
    finally:
        me.unlink(missing_ok=True)


def execute(task: dict) -> dict:
    """The gate, then the real task."""
    _wait_at_gate()
    return _execute(task)


execute.ungated = _execute  # type: ignore[attr-defined]
tasks.execute = execute
