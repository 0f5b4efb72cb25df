"""A Dask worker preload for the study tests: every study task waits at a gate the test holds.

``dask worker --preload tests/dask_gate.py`` (or ``DASK_DISTRIBUTED__WORKER__PRELOAD`` for an
embedded LocalCluster's workers) with ``APS_TEST_TASK_GATE=DIR`` in the environment: the
worker's ``aps_study.tasks.execute`` (the function the client submits, resolved by name on the
worker) first announces the task in ``DIR/waiting/<pid>-<key>`` and then takes one byte from
the FIFO ``DIR/tokens`` before it runs the real task. The test (:class:`Gate`) writes one byte
per task it lets through and closes its end to let every task through (a reader then sees
end-of-file). So which tasks have finished when the test signals a client or kills a worker is
decided by the test, not by how slow a task is on a loaded machine.
"""

from __future__ import annotations

import os
from pathlib import Path

GATE_ENV = "APS_TEST_TASK_GATE"


class Gate:
    """The test's side: the FIFO, held open for writing until :meth:`open_all`."""

    def __init__(self, root: Path) -> None:
        self.root = root
        (root / "waiting").mkdir(parents=True)
        os.mkfifo(root / "tokens")
        # O_RDWR: opening never blocks, and the FIFO has a writer before any task opens it.
        self._fd: int | None = os.open(root / "tokens", os.O_RDWR)

    def env(self) -> dict[str, str]:
        """The variables a worker (or a client starting workers) needs for this gate."""
        return {GATE_ENV: str(self.root),
                "DASK_DISTRIBUTED__WORKER__PRELOAD": repr([str(Path(__file__).resolve())])}

    def release(self, n: int) -> None:
        """Let ``n`` more tasks through."""
        os.write(self._fd, b"x" * n)

    def open_all(self) -> None:
        """Let every task through, now and later (end-of-file for every reader)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def waiting(self) -> list[tuple[int, str]]:
        """(worker pid, task key) of every task that has reached the gate so far."""
        out = []
        for f in (self.root / "waiting").iterdir():
            pid, key = f.name.split("-", 1)
            out.append((int(pid), key))
        return out


def _take_token(root: Path, key: str) -> None:
    (root / "waiting" / f"{os.getpid()}-{key}").touch()
    # Non-blocking open (it would wait for a writer; none left: the gate is open), then a
    # blocking read of one byte: a byte is one task let through; end-of-file (the test's end
    # closed, now or before), every task.
    fd = os.open(root / "tokens", os.O_RDONLY | os.O_NONBLOCK)
    try:
        os.set_blocking(fd, True)
        os.read(fd, 1)
    finally:
        os.close(fd)


def _install() -> None:
    root = os.environ.get(GATE_ENV)
    if not root:
        return
    from aps_study import tasks

    real = tasks.execute
    if getattr(real, "behind_gate", False):
        return  # Dask imports a preload file again ("reload"): one gate per task, not two

    def execute(task: dict) -> dict:
        _take_token(Path(root), task["key"])
        return real(task)

    execute.behind_gate = True
    tasks.execute = execute


_install()
