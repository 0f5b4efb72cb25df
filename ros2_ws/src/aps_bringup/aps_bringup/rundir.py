"""A run's output directory: private (0700, its files 0600), and one run at a time in it.

A run writes a patient's glucose (summary, trace, logs, bag) and its key files into ``--out``:
the directory is made 0700 and every file the run creates is created 0600 (the run's umask
is 077, so the nodes' logs and the recorder's bag are private too). An flock on
``OUT/.aps-run.lock`` keeps a second run from writing into the same directory while the
first one runs (it would remove the first one's keys and overwrite its results): the
second one gets :class:`OutDirBusy` (one line) before it touches anything.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
from typing import Self

from .config import HarnessError
from .private_files import open_private_log, write_private

__all__ = ["OutDirBusy", "OutDirLock", "OutDirLocks", "lock_out_dirs", "make_private_dir",
           "open_private_log", "write_private"]

LOCK_NAME = ".aps-run.lock"
#: What a run's processes create: owner-only (summary.json, traces, logs, bag, keys).
RUN_UMASK = 0o077


class OutDirBusy(HarnessError):
    """Another run holds the output directory's lock (a bad input: exit 2)."""


def make_private_dir(out: Path) -> None:
    """Create ``out`` (and missing parents) and make it 0700; raises HarnessError if it is
    not a directory of this user."""
    try:
        out.mkdir(parents=True, exist_ok=True, mode=0o700)
        st = os.stat(out, follow_symlinks=False)
    except OSError as exc:
        raise HarnessError(f"cannot create {out} ({exc.strerror or exc})") from None
    import stat

    if not stat.S_ISDIR(st.st_mode):
        raise HarnessError(f"{out} is not a directory (a symlink is not followed)")
    if st.st_uid != os.getuid():
        raise HarnessError(f"{out} is owned by uid {st.st_uid}, not this user")
    if stat.S_IMODE(st.st_mode) != 0o700:
        os.chmod(out, 0o700)


class OutDirLock:
    """An exclusive flock on ``OUT/.aps-run.lock``, held until :meth:`release` (or the
    process ends: the kernel drops it, so a killed run leaves no stale lock)."""

    def __init__(self, out: Path) -> None:
        self.path = out / LOCK_NAME
        try:  # never truncated before it is ours, never through a planted symlink
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC,
                         0o600)
        except OSError as exc:
            raise HarnessError(f"cannot open the lock file {self.path} "
                               f"({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
            os.close(fd)
            raise OutDirBusy(f"--out {out} is in use by another run"
                             + (f" (pid {holder})" if holder.isdigit() else "")
                             + ": wait for it or choose another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd: int | None = fd

    def release(self) -> None:
        """Drop the lock (the file stays: removing it would race a third run)."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, 0)
            os.close(self._fd)
            self._fd = None


class OutDirLocks:
    """The locks of a run's output directories, held until :meth:`release` or the end of a
    ``with`` block (also on an exception or a return inside it)."""

    def __init__(self, locks: list[OutDirLock]) -> None:
        self.locks = locks

    def release(self) -> None:
        """Drop every lock."""
        for lk in self.locks:
            lk.release()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def lock_out_dirs(dirs: list[Path]) -> OutDirLocks:
    """Make each of ``dirs`` private and lock it (all or none: raises HarnessError or
    :class:`OutDirBusy`, releasing what it took). Taken before the ``with`` block, so
    that a caller tells a busy ``--out`` (a bad input) from a failure of the run."""
    locks: list[OutDirLock] = []
    try:
        for d in dirs:
            make_private_dir(d)
            locks.append(OutDirLock(d))
    except HarnessError:
        for lk in locks:
            lk.release()
        raise
    return OutDirLocks(locks)
