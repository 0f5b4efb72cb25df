"""Running a node: rclpy set-up, clean shutdown on SIGINT/SIGTERM, start-up errors as one line."""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from typing import Any

from .params import ParamError

EXIT_BAD_PARAMS = 2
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


#: Longest wait of a node's spin loop [s]: how soon a signal's Python handler runs.
SPIN_TIMEOUT_S = 0.1


def run_node(factory: Callable[[], Any], name: str, argv: list[str] | None = None) -> int:
    """Create the node from ``factory`` and spin it until SIGINT, SIGTERM or the parent's
    death (:func:`die_with_parent`).

    A :class:`ParamError` during construction is logged as one line and exits with 2.
    ``node.finish()`` (if defined) runs before the context is torn down.

    rclpy's C++ events executor: the wait-set executors rebuild their wait set over every
    entity of the node (services, timers, subscriptions) at each wait, about half of a
    node's CPU per lockstep step. Its ``spin()`` busy-loops without running callbacks in this
    rclpy (Jazzy), so ``spin_once`` in a loop, which also lets Python signal handlers stop
    it: with rclpy's own handlers, the KeyboardInterrupt reached this thread before rclpy's
    signal thread had shut the context down, and the two shutdowns raced (a node exited 1
    with "rcl_shutdown already called"). Here this thread alone shuts it down.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=argv if argv is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda sig, _f: stop.append(sig))
    signal.signal(signal.SIGTERM, lambda sig, _f: stop.append(sig))
    die_with_parent()  # after the handlers: the parent's death is a clean shutdown
    try:
        node = factory()
    except ParamError as exc:
        rclpy.logging.get_logger(name).fatal(f"refusing to start: {exc}")
        rclpy.try_shutdown()
        return EXIT_BAD_PARAMS
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    except ExternalShutdownException:
        pass
    finally:
        finish = getattr(node, "finish", None)
        if finish is not None:
            finish()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def run_draining_node(factory: Callable[[], Any], name: str,
                      argv: list[str] | None = None) -> int:
    """:func:`run_node` for a node that must not lose what DDS has already delivered when it
    is told to stop (the recorder, the bridge): SIGINT, SIGTERM and the parent's death only
    end the spin loop; then ``node.drain(executor)`` takes the backlog and ``node.finish()``
    closes its output, before the context is torn down."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=argv if argv is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda sig, _f: stop.append(sig))
    signal.signal(signal.SIGTERM, lambda sig, _f: stop.append(sig))
    die_with_parent()  # a killed harness: drain and close, then exit
    try:
        node = factory()
    except ParamError as exc:
        rclpy.logging.get_logger(name).fatal(f"refusing to start: {exc}")
        rclpy.try_shutdown()
        return EXIT_BAD_PARAMS
    # The events executor, as run_node (these nodes subscribe to every topic: a wait-set
    # executor's per-wait rebuild over ~20 entities was half of their CPU); it supports no
    # guard conditions: a node wakes itself from another thread with create_task.
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        node.drain(executor)
    finally:
        node.finish()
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
