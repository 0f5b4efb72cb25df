"""What defines a run and the parameters every node gets from it.

:class:`RunConfig` is the run as the user asked for it (``aps-run``'s options);
:func:`node_params` turns it into the ROS parameter file of every node; :func:`run_budget`
bounds the wall time a run may take.
"""

from __future__ import annotations

import contextlib
import functools
import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from aps_common.faults import injector_roles, load_fault_plan
from aps_common.profile import PaperProfile, run_profile
from aps_common.topology import BRIDGE, RECORDER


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
    #: Leave the run's key files in out_dir when it ends (default: removed).
    keep_keys: bool = False

    @functools.cached_property
    def profile(self) -> PaperProfile:
        """The kind of run the system file defines (:func:`aps_common.profile.run_profile`)."""
        return run_profile(self.system_file)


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


#: Who signs with which key, and whose keys each node verifies with (aps_common.auth).
#: The plant signs the meal announcements (the patient's phone, the announcer).
SIGNERS = ("cgm", "controller", "pump", "plant")
PEERS = {"cgm": ("controller", "plant"), "controller": ("cgm", "pump", "plant"),
         "pump": ("controller",), "plant": ("pump",)}


#: The run's sync key: every process of the graph and the harness sign their StepSyncs
#: (lockstep barrier, readiness, progress) with it and the harness its RunInfo
#: (aps_common.auth.SyncAuth): without it nothing can end a run early or change its summary.
SYNC_KEY = "sync"
#: Every key file of a run.
KEY_NAMES = (*SIGNERS, SYNC_KEY)


def key_files(cfg: RunConfig, out: Path) -> dict[str, str] | None:
    """Where the run's key files are: one per sender and the sync key, in ``out`` (None
    without authentication)."""
    return {n: str(out / f"{n}.key") for n in KEY_NAMES} if cfg.authenticate else None


def write_run_files(cfg: RunConfig, out: Path) -> dict[str, str] | None:
    """What the nodes of a run read at start: a fresh key per sender (each file 0600) and
    ``out/params.yaml`` (:func:`node_params`). Returns the key files."""
    from .private_files import write_private

    keys = key_files(cfg, out)
    create_key_files(keys)
    write_private(out / "params.yaml", yaml.safe_dump(node_params(cfg, keys, out)))
    return keys


def create_key_files(keys: dict[str, str] | None) -> None:
    """A fresh key in each of ``keys``' files (0600); raises HarnessError (one line)."""
    from aps_common import auth

    for f in (keys or {}).values():
        try:  # a previous run's key (or a planted symlink: removed, not followed) goes first
            with contextlib.suppress(FileNotFoundError):
                os.unlink(f)
            auth.create_key_file(f)
        except OSError as exc:
            raise HarnessError(f"cannot create the key file {f} ({exc.strerror or exc})") \
                from None


def remove_key_files(keys: dict[str, str] | None) -> None:
    """Remove a run's key files once its nodes are down (keys do not stay on disk)."""
    for f in (keys or {}).values():
        with contextlib.suppress(OSError):
            os.unlink(f)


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
        "plant": {**common, **auth("plant"),
                  "scenario_file": str(Path(cfg.scenario_file).resolve()),
                  "seed": cfg.seed, "rate": float(cfg.rate),
                  "sensor_error_mg_dl": float(cfg.sensor_error_mg_dl)},
        "cgm": {**common, **auth("cgm"), "use_sim_time": True},
        "controller": {**common, **auth("controller"), "policy": cfg.policy, "schedule": list(cfg.schedule),
                       "sensor_error_mg_dl": float(cfg.sensor_error_mg_dl),
                       "rate": float(cfg.rate), "use_sim_time": True},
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
    for p in params.values():  # every process of the graph signs its StepSyncs
        p["sync_key_file"] = (keys or {}).get(SYNC_KEY, "")
    for node, extra in cfg.extra_params.items():
        params.setdefault(node, {}).update(extra)
    cfg.profile.tune_params(params, cfg.policy, cfg.scenario_file)
    return {node: {"ros__parameters": p} for node, p in params.items()}

