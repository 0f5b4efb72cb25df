"""Running a node: rclpy set-up, clean shutdown on SIGINT/SIGTERM, start-up errors as one line."""

from __future__ import annotations

import faulthandler
import signal
import sys
import traceback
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


def parent_death_preexec() -> Callable[[], None] | None:
    """A ``preexec_fn`` for :class:`subprocess.Popen` that asks the kernel, in the child
    between fork and exec, for SIGTERM when the parent (the thread that starts it) dies: the
    setting survives exec, so a node whose harness is killed while the node still imports
    (seconds on a loaded machine, before :func:`die_with_parent` runs) is not left importing
    and starting as an orphan. A parent that died before the call ends the child at once.
    None where prctl does not exist. The libc function is looked up here, in the parent: the
    child only calls it (no import, no lock between fork and exec)."""
    import ctypes
    import os

    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    parent, sig = os.getpid(), int(signal.SIGTERM)

    def preexec() -> None:
        prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0)
        if os.getppid() != parent:
            os._exit(128 + sig)

    return preexec


def enable_stack_dumps() -> None:
    """Write every thread's Python stack to stderr (the node's log) on
    :data:`DUMP_STACKS_SIGNAL`: a process deaf to SIGINT and SIGTERM is a bug, and the
    harness asks for this dump before it escalates to SIGKILL. faulthandler writes from the
    C signal handler, so the dump comes even while the main thread is blocked in C."""
    faulthandler.register(DUMP_STACKS_SIGNAL, all_threads=True)


#: How long after SIGINT/SIGTERM a node may still be inside a callback (or its construction)
#: before it leaves without waiting for it [s]: a node busy in a long computation (a design
#: whose safe time is searched up to a huge cap, a solver that does not converge) would
#: otherwise honour the signal only when the computation ends, and a harness that is gone
#: (its SIGKILL never comes) would leave it spinning.
STOP_GRACE_S = 1.5


class StopRequest:
    """SIGINT and SIGTERM as a flag that wakes the executor (no polling, no rclpy handler),
    with a deadline on the node's answer.

    A Python signal handler runs only between bytecodes of the main thread, never while it
    waits inside the executor. So the handler only records the signal; the C-level part of
    Python's signal module also writes the signal number to a pipe (``set_wakeup_fd``), and a
    small thread blocked on that pipe hands the executor an empty task (``create_task`` is
    thread-safe and wakes any rclpy executor, the events executor too), which ends the wait.
    The same thread then gives the main thread :data:`STOP_GRACE_S` to get out of its spin
    loop (:meth:`leaving`); a main thread still inside a callback or still building the node
    then is a computation nobody waits for: the process exits at once with 128 + the signal
    number, as if the signal had killed it (nothing of it was persisted half-way: outputs are
    written only after :meth:`leaving`). Install before the node exists (a signal during
    start-up is kept and bounded too), :meth:`attach` the executor once it exists,
    :meth:`detach` before it is shut down.
    """

    def __init__(self, grace_s: float = STOP_GRACE_S) -> None:
        import os
        import threading

        self.signals: list[int] = []
        # The thread must not wake an executor the main thread is shutting down (a busy
        # node sees the flag and tears down before the thread wakes).
        self._lock = threading.Lock()
        self._executor: Any = None
        self._left = threading.Event()
        self._grace_s = grace_s
        self._r, w = os.pipe()
        os.set_blocking(w, False)
        signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda s, _f: self.signals.append(s))
        threading.Thread(target=self._watch, name="stop-request", daemon=True).start()

    def _watch(self) -> None:
        import os

        signum = os.read(self._r, 1)[0]  # blocks, GIL released, until the first signal
        with self._lock:
            if self._executor is not None:
                self._executor.create_task(lambda: None)
        if not self._left.wait(self._grace_s):
            print(f"[node_main] {signal.strsignal(signum)}: still busy {self._grace_s:g} s later (inside a "
                  "callback or the node's construction); exiting without waiting for it",
                  file=sys.stderr, flush=True)
            # Where it was busy: the log says what a node that will not stop was doing.
            faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
            os._exit(128 + signum)

    def attach(self, executor: Any) -> None:
        """Wake ``executor`` when a signal arrives."""
        with self._lock:
            self._executor = executor

    def leaving(self) -> None:
        """The main thread is out of its spin loop: what follows (drain, finish) is the
        node's orderly exit, which the grace deadline does not cut."""
        self._left.set()

    def detach(self) -> None:
        """No more wake-ups: the executor is about to be shut down."""
        with self._lock:
            self._executor = None

    def __bool__(self) -> bool:
        return bool(self.signals)


def leave(code: int) -> None:
    """End a node process once its outputs are persisted: flush Python's streams and
    ``os._exit(code)``, without tearing down rclpy (executor, node, context).

    Why not ``destroy_node`` and ``rclpy.shutdown``: the last node of a context destroys the
    DDS participant, and rmw_fastrtps's ``destroy_participant`` starts with Fast DDS's
    ``DomainParticipant::set_listener(nullptr)``, which waits, with an infinite timeout, for
    the discovery callbacks in flight to return. In the PyPI wheels (Fast DDS 2.14, built for
    glibc 2.28, which has no ``pthread_cond_clockwait``) that wait on a ``steady_clock``
    deadline of ``time_point::max()`` becomes an overflowed ``system_clock`` deadline: each
    ``wait_until`` returns at once and the predicate loop spins, re-taking the participant's
    ``mtx_gs_``, while the receive thread whose callback is in flight needs that very mutex to
    count itself out (``MyRTPSParticipantListener::Sentry``'s destructor) and is starved
    (eProsima/Fast-DDS#6513). A callback is in flight whenever a peer's departure is being
    processed, i.e. exactly when the other nodes of the run stop at the same moment: the hang
    seen in tests/test_loss_levels.py (main thread in ``set_listener``, a ``dds.udp`` thread
    waiting on a mutex in ``onWriterDiscovery``). A node that leaves by ``_exit`` never calls
    ``set_listener``; it also sends no departure announcements, so the harness's own
    participant, destroyed once every node process has exited, is destroyed in a silent
    domain with no callback in flight. The kernel closes the sockets; the peers forget the
    participant when its lease ends. What is skipped is only rclpy's bookkeeping (and the
    last seconds of the spdlog file under ~/.ros/log; the node's stderr has every line).
    """
    import os

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


#: Longest single wait of a node's spin loop [s] (see run_node: a work-around, not a poll).
SPIN_TIMEOUT_S = 1.0


def run_node(factory: Callable[[], Any], name: str, argv: list[str] | None = None) -> int:
    """Create the node from ``factory`` and spin it until it is told to stop.

    A :class:`ParamError` during construction is logged as one line and exits with 2.
    SIGINT, SIGTERM and the parent's death (:func:`die_with_parent`) end the spin loop
    between two callbacks (:class:`StopRequest`); then ``node.drain(executor)`` (if defined:
    the recorder and the bridge take what DDS has already delivered) and ``node.finish()`` (if
    defined) run, all on this thread, and the process ends without tearing rclpy down
    (:func:`leave`: why that is what makes shutdown unable to hang). A node still inside a
    callback :data:`STOP_GRACE_S` after the signal is not waited for (:class:`StopRequest`).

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
        leave(EXIT_BAD_PARAMS)
    # rclpy's C++ events executor: the wait-set executors rebuild their wait set over every
    # entity of the node at each wait, about half of a node's CPU per lockstep step (the
    # recorder and bridge subscribe to every topic: more). Its spin(), and spin_once()
    # without a timeout, busy-loop without running callbacks in this rclpy (Jazzy), hence
    # spin_once with a timeout in a loop; the timeout is not how a stop is seen (the
    # StopRequest's task wakes the executor at once), so it can be long.
    executor = EventsExecutor()
    executor.add_node(node)
    stop.attach(executor)
    code = 0
    try:
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            if getattr(node, "retired", False):  # a lifecycle cleanup released endpoints
                executor = renew_executor(executor, node, stop)
        stop.leaving()
        drain = getattr(node, "drain", None)
        if drain is not None:
            drain(executor)
    except ExternalShutdownException:
        pass
    except Exception:  # noqa: BLE001 - a callback failed: its traceback, then exit 1
        traceback.print_exc()
        code = 1
    stop.leaving()
    stop.detach()
    finish = getattr(node, "finish", None)
    if finish is not None:
        finish()
    leave(code)  # every output is written: no rclpy teardown (see leave)
    return code


#: Events executors shut down by :func:`renew_executor`, kept: nothing of theirs is freed while
#: the process lives (a handful per process: one per lifecycle cleanup).
_OLD_EXECUTORS: list[Any] = []


def renew_executor(executor: Any, node: Any, stop: StopRequest | None = None) -> Any:
    """Destroy what ``node`` has released (:meth:`aps_common.graph_node.GraphNode.
    release_graph`) and go on with a new events executor.

    rclpy's events executor crashes (SIGSEGV) when an endpoint with DDS event handlers is
    destroyed while it holds the endpoint (ros2/rclpy#1644). Taking the node off it is not
    enough: destroyed then, the endpoints crashed it when it was spun again (it still had
    events of them), and with the executor merely left alone they were never destroyed (it
    keeps them in use). Shut down, it lets go of them: they are destroyed, and a new
    executor takes the node on (checked: 300 configure/cleanup cycles under a discovery
    storm, none crashed, every endpoint gone).

    Requests that reached the old executor while it ran its last callback (a ``get_state``
    sent right after the cleanup reply) are queued in it as handlers it never runs once shut
    down; the requests themselves stay in the service's queue, and the new executor, which
    takes one request per new arrival, would answer each later call with the one before it
    (the caller waits one call behind, forever). So the requests already queued are served
    first (:func:`serve_queued_requests`)."""
    import time

    from rclpy.experimental import EventsExecutor

    if stop is not None:
        stop.detach()
    executor.remove_node(node)
    slow = getattr(node, "release_delay_s", 0.0)
    if slow:  # fault injection: a release this slow (the old executor still holds the node)
        time.sleep(slow)
    executor.shutdown()
    _OLD_EXECUTORS.append(executor)
    node.destroy_retired()
    serve_queued_requests(node)
    fresh = EventsExecutor(context=node.context)
    fresh.add_node(node)
    if stop is not None:
        stop.attach(fresh)
    return fresh


#: Most service requests served by one :func:`serve_queued_requests` (a bound: a client that
#: floods a service cannot hold the node there).
MAX_QUEUED_REQUESTS = 64


def serve_queued_requests(node: Any, limit: int = MAX_QUEUED_REQUESTS) -> int:
    """Answer the service requests already waiting for ``node`` (on no executor), taking
    each service's queue until it is empty, as an executor's service handler does. Not a
    wait-set executor: rmw_fastrtps marks a request *read* when it reports its arrival (to
    the executor that lost it), and a wait set sees only unread ones. Returns how many
    requests were answered."""
    n = 0
    for srv in list(node.services):
        while n < limit:
            try:
                with srv.handle:
                    request, header = srv.handle.service_take_request(srv.srv_type.Request)
            except Exception:  # noqa: BLE001 - destroyed handle (shutdown): nothing to serve
                break
            if header is None:
                break
            srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
            n += 1
    return n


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
