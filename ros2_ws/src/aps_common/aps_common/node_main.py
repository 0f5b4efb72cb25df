"""Running a node: rclpy set-up, clean shutdown on SIGINT/SIGTERM, start-up errors as one line."""

from __future__ import annotations

import faulthandler
import signal
import sys
from collections.abc import Callable
from typing import Any

from .params import ParamError

EXIT_BAD_PARAMS = 2
#: The signal on which a node writes every thread's Python stack to stderr (its log).
DUMP_STACKS_SIGNAL = signal.SIGUSR1
#: Linux prctl option: the signal this process gets when its parent dies.
PR_SET_PDEATHSIG = 1


#: Set by the harness to its pid: lets a node tell that its parent died before it asked to
#: be told (the race at start-up).
PARENT_PID_ENV = "APS_PARENT_PID"


def die_with_parent() -> None:
    """Ask the kernel for SIGTERM when the parent process (the harness, a launcher) dies, so
    a harness that is killed leaves no orphaned node spinning. A parent that died before the
    call (the harness's pid in ``APS_PARENT_PID`` is no longer the parent) is a SIGTERM now.
    No-op where prctl does not exist."""
    import ctypes
    import os

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
            return
    except (OSError, AttributeError):
        return
    want = os.environ.get(PARENT_PID_ENV, "")
    if want.isdigit() and os.getppid() != int(want):
        os.kill(os.getpid(), signal.SIGTERM)


def enable_stack_dumps() -> None:
    """Write every thread's Python stack to stderr (the node's log) on
    :data:`DUMP_STACKS_SIGNAL`: a process deaf to SIGINT and SIGTERM is a bug, and the
    harness asks for this dump before it escalates to SIGKILL. faulthandler writes from the
    C signal handler, so the dump comes even while the main thread is blocked in C."""
    faulthandler.register(DUMP_STACKS_SIGNAL, all_threads=True)


class StopRequest:
    """SIGINT and SIGTERM as a flag that wakes the executor (no polling, no rclpy handler).

    A Python signal handler runs only between bytecodes of the main thread, never while it
    waits inside the executor. So the handler only records the signal; the C-level part of
    Python's signal module also writes the signal number to a pipe (``set_wakeup_fd``), and a
    small thread blocked on that pipe hands the executor an empty task (``create_task`` is
    thread-safe and wakes any rclpy executor, the events executor too), which ends the wait.
    Install before the node exists (a signal during start-up is kept), :meth:`attach` the
    executor once it exists, :meth:`detach` before it is shut down.
    """

    def __init__(self) -> None:
        import os
        import threading

        self.signals: list[int] = []
        # The thread must not wake an executor the main thread is shutting down (a busy
        # node sees the flag and tears down before the thread wakes).
        self._lock = threading.Lock()
        self._executor: Any = None
        self._r, w = os.pipe()
        os.set_blocking(w, False)
        signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda s, _f: self.signals.append(s))

    def attach(self, executor: Any) -> None:
        """Wake ``executor`` when a signal arrives (now, if one came already)."""
        import os
        import threading

        self._executor = executor

        def wake() -> None:
            os.read(self._r, 1)  # blocks, GIL released, until the first signal
            with self._lock:
                if self._executor is not None:
                    self._executor.create_task(lambda: None)

        threading.Thread(target=wake, name="stop-request", daemon=True).start()

    def detach(self) -> None:
        """No more wake-ups: the executor is about to be shut down."""
        with self._lock:
            self._executor = None

    def __bool__(self) -> bool:
        return bool(self.signals)


#: Longest single wait of a node's spin loop [s] (see run_node: a work-around, not a poll).
SPIN_TIMEOUT_S = 1.0


def run_node(factory: Callable[[], Any], name: str, argv: list[str] | None = None) -> int:
    """Create the node from ``factory`` and spin it until it is told to stop.

    A :class:`ParamError` during construction is logged as one line and exits with 2.
    SIGINT, SIGTERM and the parent's death (:func:`die_with_parent`) end the spin loop
    between two callbacks (:class:`StopRequest`); then ``node.drain(executor)`` (if defined:
    the recorder and the bridge take what DDS has already delivered) and ``node.finish()`` (if
    defined) run, and only then is the context torn down, all on this thread.

    Why not rclpy's own handlers (``SignalHandlerOptions.ALL``): on SIGINT they raise
    KeyboardInterrupt in this thread *and* call ``rcl_shutdown`` on the context from rclpy's
    signal thread, concurrently with this thread's ``finish``/``destroy_node``; a node
    stopped that way was seen, rarely and under load, to survive SIGINT and SIGTERM until the
    harness's SIGKILL. Here a callback is never cut in half and one thread shuts down.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=argv if argv is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    enable_stack_dumps()
    die_with_parent()  # after the handlers: the parent's death is a clean shutdown
    try:
        node = factory()
    except ParamError as exc:
        rclpy.logging.get_logger(name).fatal(f"refusing to start: {exc}")
        rclpy.try_shutdown()
        return EXIT_BAD_PARAMS
    # rclpy's C++ events executor: the wait-set executors rebuild their wait set over every
    # entity of the node at each wait, about half of a node's CPU per lockstep step (the
    # recorder and bridge subscribe to every topic: more). Its spin(), and spin_once()
    # without a timeout, busy-loop without running callbacks in this rclpy (Jazzy), hence
    # spin_once with a timeout in a loop; the timeout is not how a stop is seen (the
    # StopRequest's task wakes the executor at once), so it can be long.
    executor = EventsExecutor()
    executor.add_node(node)
    stop.attach(executor)
    try:
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        drain = getattr(node, "drain", None)
        if drain is not None:
            drain(executor)
    except ExternalShutdownException:
        pass
    finally:
        stop.detach()
        finish = getattr(node, "finish", None)
        if finish is not None:
            finish()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def take_backlog(sub: Any, callback: Callable[[Any], None], limit: int) -> int:
    """Hand up to ``limit`` messages already waiting on the raw subscription ``sub`` to
    ``callback`` (serialized bytes) without going back to the executor, which hands over one
    message per wait. Returns how many were taken."""
    n = 0
    while sub is not None and n < limit:
        try:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, True)
        except Exception:  # noqa: BLE001 - destroyed handle (shutdown): stop taking
            break
        if taken is None:
            break
        callback(taken[0])
        n += 1
    return n


def drain_until_quiet(executor: Any, count: Callable[[], int], quiet_s: float = 0.3,
                      max_s: float = 3.0) -> int:
    """Spin ``executor`` until ``count()`` has not changed for ``quiet_s`` (at most ``max_s``
    wall seconds): take what DDS has already delivered before shutting down. Returns how much
    ``count()`` grew."""
    import time

    first = last = count()
    quiet_since = deadline = time.monotonic()
    deadline += max_s
    while time.monotonic() - quiet_since < quiet_s and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        n = count()
        if n != last:
            last, quiet_since = n, time.monotonic()
    return last - first
