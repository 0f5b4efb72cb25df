"""The Python side of the OpenAPS oref0 worker (``tools/oref0/worker.js``).

One long-lived ``node`` process per Python process, JSON lines over its stdin/stdout: a
request is one line, its reply the next line the worker writes (in order). The worker calls
oref0's own ``lib/profile``, ``lib/iob``, ``lib/meal`` and ``lib/determine-basal`` (npm
package ``oref0`` 0.7.1, pinned by ``tools/oref0/package-lock.json`` and installed there by the
Makefile with ``npm ci``).

Failure policy: every request carries all of oref0's inputs (the worker keeps no state), so
a worker that died (killed, crashed, closed its stdout) is restarted and the request sent
again; if the restarted worker dies on it too, or the worker answers ``ok: false``,
:class:`OrefWorkerError` is raised. A study then fails the task (the flag form stops with the
error, a study file records the task as failed): a decision is never replaced by basal.

The oref0 project directory is ``$APS_OREF0_DIR`` or ``tools/oref0`` of the repository this
package is installed from (found from this file's location).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import threading
from pathlib import Path

#: How many times one request is sent to a fresh worker after the worker died under it.
RESTARTS_PER_REQUEST = 1


class OrefWorkerError(RuntimeError):
    """The oref0 worker could not answer a request (see the module docstring)."""


def oref0_dir() -> Path:
    """The npm project directory holding ``worker.js`` and ``node_modules/oref0``."""
    env = os.environ.get("APS_OREF0_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        cand = parent / "tools" / "oref0"
        if (cand / "package.json").is_file():
            return cand
    return Path.cwd() / "tools" / "oref0"


def check_installed(root: Path | None = None) -> Path:
    """``root`` (default :func:`oref0_dir`) if it has the worker and oref0 installed, else
    OrefWorkerError naming what is missing and how to install it."""
    root = Path(root) if root is not None else oref0_dir()
    if not (root / "worker.js").is_file():
        raise OrefWorkerError(f"no oref0 worker {root / 'worker.js'} (set APS_OREF0_DIR)")
    if not (root / "node_modules" / "oref0" / "package.json").is_file():
        raise OrefWorkerError(f"oref0 is not installed in {root} (run `make pkgs`, which runs "
                              "`npm ci` there)")
    if shutil.which("node") is None:
        raise OrefWorkerError("node is not on PATH (the oref0 worker needs Node.js)")
    return root


class OrefWorker:
    """A ``node worker.js`` child process and its request/reply protocol."""

    def __init__(self, root: Path | None = None, command: list[str] | None = None,
                 stderr_path: str | None = None) -> None:
        """``command``: the worker's command line (default ``node <root>/worker.js``; tests
        pass a failing one). ``stderr_path``: where oref0's reasoning log goes (default
        discarded)."""
        if command is None:
            root = check_installed(root)
            command = ["node", str(root / "worker.js")]
        self.command = list(command)
        self.stderr_path = stderr_path
        self.proc: subprocess.Popen | None = None
        self.starts = 0
        self._next_id = 0
        self._lock = threading.Lock()

    @property
    def pid(self) -> int | None:
        """The current worker process's pid (None before the first request)."""
        return self.proc.pid if self.proc is not None else None

    def _start(self) -> None:
        # TZ=UTC: oref0 reads hours of the day (basal schedule, SMB timing) in local time;
        # the study's clock is UTC.
        env = {**os.environ, "TZ": "UTC"}
        if self.stderr_path:
            with open(self.stderr_path, "ab") as err:
                self.proc = subprocess.Popen(self.command, stdin=subprocess.PIPE,
                                             stdout=subprocess.PIPE, stderr=err, env=env,
                                             text=True, bufsize=1)
        else:
            self.proc = subprocess.Popen(self.command, stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                         env=env, text=True, bufsize=1)
        self.starts += 1

    def _exchange(self, line: str) -> str | None:
        """Send one line and read one; None if the worker is gone."""
        try:
            self.proc.stdin.write(line)
            self.proc.stdin.flush()
            reply = self.proc.stdout.readline()
        except (BrokenPipeError, OSError, ValueError):
            return None
        return reply or None

    def request(self, op: str, **payload) -> dict:
        """One request ``{"op": op, **payload}``; the worker's reply (``ok`` true)."""
        with self._lock:
            self._next_id += 1
            rid = self._next_id
            line = json.dumps({"id": rid, "op": op, **payload}, separators=(",", ":")) + "\n"
            for attempt in range(RESTARTS_PER_REQUEST + 1):
                if self.proc is None or self.proc.poll() is not None:
                    if self.proc is not None:
                        self._reap()
                    self._start()
                reply = self._exchange(line)
                if reply is not None:
                    break
                self._reap()
            else:
                raise OrefWorkerError(
                    f"the oref0 worker ({' '.join(self.command)}) died on request {op!r} "
                    f"{RESTARTS_PER_REQUEST + 1} times (exit {self._last_rc})")
            try:
                doc = json.loads(reply)
            except json.JSONDecodeError as exc:
                raise OrefWorkerError(f"the oref0 worker wrote a non-JSON line: "
                                      f"{reply[:200]!r} ({exc})") from None
            if doc.get("id") != rid:
                raise OrefWorkerError(f"the oref0 worker answered request {doc.get('id')} "
                                      f"for request {rid}")
            if not doc.get("ok"):
                raise OrefWorkerError(f"oref0 {op}: {doc.get('error')}")
            return doc

    _last_rc: int | None = None

    def _reap(self) -> None:
        p, self.proc = self.proc, None
        if p is None:
            return
        for f in (p.stdin, p.stdout):
            try:
                f.close()
            except OSError:
                pass
        if p.poll() is None:
            p.kill()
        self._last_rc = p.wait()

    def close(self) -> None:
        """Stop the worker (closing its stdin ends it)."""
        with self._lock:
            if self.proc is not None and self.proc.poll() is None:
                try:
                    self.proc.stdin.close()
                    self.proc.wait(timeout=5)
                except (OSError, subprocess.TimeoutExpired):
                    pass
            self._reap()


_SHARED: dict[int, OrefWorker] = {}


def shared_worker() -> OrefWorker:
    """This process's worker (one per process: a forked study worker gets its own)."""
    pid = os.getpid()
    w = _SHARED.get(pid)
    if w is None:
        w = _SHARED[pid] = OrefWorker()
    return w
