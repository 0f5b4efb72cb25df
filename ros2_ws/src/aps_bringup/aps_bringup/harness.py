"""Scripted multi-node launches from Python: the harness tests and the main job use.

:func:`run` starts every node as its own OS process (as a launch file would) or, with
``RunConfig(composed=True)``, builds them all in this process on the monitor's executor (as a
component container would, :mod:`aps_bringup.container`); either way on a
``ROS_DOMAIN_ID`` no concurrent run holds and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``;
waits until the graph is connected (every node's readiness heartbeat shows its endpoints
matched); starts the run by publishing the latched RunInfo; follows it with a monitor node in
this process; shuts every node down (SIGINT, then SIGTERM, then SIGKILL) even when one fails;
and returns the run's summary. The summary's ``connect_s`` is the wall time from the call to
the start signal, ``first_step_s`` to the plant's first closed-loop step (step 1), ``run_s``
from the start signal to the last step.

Example::

    from aps_bringup.harness import RunConfig, run
    summary = run(RunConfig(system_file="offline/configs/paper.yaml",
                            scenario_file="scenarios/paper_day.yaml",
                            policy="self-triggered", steps=288, out_dir="runs/st"))
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml
from aps_common.design_file import clinical_design_info
from aps_common.faults import FaultPlan, load_fault_plan
from aps_common.node_main import PARENT_PID_ENV
from aps_common.policy import fixed_k

from .lifecycle import DOWN, UP, LifecycleError, Supervisor
from .monitor import BRIDGE, GRAPH, RECORDER, Monitor

DOMAIN_IDS = range(1, 101)  # Fast DDS: ids up to 232 are valid; 1..100 leaves room for others
LOCK_DIR = Path(tempfile.gettempdir()) / "aps_domain_locks"


class HarnessError(RuntimeError):
    """A run could not be completed (a node failed, the graph did not connect, ...)."""


@dataclass
class RunConfig:
    """Everything that defines a run. Paths may be relative to the working directory."""

    system_file: str
    scenario_file: str
    policy: str = "self-triggered"
    steps: int = 288
    seed: int = -1
    mode: str = "lockstep"
    rate: float = 600.0
    schedule: list[int] = field(default_factory=lambda: [0])
    out_dir: str | None = None
    authenticate: bool = True
    record: bool = False
    connect_timeout_s: float = 60.0
    run_timeout_s: float | None = None  # None: derived from steps, mode and rate (run_budget)
    extra_params: dict[str, dict] = field(default_factory=dict)
    faults_file: str | None = None
    #: CGM error bound |v| <= this [mg/dL]: the plant's sensor noise and the controller's
    #: design assumption (a controller given 0 with a noisy plant is "untightened")
    sensor_error_mg_dl: float = 0.0
    #: Every node in this process on the monitor's executor (aps_bringup.container) instead
    #: of one process per node; refused with a fault plan that kills nodes.
    composed: bool = False
    #: Start the Foxglove bridge (aps_viz) with the graph, on viz_host:viz_port (0: any free
    #: port; the port is written to <out>/bridge.port); the run starts once viz_wait_clients
    #: Foxglove clients have subscribed.
    viz: bool = False
    viz_host: str = "127.0.0.1"
    viz_port: int = 8765
    viz_wait_clients: int = 0


#: Wall-time budget of one lockstep step: a step takes tens of ms here, so this is a margin of
#: about 10x for a loaded machine; a stalled run is caught sooner by the stall timeout.
LOCKSTEP_STEP_BUDGET_S = 0.5
#: Slack on top of the derived budgets (start-up of the first step, final drain).
BUDGET_SLACK_S = 120.0
#: A run whose plant has not advanced for this long (plus 3 realtime steps) has stalled.
STALL_TIMEOUT_S = 120.0


def run_budget(steps: int, mode: str, rate: float, sample_time_min: float) -> tuple[float, float]:
    """(run timeout, stall timeout) in wall seconds for a run of ``steps`` steps.

    Realtime: each step takes ``sample_time_min * 60 / rate`` s, so the run takes that times
    ``steps`` by construction; the budget allows 25 % more plus slack. Lockstep: steps are as
    fast as messages flow, budgeted at :data:`LOCKSTEP_STEP_BUDGET_S` each. The stall timeout
    bounds the wait for any single step.
    """
    if mode == "realtime":
        step_s = sample_time_min * 60.0 / rate
        return 1.25 * steps * step_s + BUDGET_SLACK_S, STALL_TIMEOUT_S + 3 * step_s
    return steps * LOCKSTEP_STEP_BUDGET_S + BUDGET_SLACK_S, STALL_TIMEOUT_S


class DomainLease:
    """An exclusive ROS_DOMAIN_ID for this process, held by an flock on a lock file."""

    def __init__(self) -> None:
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        start = os.getpid() % len(DOMAIN_IDS)
        for k in range(len(DOMAIN_IDS)):
            did = DOMAIN_IDS[(start + k) % len(DOMAIN_IDS)]
            f = open(LOCK_DIR / f"{did}.lock", "w")  # noqa: SIM115 - held for the lease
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


#: Who signs with which key, and whose keys each node verifies with (aps_common.auth).
SIGNERS = ("cgm", "controller", "pump")
PEERS = {"cgm": ("controller",), "controller": ("cgm", "pump"), "pump": ("controller",),
         "plant": ("pump",)}


def node_params(cfg: RunConfig, keys: dict[str, str] | None,
                out_dir: Path | None = None) -> dict:
    """The ROS parameter file contents for every node of the run."""
    common = {"system_file": str(Path(cfg.system_file).resolve()), "steps": cfg.steps,
              "mode": cfg.mode}

    def auth(node: str) -> dict:
        if not keys:
            return {"auth_key_file": "", "peer_key_files": ""}
        return {"auth_key_file": keys.get(node, ""),
                "peer_key_files": ",".join(f"{n}={keys[n]}" for n in PEERS[node])}
    params = {
        "plant": {**common, "peer_key_files": auth("plant")["peer_key_files"],
                  "scenario_file": str(Path(cfg.scenario_file).resolve()),
                  "seed": cfg.seed, "rate": float(cfg.rate),
                  "sensor_error_mg_dl": float(cfg.sensor_error_mg_dl)},
        "cgm": {**common, **auth("cgm"), "use_sim_time": True},
        "controller": {**common, **auth("controller"), "policy": cfg.policy, "schedule": list(cfg.schedule),
                       "sensor_error_mg_dl": float(cfg.sensor_error_mg_dl),
                       "use_sim_time": True},
        "pump": {**common, **auth("pump"), "rate": float(cfg.rate), "use_sim_time": True},
    }
    if cfg.record:
        bag = (out_dir if out_dir is not None else Path(cfg.out_dir or ".")) / "bag"
        params[RECORDER] = {"output": str(bag.resolve()), "overwrite": True,
                            "use_sim_time": True}
    if cfg.viz:
        params[BRIDGE] = {"host": cfg.viz_host, "port": cfg.viz_port,
                          "port_file": str(((out_dir or Path(cfg.out_dir or ".")) /
                                            "bridge.port").resolve()),
                          "system_file": common["system_file"],
                          "wait_for_clients": cfg.viz_wait_clients, "use_sim_time": True}
    plan = load_fault_plan(cfg.faults_file)
    if cfg.faults_file:
        faults = str(Path(cfg.faults_file).resolve())
        for p in params.values():
            p["faults_file"] = faults
        for role in injector_roles(plan):
            params[role] = {"steps": cfg.steps, "faults_file": faults, "use_sim_time": True}
        for k in plan.kills:  # nodes that may restart keep their state in a file
            if k["node"] != RECORDER:
                params[k["node"]]["state_file"] = str(
                    ((out_dir or Path(cfg.out_dir or ".")) / f"state_{k['node']}.json").resolve())
    for node, extra in cfg.extra_params.items():
        params.setdefault(node, {}).update(extra)
    plant, ctrl = params["plant"], params["controller"]
    clinical = clinical_design_info(cfg.system_file) is not None
    if clinical:
        # The clinical controller's meal mode is the patient's (the scenario's announce).
        from aps_plant.patient import load_patient_scenario

        announced = load_patient_scenario(cfg.scenario_file).announce
        ctrl.setdefault("meals", "announced" if announced else "unannounced")
    if clinical and cfg.policy == "adaptive":
        # The clinical controller's τ(z) cap (ClinicalSettings.adaptive_max).
        from aps_controller.decision import ClinicalSettings

        params["cgm"].setdefault("max_sleep_steps", ClinicalSettings().adaptive_max)
    if clinical and fixed_k(cfg.policy):
        # A timer of K steps: the CGM must accept sleeps of K (it caps them at its clinical
        # limit, 12 steps, whatever is asked).
        params["cgm"].setdefault("max_sleep_steps", fixed_k(cfg.policy))
    if cfg.policy == "adaptive" and "max_sleep_steps" not in params["cgm"]:
        # τ(x) may exceed α (for that state a longer plan is robust): the CGM must accept
        # the controller's cap on it, adaptive_max (default α + 2), not α.
        from aps_offline.design import load_design

        cap = int(ctrl.get("adaptive_max", 0)) or load_design(cfg.system_file).alpha + 2
        params["cgm"]["max_sleep_steps"] = cap
    if "estimator" in plant:  # the estimator moved to the controller (it was a plant option)
        ctrl.setdefault("estimator", plant.pop("estimator"))
    if plant.get("backend") == "simglucose" and not clinical:  # noisy CGM, model error
        ctrl.setdefault("estimator", "kalman")
        params["pump"].setdefault("infusion_limits", patient_limits(cfg, plant))
    return {node: {"ros__parameters": p} for node, p in params.items()}


def patient_limits(cfg: RunConfig, plant: dict) -> str:
    """The ``infusion_limits`` of a virtual patient's pump (model units), as its plant maps
    them (rates 0 .. max_basal_multiple x basal)."""
    from aps_offline.system import load_system
    from aps_plant.patient import MAX_BASAL_MULTIPLE, patient_infusion_limits

    lo, hi = patient_infusion_limits(
        load_system(cfg.system_file), plant.get("patient", "adolescent#001"),
        float(plant.get("max_basal_multiple", MAX_BASAL_MULTIPLE)),
        float(plant.get("gain_safety_factor", 1.0)))
    return ",".join(repr(float(v)) for v in (*lo, *hi))


def injector_roles(plan: FaultPlan) -> list[str]:
    """The fault-injection processes a plan needs (``injector``, ``rogue``)."""
    return (["injector"] if plan.malformed else []) + (["rogue"] if plan.rogue else [])


NODE_MODULES = {"plant": "aps_plant.plant_node", "cgm": "aps_cgm.cgm_node",
                "controller": "aps_controller.controller_node", "pump": "aps_pump.pump_node",
                RECORDER: "aps_bag.recorder_node", BRIDGE: "aps_viz.bridge_node",
                "injector": "aps_bringup.injector",
                "rogue": "aps_bringup.injector"}
#: What a dead node's stand-in waits for before announcing step t: (upstream, offset) pairs,
#: i.e. the upstream must have finished step t + offset (mirrors each node's own barrier).
PROXY_NEEDS = {"cgm": (("plant", 0), ("controller", -1)),
               "controller": (("cgm", 0), ("pump", -1)), "pump": (("controller", 0),)}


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
        return [sys.executable, "-m", NODE_MODULES[name], "--ros-args", "-r", f"__node:={name}",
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
        with open(log, "ab") as f:
            self.procs[name] = subprocess.Popen(cmd, env=self.env, stdout=f,
                                                stderr=subprocess.STDOUT,
                                                start_new_session=True)
        self.logs[name] = log

    def kill(self, name: str) -> None:
        """SIGKILL a node (fault injection); it counts as down until :meth:`start`."""
        p = self.procs[name]
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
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
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    pass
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

    def stop(self, grace_s: float = 10.0) -> dict[str, int | None]:
        """Take every node off the executor and finish the recorder's bag; the nodes are
        destroyed by the monitor once its executor is shut down (:meth:`Monitor.close`)."""
        from .container import stop_nodes

        stop_nodes(self.nodes, self.monitor.executor)
        self.monitor.retired.update(self.nodes)
        return dict.fromkeys(self.nodes, 0)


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


def run(cfg: RunConfig, on_step: Callable[[int, int], None] | None = None) -> dict:
    """Run the graph for ``cfg.steps`` steps and return the summary (see :class:`Monitor`).

    ``on_step(step, steps)`` is called as the plant advances (progress display). Writes
    ``summary.json``, ``trace.json``, ``params.yaml`` and node logs into ``cfg.out_dir``
    (a temporary directory if None).
    """
    wall0 = time.monotonic()
    from aps_common.params import MAX_STEPS

    if not 1 <= cfg.steps <= MAX_STEPS:
        raise HarnessError(f"steps must be in 1..{MAX_STEPS}, got {cfg.steps}")
    out = Path(cfg.out_dir) if cfg.out_dir else Path(tempfile.mkdtemp(prefix="aps_run_"))
    out.mkdir(parents=True, exist_ok=True)
    from aps_common import auth

    keys = None
    if cfg.authenticate:  # one key per sender, each file 0600
        keys = {n: str(out / f"{n}.key") for n in SIGNERS}
        for f in keys.values():
            auth.create_key_file(f)
    (out / "params.yaml").write_text(yaml.safe_dump(node_params(cfg, keys, out)))
    lease = DomainLease()
    graph: Graph | ComposedGraph | None = None
    monitor: Monitor | None = None
    try:
        env = ros_env(lease.domain_id)
        os.environ.update(ROS_DOMAIN_ID=env["ROS_DOMAIN_ID"],
                          ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        if "FASTRTPS_DEFAULT_PROFILES_FILE" in env:  # read at this process's first participant
            os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE",
                                  env["FASTRTPS_DEFAULT_PROFILES_FILE"])
        plan = load_fault_plan(cfg.faults_file)
        if cfg.composed and plan.kills:
            raise HarnessError("a composed run cannot kill nodes (the fault plan has kills): "
                               "kills need separate processes")
        nodes = [n for n in GRAPH if n in NODE_MODULES] + ([RECORDER] if cfg.record else [])
        nodes += [BRIDGE] if cfg.viz else []
        nodes += injector_roles(plan)
        if not cfg.composed:  # the processes start while this one builds its monitor
            graph = Graph(cfg, out, env, nodes)
        monitor = Monitor(cfg, plan=plan, keys=keys)
        if cfg.composed:
            graph = ComposedGraph(nodes, monitor, out)
        deadline = time.monotonic() + cfg.connect_timeout_s
        while not monitor.connected(nodes):
            _check(graph)
            if time.monotonic() > deadline:
                raise HarnessError(f"graph not connected after {cfg.connect_timeout_s:g} s: "
                                   f"{monitor.unmatched(nodes)}")
            monitor.spin_once(0.05)
        supervisor = Supervisor(monitor.node, nodes)
        supervisor.run(UP, lambda: (_check(graph), monitor.spin_once(0.05)))
        t_start = time.monotonic()
        connect_s = t_start - wall0
        monitor.start_run()
        budget, stall_s = run_budget(cfg.steps, cfg.mode, cfg.rate,
                                     monitor.design.system.sample_time_min)
        if cfg.run_timeout_s is not None:
            budget = cfg.run_timeout_s
        deadline = t_start + budget
        last, last_progress = -1, t_start
        first_step_s = None
        killer = Killer(plan, graph, monitor, out, supervisor)
        probe = MemoryProbe(cfg.steps)
        while not monitor.finished():
            killer.step()
            supervisor.poll()
            _check(graph, {k["node"] for k in killer.pending})
            now = time.monotonic()
            if now > deadline:
                raise HarnessError(f"run did not finish in {budget:g} s "
                                   f"(plant at step {monitor.plant_step})")
            if now - last_progress > stall_s:
                raise HarnessError(f"run stalled: no step for {stall_s:g} s "
                                   f"(plant at step {monitor.plant_step} of {cfg.steps})")
            if killer.dead or not supervisor.idle:
                monitor.spin_once(0.05)  # a stand-in or a lifecycle transition to drive
            else:
                monitor.spin_until_step(0.05)
            if monitor.plant_step != last:
                last, last_progress = monitor.plant_step, time.monotonic()
                if first_step_s is None and last >= 1:
                    first_step_s = last_progress - wall0
                probe.sample(graph, last)
                if on_step is not None:
                    on_step(last, cfg.steps)
        run_s = time.monotonic() - t_start
        if cfg.record:  # stop the publishers only once the recorder has it all
            _wait_for_recorder(monitor, graph)
        if cfg.viz:  # and the bridge
            _wait_for_recorder(monitor, graph, done=monitor.bridge_caught_up)
        memory = probe.final(graph, monitor.plant_step)
        supervisor.run(DOWN, lambda: monitor.spin_once(0.05))
        codes = graph.stop()
        graph = None
        if cfg.record:
            _drain(monitor)  # the nodes' last StepSyncs: exact published counts
        summary = monitor.summary()
        summary.update(wall_s=round(time.monotonic() - wall0, 3), run_s=round(run_s, 3),
                       connect_s=round(connect_s, 3),
                       first_step_s=round(first_step_s if first_step_s is not None
                                          else time.monotonic() - wall0, 3),
                       domain_id=lease.domain_id, exit_codes=codes, config=asdict(cfg),
                       node_restarts=sum(killer.restarts.values()),
                       node_restarts_by_node=dict(killer.restarts),
                       recorder_down_steps=killer.recorder_down_steps, memory=memory,
                       lifecycle=supervisor.log)
        kills = len(plan.kills) - len(killer.pending)
        if kills:
            summary["faults_injected_by_kind"]["node_kill"] = kills
            summary["faults_injected"] += kills
        if cfg.record:
            summary.update(bag_summary(out / "bag", monitor.published()))
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        (out / "trace.json").write_text(json.dumps(monitor.trace()))
        summary["out_dir"] = str(out)
        return summary
    except LifecycleError as exc:
        raise HarnessError(str(exc)) from None
    finally:
        if graph is not None:
            graph.stop(grace_s=5.0)
        if monitor is not None:
            monitor.close()
        lease.release()


class Killer:
    """Kills and restarts nodes as the fault plan says, standing in for a dead node.

    While a lockstep node is down, its downstream would wait for it forever; the stand-in
    announces the dead node's steps with its last counts (it publishes nothing), exactly as if
    the node had been there and silent. On restart the node resumes at the next step with its
    counts and its own saved state (sequence numbers); its buffers are gone.
    """

    def __init__(self, plan: FaultPlan, graph: Graph, monitor: Monitor, out: Path,
                 supervisor: Supervisor | None = None) -> None:
        self.plan, self.graph, self.monitor, self.out = plan, graph, monitor, out
        self.supervisor = supervisor
        self.pending = sorted(plan.kills, key=lambda k: k["at_step"])
        self.dead: dict[str, dict] = {}  # node -> {"until": plant step, "last": StepSync}
        self.restarts: dict[str, int] = {}
        self.recorder_down_steps = 0

    def step(self) -> None:
        """Act on the monitor's view of the run (called from the harness loop)."""
        m = self.monitor
        for k in list(self.pending):
            name, at = k["node"], k["at_step"]
            if name == RECORDER:  # not in the barrier: killed from outside when due
                if m.plant_step >= at:
                    self.graph.kill(name)
                else:
                    continue
            elif self.graph.procs[name].poll() is None or m.step_of(name) < at:
                # Lockstep nodes kill themselves (SIGKILL) right after finishing `at`, so the
                # kill lands at an exact step; wait for the death and its last StepSync.
                continue
            self.graph.down.add(name)
            self.pending.remove(k)
            self.dead[name] = {"until": at + k.get("restart_after", 0),
                               "last": m.syncs.get(name), "since": m.plant_step}
        for name, d in list(self.dead.items()):
            if name in PROXY_NEEDS and d["last"] is not None:
                self._stand_in(name, d)
            if m.plant_step >= d["until"]:
                self._restart(name, d)

    def _stand_in(self, name: str, d: dict) -> None:
        last = d["last"]
        while True:
            t = self.monitor.step_of(name) + 1
            if t > self.monitor.cfg.steps or not all(
                    self.monitor.step_of(u) >= t + off for u, off in PROXY_NEEDS[name]):
                return
            self.monitor.announce_for(name, t, list(last.topics), list(last.published_counts))

    def _restart(self, name: str, d: dict) -> None:
        del self.dead[name]
        if name == RECORDER:
            self.recorder_down_steps += self.monitor.plant_step - d["since"]
        else:
            f = self.out / f"state_{name}.json"
            state = json.loads(f.read_text()) if f.is_file() else {}
            last = d["last"]
            step = self.monitor.step_of(name)
            state.update(resume_step=step + 1,
                         counts=dict(zip(last.topics, last.published_counts)) if last else {},
                         ready_matches=self.monitor.expected_without(name, self.graph.down))
            f.write_text(json.dumps(state))
        self.graph.start(name)
        if self.supervisor is not None:  # a managed node restarts unconfigured
            self.supervisor.restarted(name)
        self.restarts[name] = self.restarts.get(name, 0) + 1


def _wait_for_recorder(monitor: Monitor, graph: Graph, timeout_s: float = 60.0,
                       done: Callable[[], bool] | None = None) -> None:
    """Spin until the recorder (or ``done``: the bridge) reports every published message
    written (bounded: a recorder that cannot keep up shows as ``bag_messages_lost`` in the
    summary)."""
    done = done or monitor.recorder_caught_up
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        _check(graph)
        monitor.spin_once(0.05)


def _drain(monitor: Monitor, quiet_s: float = 0.2, max_s: float = 5.0) -> None:
    """Take what the monitor has already been delivered, until nothing arrives for a while."""
    last, t0 = sum(monitor.received.values()), time.monotonic()
    quiet_since = t0
    while time.monotonic() - quiet_since < quiet_s and time.monotonic() - t0 < max_s:
        monitor.spin_once(0.05)
        n = sum(monitor.received.values())
        if n != last:
            last, quiet_since = n, time.monotonic()


def bag_summary(bag: Path, published: dict[str, int]) -> dict:
    """The recorded bag's per-topic counts and how many published messages it lacks
    (``published``: the nodes' counts; ``/run/info`` is published once, by the monitor).

    A run whose recorder was killed and restarted has several bags (``bag``, ``bag_1``, ...):
    a killed bag (no ``metadata.yaml``) is reindexed first, and the messages lost are those
    in none of them (a message both hold, e.g. history the restarted recorder received, is
    counted once: messages are told apart by their serialized bytes, which carry the step).
    """
    from aps_bag.bagfile import BagReader, reindex
    from aps_common.topics import RUN_INFO

    bags = [bag] + sorted((p for p in bag.parent.glob(f"{bag.name}_*") if p.is_dir()),
                          key=lambda p: int(p.name.rsplit("_", 1)[1]))
    reindexed = []
    for b in bags:
        if not (b / "metadata.yaml").is_file():
            if len(bags) == 1:
                raise HarnessError(f"the recorder did not finish its bag: no {b / 'metadata.yaml'}")
            reindex(b, repair=True)
            reindexed.append(str(b))
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: int(t["message_count"])
              for t in info["topics_with_message_count"]}
    expected = {**published, RUN_INFO: 1}
    if len(bags) == 1:
        held = counts
    else:
        distinct: dict[str, set[bytes]] = {}
        for b in bags:
            for m in BagReader(b).messages():
                distinct.setdefault(m.topic, set()).add(m.data)
        held = {t: len(v) for t, v in distinct.items()}
    lost = sum(max(0, int(n) - held.get(t, 0)) for t, n in expected.items())
    out = {"bag_dir": str(bag), "bag_counts": counts, "bag_messages_lost": lost}
    if len(bags) > 1:
        out.update(bag_dirs=[str(b) for b in bags], bags_reindexed=reindexed)
    return out


def _check(graph: Graph, planned: set[str] = frozenset()) -> None:
    bad = graph.failed(planned)
    if bad is not None:
        name, rc = bad
        raise HarnessError(f"node '{name}' exited with code {rc}: {graph.log_tail(name)}")
