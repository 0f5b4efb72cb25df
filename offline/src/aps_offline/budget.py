"""Time and memory budgets that the expensive set computations honour.

Two mechanisms, because Qhull (scipy) cannot be interrupted from Python:

* **Cooperative checks.** :func:`limits` installs a deadline (seconds of wall time) and a
  memory budget (bytes) for the code that runs inside it; the polytope operations call
  :func:`check` between their expensive steps (between eliminations, between chunks of
  vertex tests) and :func:`reserve` before they allocate a large dense array. Both raise
  :class:`BudgetExceeded`, which the callers turn into an explicit "not converged" outcome.
* **A hard stop.** :func:`run_bounded` runs a function in a forked worker process with the
  address-space limit ``RLIMIT_AS`` raised by the memory budget only, streams its progress
  messages to the parent and kills it at the deadline. Whatever the worker was doing (one
  long Qhull call, a huge allocation), the parent returns by ``deadline + KILL_GRACE_S``.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import resource
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

#: Default memory budget for one computation: 2 GiB (bytes). Dense arrays larger than this are
#: never built (``reserve``); a worker's address space may grow by at most this much.
DEFAULT_MEMORY_BYTES = 2 * 1024**3
#: Dense temporaries are built in chunks of at most this many bytes (64 MiB).
CHUNK_BYTES = 64 * 1024**2
#: Seconds allowed after a worker's deadline for its last message before it is killed.
KILL_GRACE_S = 0.5


class BudgetExceeded(RuntimeError):
    """A time or memory budget ran out; ``kind`` is ``"time"`` or ``"memory"``."""

    def __init__(self, kind: str, message: str) -> None:
        self.kind = kind
        super().__init__(message)


@dataclass
class _Limits:
    deadline: float  # time.monotonic() value, inf for none
    time_s: float
    memory_bytes: float


_STACK: list[_Limits] = [_Limits(math.inf, math.inf, DEFAULT_MEMORY_BYTES)]


def validate_budget(value: float, what: str) -> float:
    """``value`` if it is a number > 0 (``inf`` allowed), else ``ValueError`` naming ``what``.

    NaN would silently disable every comparison with it, and a negative budget is a typo.
    """
    v = float(value)
    if math.isnan(v) or v <= 0:
        raise ValueError(f"{what} must be a positive number, got {value!r}")
    return v


@contextmanager
def limits(time_s: float = math.inf,
           memory_bytes: float = DEFAULT_MEMORY_BYTES) -> Iterator[None]:
    """Run the body with a deadline ``time_s`` seconds from now and a memory budget.

    Nested budgets only tighten: the inner deadline is the earlier of the two.
    """
    time_s = validate_budget(time_s, "time budget")
    memory_bytes = validate_budget(memory_bytes, "memory budget")
    outer = _STACK[-1]
    deadline = min(outer.deadline, time.monotonic() + time_s)
    _STACK.append(_Limits(deadline, time_s, min(outer.memory_bytes, memory_bytes)))
    try:
        yield
    finally:
        _STACK.pop()


def check(stage: str) -> None:
    """Raise :class:`BudgetExceeded` if the current deadline has passed."""
    lim = _STACK[-1]
    if time.monotonic() > lim.deadline:
        raise BudgetExceeded("time", f"time budget of {lim.time_s:g} s exhausted ({stage})")


def reserve(nbytes: float, what: str) -> None:
    """Raise :class:`BudgetExceeded` if a dense array of ``nbytes`` exceeds the budget."""
    lim = _STACK[-1]
    if nbytes > lim.memory_bytes:
        raise BudgetExceeded(
            "memory", f"memory budget of {lim.memory_bytes / 2**20:.0f} MiB: {what} would "
                      f"need {nbytes / 2**20:.0f} MiB")


def memory_budget() -> float:
    """The current memory budget in bytes."""
    return _STACK[-1].memory_bytes


def chunk_rows(n_rows: int, bytes_per_row: float) -> int:
    """Rows per chunk so that one chunk's temporary stays within ``CHUNK_BYTES``."""
    return max(1, min(n_rows, int(CHUNK_BYTES // max(bytes_per_row, 1.0))))


# ----- the hard stop: a worker process -----------------------------------------------------
def _address_space_bytes() -> int:
    """This process's current virtual memory size (Linux ``/proc/self/statm``)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def _worker(conn: Any, fn: Callable[..., Any], args: tuple, time_s: float,
            memory_bytes: float) -> None:
    try:
        if math.isfinite(memory_bytes):
            cap = _address_space_bytes() + int(memory_bytes)
            try:
                resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
            except (ValueError, OSError):
                pass  # no address-space limit available: the cooperative checks remain
        with limits(time_s, memory_bytes):
            result = fn(*args, progress=lambda msg: conn.send(("progress", msg)))
        conn.send(("done", result))
    except BudgetExceeded as exc:
        conn.send(("budget", (exc.kind, str(exc))))
    except MemoryError:
        msg = f"memory budget of {memory_bytes / 2**20:.0f} MiB exhausted (allocation refused)"
        conn.send(("budget", ("memory", msg)))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which re-raises
        conn.send(("error", (type(exc).__name__, str(exc), traceback.format_exc())))
    finally:
        conn.close()


@dataclass
class BoundedRun:
    """Outcome of :func:`run_bounded`.

    ``status``: ``done`` (``result`` holds the return value), ``time`` or ``memory`` (a
    budget stopped the worker; ``reason`` says which and where). ``progress`` holds every
    progress message the worker sent, in order.
    """

    status: str
    result: Any
    progress: list
    reason: str
    elapsed_s: float


def run_bounded(fn: Callable[..., Any], args: tuple, time_s: float,
                memory_bytes: float = DEFAULT_MEMORY_BYTES,
                on_progress: Callable[[Any], None] | None = None) -> BoundedRun:
    """Run ``fn(*args, progress=send)`` in a forked worker under a time and memory budget.

    The worker runs inside :func:`limits` (cooperative checks) and with ``RLIMIT_AS`` = its
    size at the fork + ``memory_bytes``; ``send(msg)`` delivers picklable progress messages
    to the parent (and to ``on_progress``). The parent waits at most ``time_s +
    KILL_GRACE_S`` seconds in total, then kills the worker. An exception in the worker other
    than a budget is re-raised in the parent as ``RuntimeError``.
    """
    time_s = validate_budget(time_s, "time budget")
    memory_bytes = validate_budget(memory_bytes, "memory budget")
    t0 = time.monotonic()
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_worker, args=(child, fn, args, time_s, memory_bytes),
                       daemon=True)
    proc.start()
    child.close()
    progress: list = []
    out = BoundedRun("time", None, progress, f"time budget of {time_s:g} s exhausted", 0.0)
    try:
        while True:
            left = t0 + time_s + KILL_GRACE_S - time.monotonic()
            if left <= 0 or not parent.poll(left):
                break  # deadline: the worker is killed below
            try:
                kind, payload = parent.recv()
            except EOFError:
                # The worker died without a word: killed by the kernel, or a crash in C code
                # (Qhull or the allocator under RLIMIT_AS).
                out = BoundedRun("memory", None, progress,
                                 f"worker process died (exit code {proc.exitcode}); most "
                                 "likely out of its memory budget", 0.0)
                break
            if kind == "progress":
                progress.append(payload)
                if on_progress is not None:
                    on_progress(payload)
            elif kind == "done":
                out = BoundedRun("done", payload, progress, "", 0.0)
                break
            elif kind == "budget":
                out = BoundedRun(payload[0], None, progress, payload[1], 0.0)
                break
            else:
                name, msg, tb = payload
                raise RuntimeError(f"worker failed: {name}: {msg}\n{tb}")
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        parent.close()
    out.elapsed_s = time.monotonic() - t0
    return out
