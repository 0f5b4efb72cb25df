"""Scripted multi-node launches from Python: the harness tests and the main job use.

:func:`run` starts every node as its own OS process (as a launch file would) or, with
``RunConfig(composed=True)``, builds them all in this process on the monitor's executor (as a
component container would, :mod:`aps_bringup.container`); either way on a
``ROS_DOMAIN_ID`` no concurrent run holds and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``;
configures the managed nodes (:mod:`aps_bringup.lifecycle`), waits until the graph is
connected (every node's readiness heartbeat shows its endpoints matched), activates them; starts the run by publishing the latched RunInfo; follows it with a monitor node in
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

import json
import os
import signal
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from aps_common.faults import injector_roles, load_fault_plan
from aps_common.topology import BRIDGE, GRAPH, RECORDER

from .accounting import bag_summary, check, drain, wait_for_recorder
from .config import (
    HarnessError,
    RunConfig,
    key_files,
    remove_key_files,
    run_budget,
    write_run_files,
)
from .killer import Killer
from .lifecycle import ACTIVATE, CONFIGURE, DOWN, LifecycleError, Supervisor
from .monitor import Monitor
from .processes import ComposedGraph, DomainLease, Graph, LaunchedGraph, MemoryProbe, ros_env
from .rundir import RUN_UMASK, make_private_dir, write_private

__all__ = ["HarnessError", "RunConfig", "RunInterrupted", "run"]


class RunInterrupted(Exception):
    """SIGINT or SIGTERM reached the harness (:class:`aps_bringup.rundir.StopSignals`)."""


def run(cfg: RunConfig, on_step: Callable[[int, int], None] | None = None,
        launched: bool = False, stop: Any = None) -> dict:
    """Run the graph for ``cfg.steps`` steps and return the summary (see :class:`Monitor`).

    ``on_step(step, steps)`` is called as the plant advances (progress display). Writes
    ``summary.json``, ``trace.json``, ``params.yaml`` and node logs into ``cfg.out_dir``
    (a temporary directory if None).

    ``launched``: the node processes are someone else's (``ros2 launch``, ``ros2 run``;
    :mod:`aps_bringup.supervisor`): their key files and ``params.yaml`` are already in
    ``out_dir`` (a composed run still writes its own), the domain is the environment's, and
    the recorder's bag is finished through its ``~/stop`` service (:class:`LaunchedGraph`).

    ``stop``: a :class:`aps_bringup.rundir.StopSignals` (its ``signum`` set by SIGINT or
    SIGTERM): the run ends at once, every node is stopped and the summary is written with
    ``interrupted: true`` (what was seen until then).

    Everything the run creates in ``out_dir`` is owner-only (umask 077 while it runs: the
    node processes inherit it), and the key files are removed at the end unless
    ``cfg.keep_keys``.
    """
    old_umask = os.umask(RUN_UMASK)
    try:
        return _run(cfg, on_step, launched, stop)
    finally:
        os.umask(old_umask)


def _run(cfg: RunConfig, on_step: Callable[[int, int], None] | None, launched: bool,
         stop: Any) -> dict:
    wall0 = time.monotonic()
    from aps_common.params import MAX_STEPS

    if not 1 <= cfg.steps <= MAX_STEPS:
        raise HarnessError(f"steps must be in 1..{MAX_STEPS}, got {cfg.steps}")
    out = Path(cfg.out_dir) if cfg.out_dir else Path(tempfile.mkdtemp(prefix="aps_run_"))
    make_private_dir(out)

    def check_stop() -> None:
        if stop is not None and stop.signum:
            raise RunInterrupted(stop.signum)
    keys = key_files(cfg, out) if launched and not cfg.composed else write_run_files(cfg, out)
    lease = None if launched else DomainLease()
    graph: Graph | ComposedGraph | None = None
    monitor: Monitor | None = None
    interrupted = 0  # the signal that ended the run early, if one did
    t_start = first_step_s = None
    killer = supervisor = probe = None
    try:
        if lease is not None:
            env = ros_env(lease.domain_id)
            os.environ.update(ROS_DOMAIN_ID=env["ROS_DOMAIN_ID"],
                              ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
            if "FASTRTPS_DEFAULT_PROFILES_FILE" in env:  # read at the first participant
                os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE",
                                      env["FASTRTPS_DEFAULT_PROFILES_FILE"])
        plan = load_fault_plan(cfg.faults_file)
        if cfg.composed and plan.kills:
            raise HarnessError("a composed run cannot kill nodes (the fault plan has kills): "
                               "kills need separate processes")
        nodes = list(GRAPH) + ([RECORDER] if cfg.record else [])
        nodes += [BRIDGE] if cfg.viz else []
        nodes += injector_roles(plan)
        if not cfg.composed and not launched:  # they start while this builds its monitor
            graph = Graph(cfg, out, env, nodes)
        monitor = Monitor(cfg, plan=plan, keys=keys)
        if cfg.composed:
            graph = ComposedGraph(nodes, monitor, out)
        elif launched:
            graph = LaunchedGraph(monitor, nodes)
        try:
            def spin() -> None:
                check_stop()
                check(graph)
                monitor.spin_once(0.05)

            # The managed nodes make their endpoints when configured: before the graph can
            # be connected.
            supervisor = Supervisor(monitor.node, nodes, explain=graph.configure_error)
            supervisor.run(CONFIGURE, spin, timeout_s=cfg.connect_timeout_s, together=True)
            deadline = time.monotonic() + cfg.connect_timeout_s
            while not monitor.connected(nodes):
                if time.monotonic() > deadline:
                    raise HarnessError(f"graph not connected after {cfg.connect_timeout_s:g} "
                                       f"s: {monitor.unmatched(nodes)}")
                spin()
            supervisor.run(ACTIVATE, spin)
            t_start = time.monotonic()
            monitor.start_run()
            budget, stall_s = run_budget(cfg.steps, cfg.mode, cfg.rate,
                                         monitor.design.system.sample_time_min)
            if cfg.run_timeout_s is not None:
                budget = cfg.run_timeout_s
            deadline = t_start + budget
            last, last_progress = -1, t_start
            killer = Killer(plan, graph, monitor, out, supervisor)
            probe = MemoryProbe(cfg.steps)
            while not monitor.finished():
                check_stop()
                killer.step()
                supervisor.poll()
                try:
                    check(graph, {k["node"] for k in killer.pending})
                except HarnessError:  # a Ctrl-C of the terminal reaches the nodes too
                    check_stop()
                    raise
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
        except RunInterrupted as exc:
            interrupted = exc.args[0]
        t_end = time.monotonic()
        if not interrupted:
            if cfg.record:  # stop the publishers only once the recorder has it all
                wait_for_recorder(monitor, graph)
            if cfg.viz:  # and the bridge
                wait_for_recorder(monitor, graph, done=monitor.bridge_caught_up)
        memory = probe.final(graph, monitor.plant_step) if probe is not None else {}
        if supervisor is not None and not interrupted:
            supervisor.run(DOWN, lambda: monitor.spin_once(0.05))
        codes = graph.stop(grace_s=5.0 if interrupted else 10.0)
        graph = None
        if cfg.record:
            drain(monitor)  # the nodes' last StepSyncs: exact published counts
        summary = monitor.summary()
        summary.update(wall_s=round(time.monotonic() - wall0, 3),
                       run_s=round(t_end - t_start, 3) if t_start is not None else 0.0,
                       connect_s=round((t_start if t_start is not None else t_end) - wall0, 3),
                       first_step_s=round(first_step_s if first_step_s is not None
                                          else time.monotonic() - wall0, 3),
                       domain_id=(lease.domain_id if lease is not None
                                  else int(os.environ.get("ROS_DOMAIN_ID") or 0)),
                       exit_codes=codes, config=asdict(cfg),
                       node_restarts=sum(killer.restarts.values()) if killer else 0,
                       node_restarts_by_node=dict(killer.restarts) if killer else {},
                       recorder_down_steps=killer.recorder_down_steps if killer else 0,
                       memory=memory, lifecycle=supervisor.log if supervisor else [],
                       # SIGINT/SIGTERM ended the run before its last step: the figures
                       # are those of the steps seen until then
                       interrupted=bool(interrupted),
                       steps_completed=max(monitor.plant_step, 0),
                       interrupted_by=signal.Signals(interrupted).name if interrupted
                       else None)
        kills = len(plan.kills) - len(killer.pending) if killer else 0
        if kills:
            summary["faults_injected_by_kind"]["node_kill"] = kills
            summary["faults_injected"] += kills
        if cfg.record:
            try:
                summary.update(bag_summary(out / "bag", monitor.published()))
            except HarnessError:
                if not interrupted:
                    raise
                summary["bag_messages_lost"] = None  # the recorder did not finish its bag
        write_private(out / "summary.json", json.dumps(summary, indent=2))
        write_private(out / "trace.json", json.dumps(monitor.trace()))
        summary["out_dir"] = str(out)
        return summary
    except LifecycleError as exc:
        raise HarnessError(str(exc)) from None
    finally:
        if graph is not None:
            graph.stop(grace_s=5.0)
        if monitor is not None:
            monitor.close()
        if lease is not None:
            lease.release()
        if not launched and not cfg.keep_keys:  # the keys do not stay on disk after the run
            remove_key_files(keys)
