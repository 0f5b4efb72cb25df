"""The processes of a run: its ROS domain, its environment and its nodes (one process each,
or all composed into this one), their shutdown with stack dumps of a hung node, and their memory.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from aps_common.node_main import PARENT_PID_ENV, parent_death_preexec
from aps_common.topology import BRIDGE, RECORDER, node_module

from .config import HarnessError, RunConfig

if TYPE_CHECKING:
    from .monitor import Monitor

DOMAIN_IDS = range(1, 101)  # Fast DDS: ids up to 232 are valid; 1..100 leaves room for others
LOCK_DIR = Path(tempfile.gettempdir()) / "aps_domain_locks"


class DomainLease:
    """An exclusive ROS_DOMAIN_ID for this process, held by an flock on a lock file."""

    def __init__(self) -> None:
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        start = os.getpid() % len(DOMAIN_IDS)
        for k in range(len(DOMAIN_IDS)):
            did = DOMAIN_IDS[(start + k) % len(DOMAIN_IDS)]
            try:  # never truncated, never through a planted symlink (O_NOFOLLOW: skipped)
                fd = os.open(LOCK_DIR / f"{did}.lock",
                             os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
            except OSError:
                continue
            f = os.fdopen(fd, "r+b")
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                continue
            self.domain_id, self._file = did, f
            return
        raise HarnessError("no free ROS_DOMAIN_ID")

    def release(self) -> None:
        """Give the domain id back."""
        fcntl.flock(self._file, fcntl.LOCK_UN)
        self._file.close()


#: Fast DDS participant profile of the run's processes (faster discovery announcements; see
#: the file). A profile file the user has set (FASTRTPS_DEFAULT_PROFILES_FILE) is kept.
DISCOVERY_PROFILE = Path(__file__).with_name("fastdds_discovery.xml")


def ros_env(domain_id: int) -> dict[str, str]:
    """Environment of a run's processes: isolated discovery on this host."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env[PARENT_PID_ENV] = str(os.getpid())  # the nodes die with this process
    env.pop("ROS_LOCALHOST_ONLY", None)
    if DISCOVERY_PROFILE.is_file():
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(DISCOVERY_PROFILE))
    return env


class Graph:
    """The node processes of one run."""

    def __init__(self, cfg: RunConfig, workdir: Path, env: dict[str, str],
                 nodes: list[str]) -> None:
        self.cfg, self.workdir, self.env = cfg, workdir, env
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        self.restarts: dict[str, int] = {}
        self.down: set[str] = set()
        for name in nodes:
            self.start(name)

    def command(self, name: str) -> list[str]:
        """How a node is started (``ros2 run`` equivalent on this machine)."""
        return [sys.executable, "-m", node_module(name), "--ros-args", "-r", f"__node:={name}",
                "--params-file", str(self.workdir / "params.yaml")]

    def start(self, name: str) -> None:
        """Start (or restart) a node process; its output goes to ``<workdir>/<name>.log``."""
        log = self.workdir / f"{name}.log"
        cmd = self.command(name)
        if name in self.procs:
            self.restarts[name] = self.restarts.get(name, 0) + 1
            self.down.discard(name)
            if name == RECORDER:  # a restarted recorder writes a second bag
                cmd += ["-p", f"output:={self.workdir / f'bag_{self.restarts[name]}'}"]
        # The node stays in this process's process group (no new session): whatever ends
        # the run from outside as a group (a terminal's Ctrl-C, `timeout`, kill -- -PGID)
        # reaches every node too; and it dies with this process (aps_common.node_main's
        # die_with_parent) if this one is killed alone, from its fork on (before its imports).
        # The preexec function only calls prctl and getppid (no lock, no import, no
        # allocation outside the GIL the child holds alone), what makes preexec_fn unsafe
        # among threads.
        from .private_files import open_private_log

        with open_private_log(log) as f:
            self.procs[name] = subprocess.Popen(cmd, env=self.env, stdout=f,
                                                stderr=subprocess.STDOUT,
                                                preexec_fn=parent_death_preexec())  # noqa: PLW1509
        self.logs[name] = log

    def kill(self, name: str) -> None:
        """SIGKILL a node (fault injection); it counts as down until :meth:`start`."""
        p = self.procs[name]
        p.kill()  # the node's pid (it shares this process's group)
        p.wait(timeout=30)
        self.down.add(name)

    def failed(self, planned: set[str] = frozenset()) -> tuple[str, int] | None:
        """The first node that has exited (other than one killed on purpose), if any;
        ``planned``: nodes whose death by SIGKILL the fault plan foresees."""
        for name, p in self.procs.items():
            if name in self.down or (name in planned and p.poll() == -signal.SIGKILL):
                continue
            rc = p.poll()
            if rc is not None:
                return name, rc
        return None

    def log_tail(self, name: str, lines: int = 5) -> str:
        """Last lines of a node's log."""
        try:
            text = self.logs[name].read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(text[-lines:])

    def configure_error(self, name: str) -> str:
        """Why ``name`` last refused its ``configure`` (the line it logged; "" if none).
        The node writes it before it answers the transition request, so it is there."""
        from aps_common.lifecycle import CONFIGURE_FAILED

        try:
            text = self.logs[name].read_text(errors="replace").splitlines()
        except (KeyError, OSError):
            return ""
        found = [ln.split(CONFIGURE_FAILED, 1)[1].strip() for ln in text if CONFIGURE_FAILED in ln]
        return found[-1] if found else ""

    def stop(self, grace_s: float = 10.0) -> dict[str, int | None]:
        """SIGINT every node, then SIGTERM and SIGKILL those that do not exit in time.

        The recorder and the bridge are stopped last, once the others have exited, so that
        they drain.
        """
        last = (RECORDER, BRIDGE)
        for group in ([p for n, p in self.procs.items() if n not in last],
                      [p for n, p in self.procs.items() if n in last]):
            self._stop(group, grace_s, {p.pid: self.logs.get(n) for n, p in self.procs.items()})
        return {name: p.poll() for name, p in self.procs.items()}

    @staticmethod
    def _stop(procs: list[subprocess.Popen], grace_s: float,
              logs: dict[int, Path | None] | None = None) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in procs if p.poll() is None]
            if not alive:
                break
            if sig == signal.SIGKILL:
                _dump_stacks(alive, logs or {})
            for p in alive:
                p.send_signal(sig)  # the node's pid: it shares this process's group
            deadline = time.monotonic() + grace_s
            for p in alive:
                try:
                    p.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass


#: Longest wait for gdb's native stacks of one hung node [s].
GDB_TIMEOUT_S = 30.0
#: Lines of a hung node's stacks (Python's first, then gdb's) repeated on the harness's stderr.
STACK_LINES = 400


def _dump_stacks(procs: list[subprocess.Popen], logs: dict[int, Path | None],
                 wait_s: float = 1.0) -> None:
    """Ask nodes that ignored SIGINT and SIGTERM for their threads' stacks before they are
    killed: the Python stacks (faulthandler on DUMP_STACKS_SIGNAL, see aps_common.node_main,
    written to the node's log from its signal handler) and, where gdb is installed, the
    native ones (a node blocked inside rcl or DDS shows only its Python caller). Both go to
    the node's log (``logs``: pid -> log file) and are repeated on stderr, so a test's
    captured output shows where the node hung."""
    import shutil

    from aps_common.node_main import DUMP_STACKS_SIGNAL

    start = {}
    for p in procs:
        log = logs.get(p.pid)
        start[p.pid] = log.stat().st_size if log is not None and log.exists() else 0
        try:
            os.kill(p.pid, DUMP_STACKS_SIGNAL)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + wait_s  # the dump is written from the signal handler
    for p in procs:
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    gdb = shutil.which("gdb")
    for p in procs:
        log = logs.get(p.pid)
        if p.poll() is not None or log is None:
            continue
        if gdb is not None:
            try:
                out = subprocess.run([gdb, "-p", str(p.pid), "-batch", "-nx",
                                      "-iex", "set auto-load off",
                                      "-ex", "thread apply all bt 40"],
                                     capture_output=True, text=True, timeout=GDB_TIMEOUT_S,
                                     check=False).stdout
            except (OSError, subprocess.TimeoutExpired) as exc:
                out = f"gdb failed: {exc}\n"
            with open(log, "a") as f:
                f.write("\n--- native stacks (gdb) ---\n" + out)
        with open(log, errors="replace") as f:
            f.seek(start[p.pid])
            text = f.read().splitlines()
        print(f"harness: pid {p.pid} ({log.name}) ignored SIGINT and SIGTERM; its stacks "
              f"(first {STACK_LINES} lines, all in {log}):", file=sys.stderr)
        print("\n".join(text[:STACK_LINES]), file=sys.stderr, flush=True)


class ComposedGraph:
    """The nodes of one run composed into this process (:mod:`aps_bringup.container`), on
    the monitor's context and executor; the same interface as :class:`Graph`."""

    def __init__(self, nodes: list[str], monitor: Monitor, workdir: Path) -> None:
        from .container import ComposeError, build_nodes

        self.monitor = monitor
        self.procs: dict[str, subprocess.Popen] = {}  # none: nothing to sample or kill
        self.restarts: dict[str, int] = {}
        self.down: set[str] = set()
        self.nodes: dict[str, Any] = {}
        try:
            build_nodes(nodes, monitor.executor, self.nodes, monitor.context,
                        str(workdir / "params.yaml"))
        except ComposeError as exc:
            self.stop()
            raise HarnessError(str(exc)) from None

    def kill(self, name: str) -> None:
        """Not possible: a composed node is no process."""
        raise HarnessError(f"cannot kill node '{name}': it is composed into this process")

    def failed(self, planned: set[str] = frozenset()) -> tuple[str, int] | None:
        """Never: a node that fails raises in this process."""
        return None

    def log_tail(self, name: str, lines: int = 5) -> str:
        """Composed nodes log to this process's console."""
        return ""

    def configure_error(self, name: str) -> str:
        """Why ``name`` last refused its ``configure`` ("" if it did not)."""
        return getattr(self.nodes.get(name), "configure_error", None) or ""

    def stop(self, grace_s: float = 10.0) -> dict[str, int | None]:
        """Take every node off the executor and finish the recorder's bag; the nodes are
        destroyed by the monitor once its executor is shut down (:meth:`Monitor.close`)."""
        from .container import stop_nodes

        stop_nodes(self.nodes, self.monitor.executor)
        self.monitor.retired.update(self.nodes)
        return dict.fromkeys(self.nodes, 0)


class LaunchedGraph:
    """The nodes of a run started by someone else (``ros2 launch``, ``ros2 run``), seen only
    through ROS: the same interface as :class:`Graph` for :func:`aps_bringup.harness.run`.

    A node has failed when it has left the ROS graph after it was seen in it (its process
    is not ours to poll); :meth:`stop` cannot signal processes, so it finishes the
    recorder's bag through the recorder's ``~/stop`` service, and the processes stop when
    their launcher does (``ros2 launch`` shuts down once the supervisor exits).
    """

    #: How often the node names are looked up (a graph query, not a poll of any process) [s].
    LOOK_S = 0.5
    STOP_TIMEOUT_S = 60.0

    def __init__(self, monitor: Monitor, nodes: list[str]) -> None:
        self.monitor, self.nodes = monitor, list(nodes)
        self.procs: dict[str, subprocess.Popen] = {}  # none of ours: nothing to sample or kill
        self.restarts: dict[str, int] = {}
        self.down: set[str] = set()
        self.seen: set[str] = set()
        self._looked = -self.LOOK_S

    def kill(self, name: str) -> None:
        """Not possible: the process is the launcher's."""
        raise HarnessError(f"cannot kill node '{name}': its process is the launcher's")

    def configure_error(self, name: str) -> str:
        """Not known here: the node's log (the launcher's screen) has it."""
        return ""

    def failed(self, planned: set[str] = frozenset()) -> tuple[str, str] | None:
        """The first node that was in the ROS graph and has left it, if any."""
        now = time.monotonic()
        if now - self._looked < self.LOOK_S:
            return None
        self._looked = now
        present = set(self.monitor.node.get_node_names()) & set(self.nodes)
        self.seen |= present
        gone = sorted(self.seen - present - planned)
        return (gone[0], "unknown (it left the ROS graph)") if gone else None

    def log_tail(self, name: str, lines: int = 5) -> str:
        """The launcher has the node's output."""
        return "see the launcher's log"

    def stop(self, grace_s: float = 10.0) -> dict[str, int | None]:
        """Finish the recorder's bag (``/recorder/stop``); the processes stay the launcher's
        (no exit codes)."""
        if RECORDER in self.nodes:
            from std_srvs.srv import Trigger

            node = self.monitor.node
            client = node.create_client(Trigger, f"/{RECORDER}/stop")
            deadline = time.monotonic() + self.STOP_TIMEOUT_S
            try:
                while not client.service_is_ready():
                    if time.monotonic() > deadline:
                        raise HarnessError(f"no /{RECORDER}/stop service after "
                                           f"{self.STOP_TIMEOUT_S:g} s")
                    self.monitor.spin_once(0.05)
                fut = client.call_async(Trigger.Request())
                while not fut.done():
                    if time.monotonic() > deadline:
                        raise HarnessError(f"/{RECORDER}/stop did not answer in "
                                           f"{self.STOP_TIMEOUT_S:g} s")
                    self.monitor.spin_once(0.05)
                if not fut.result().success:
                    raise HarnessError(f"/{RECORDER}/stop failed: {fut.result().message}")
            finally:
                node.destroy_client(client)
        return dict.fromkeys(self.nodes)


def proc_memory_mb(pid: int | str = "self") -> dict[str, float] | None:
    """Resident set size of one process now and its peak (``VmRSS``, ``VmHWM`` from /proc,
    in MiB); None where /proc is missing."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    vals = {}
    for line in text.splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            vals[key] = int(rest.split()[0]) / 1024.0  # kB -> MiB
    if len(vals) < 2:
        return None
    return {"rss_mb": round(vals["VmRSS"], 1), "peak_mb": round(vals["VmHWM"], 1)}


class MemoryProbe:
    """RSS of every node process and of the harness, sampled at ten points of the run and
    once before the nodes stop (``memory`` in the summary)."""

    def __init__(self, steps: int) -> None:
        self.marks = sorted({max(1, round(steps * k / 10)) for k in range(1, 11)})
        self.samples: dict[str, list[tuple[int, float]]] = {}
        self.peak: dict[str, float] = {}

    def sample(self, graph: Graph, step: int) -> None:
        """Record every process's RSS at ``step`` (call as the plant advances)."""
        if not self.marks or step < self.marks[0]:
            return
        while self.marks and step >= self.marks[0]:
            self.marks.pop(0)
        self._record(graph, step)

    def _record(self, graph: Graph, step: int) -> None:
        pids: dict[str, int | str] = {"harness": "self"}
        pids.update({n: p.pid for n, p in graph.procs.items() if p.poll() is None})
        for name, pid in pids.items():
            m = proc_memory_mb(pid)
            if m is None:
                continue
            self.samples.setdefault(name, []).append((step, m["rss_mb"]))
            self.peak[name] = max(self.peak.get(name, 0.0), m["peak_mb"])

    def final(self, graph: Graph, step: int) -> dict:
        """The last sample and the summary entry: per process its peak RSS and the samples."""
        self._record(graph, step)
        return {n: {"peak_rss_mb": self.peak[n], "rss_mb_by_step": self.samples[n]}
                for n in self.samples}
