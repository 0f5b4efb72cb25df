"""What ``ros2 launch aps_bringup graph.launch.py`` starts, as plain data (no launch import).

``launch/graph.launch.py`` turns its launch arguments into ``aps-start`` options
(:func:`launch_argv`), calls :func:`prepare` (which validates them as ``aps-run`` does, creates
the output directory, a key file per sender (0600) and ``params.yaml``) and starts what the
returned :class:`LaunchPlan` lists: one ``launch_ros`` Node per graph node (package,
executable, name, the parameter file) and the supervisor (``aps-start`` with the same
options), whose exit shuts the launch down. Nothing here needs ``launch`` or ``launch_ros``,
so the tests drive exactly these processes through the harness (tests/test_launch.py).

With ``composed:=true`` the plan is the supervisor alone: it builds every node in its own
process (``aps-start --composed``, a component container of the graph's rclpy nodes).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

from aps_common.topology import BRIDGE, GRAPH, RECORDER, node_module

from .config import RunConfig, write_run_files

#: The launch arguments: name -> (default, description). Defaults are aps-run's.
LAUNCH_ARGUMENTS: dict[str, tuple[str, str]] = {
    "config": ("offline/configs/paper.yaml", "system YAML file (or a design file of aps-design)"),
    "scenario": ("scenarios/paper_day.yaml", "meal scenario file"),
    "policy": ("self-triggered", "aps-run --policy (periodic, self-triggered, adaptive, ...)"),
    "steps": ("288", "steps of 5 min (288 = one day)"),
    "seed": ("-1", "meal seed (-1: the scenario's)"),
    "mode": ("lockstep", "lockstep | realtime"),
    "rate": ("600.0", "realtime speed-up: a 5-min step takes 300/rate wall seconds"),
    "out": ("runs/latest",
            "output directory: summary.json, trace.json, keys, params.yaml, bag/"),
    "composed": ("false", "every node in one process (the supervisor's)"),
    "viz": ("false", "start the Foxglove bridge (ws://127.0.0.1:8765)"),
    "record": ("true", "record the run's bag in <out>/bag (rosbag2, MCAP)"),
}
#: How long a node may take to exit after the launch's SIGINT before SIGTERM [s] (launch's
#: default is 5 s; aps-run allows 10, and a loaded machine needs them).
SIGTERM_TIMEOUT_S = 15
SUPERVISOR_PACKAGE = "aps_bringup"
SUPERVISOR_EXECUTABLE = "aps-start"


class LaunchArgumentError(ValueError):
    """A launch argument is not valid (one line, naming it)."""


@dataclass(frozen=True)
class NodeProcess:
    """One node process of the launch (what ``ros2 run <package> <executable>`` starts)."""

    name: str
    package: str
    executable: str
    params_file: str

    def ros_args(self) -> list[str]:
        """The arguments launch_ros gives the executable for ``name`` and ``parameters``."""
        return ["--ros-args", "-r", f"__node:={self.name}", "--params-file", self.params_file]


@dataclass
class LaunchPlan:
    """The processes of one launch: the graph's nodes, then the supervisor."""

    nodes: list[NodeProcess] = field(default_factory=list)
    supervisor_args: list[str] = field(default_factory=list)
    out_dir: str = ""


def truth(name: str, value: str) -> bool:
    """A boolean launch argument (``true``/``false``, as launch's own conditions read them)."""
    v = value.strip().lower()
    if v in ("true", "1", "yes", "on"):
        return True
    if v in ("false", "0", "no", "off"):
        return False
    raise LaunchArgumentError(f"launch argument {name}:={value!r} must be true or false")


def launch_argv(values: dict[str, str]) -> list[str]:
    """The ``aps-start`` options of launch argument values (missing ones: the defaults)."""
    v = {k: values.get(k, d) for k, (d, _) in LAUNCH_ARGUMENTS.items()}
    unknown = sorted(set(values) - set(LAUNCH_ARGUMENTS))
    if unknown:
        raise LaunchArgumentError(f"unknown launch argument(s): {', '.join(unknown)}")
    argv = ["--config", v["config"], "--scenario", v["scenario"], "--policy", v["policy"],
            "--steps", v["steps"], "--seed", v["seed"], "--mode", v["mode"],
            "--rate", v["rate"], "--out", v["out"]]
    if truth("composed", v["composed"]):
        argv.append("--composed")
    if truth("viz", v["viz"]):
        argv.append("--viz")
    if not truth("record", v["record"]):
        argv.append("--no-bag")
    return argv


def node_names(record: bool, viz: bool) -> list[str]:
    """The graph's nodes a launch starts (the topology's, then the recorder and bridge)."""
    return list(GRAPH) + ([RECORDER] if record else []) + ([BRIDGE] if viz else [])


def node_process(name: str, params_file: str) -> NodeProcess:
    """The ``ros2 run`` form of node ``name``: its package and its executable (named after
    the node, as every package's setup.py installs it)."""
    package = node_module(name).split(".", 1)[0]
    return NodeProcess(name=name, package=package, executable=name, params_file=params_file)


def build_parser() -> argparse.ArgumentParser:
    """``aps-start``'s options: ``aps-run``'s, and what only a supervisor does."""
    from .run import build_parser as run_parser

    p = run_parser()
    p.prog = "aps-start"
    p.description = ("The start signal of a graph whose nodes someone else started (ros2 "
                     "launch, ros2 run): configure and activate the managed nodes, publish "
                     "RunInfo, follow the run, finish the bag, write the summary.")
    p.add_argument("--keygen", action="store_true",
                   help="only write a key file per sender (cgm, controller, pump; 0600) into "
                        "--out, for nodes started with the installed config/graph.yaml")
    p.add_argument("--prepare", action="store_true",
                   help="only write the key files and params.yaml for these options into "
                        "--out and print the ros2 run command of every node")
    return p


def parse_args(argv: list[str]) -> argparse.Namespace:
    """Parse ``aps-start`` options; a bad one raises LaunchArgumentError (no exit)."""
    p = build_parser()
    p.exit_on_error = False
    try:
        args, rest = p.parse_known_args(argv)
    except argparse.ArgumentError as exc:
        raise LaunchArgumentError(str(exc)) from None
    if rest:
        raise LaunchArgumentError(f"unrecognized arguments: {' '.join(rest)}")
    return args


def prepared_config(args: argparse.Namespace) -> RunConfig:
    """The run of ``aps-start`` options, validated as ``aps-run`` validates them (raises
    ValueError with one line), its output directory created."""
    from .run import check_out_dir, run_config, validate_args

    if args.compare:
        raise LaunchArgumentError("--compare: one supervisor follows one run (use aps-run "
                                  "--compare)")
    if args.faults:
        raise LaunchArgumentError("--faults: fault injection kills and restarts processes, "
                                  "which needs aps-run (it owns them)")
    schedule = validate_args(args)
    out = Path(args.out)
    check_out_dir(out)
    return run_config(args, schedule)


def prepare(argv: list[str]) -> LaunchPlan:
    """Validate ``aps-start`` options (raises ValueError: ConfigError and friends, one line),
    write the run's key files and ``params.yaml`` into its output directory, and return what
    to start. The supervisor gets ``argv`` unchanged."""
    args = parse_args(argv)
    cfg = prepared_config(args)
    out = Path(cfg.out_dir or ".")
    if cfg.composed:  # the supervisor builds the nodes and writes their files itself
        return LaunchPlan(supervisor_args=list(argv), out_dir=str(out))
    write_run_files(cfg, out)
    params = str((out / "params.yaml").resolve())
    return LaunchPlan(nodes=[node_process(n, params) for n in node_names(cfg.record, cfg.viz)],
                      supervisor_args=list(argv), out_dir=str(out))


#: The parameter file of every node in the repository (installed as
#: share/aps_bringup/config/graph.yaml), for ``ros2 run <pkg> <node> --ros-args
#: --params-file <it>`` from the repository root.
GRAPH_CONFIG = "ros2_ws/src/aps_bringup/config/graph.yaml"
GRAPH_CONFIG_HEADER = """\
# Parameters of every node of the APS graph: the values `aps-run` uses by default (the paper's
# system, one day, self-triggered, lockstep, keys and bag in runs/latest). Paths are relative
# to the working directory: start the nodes from the repository root, e.g.
#   CFG=$(ros2 pkg prefix aps_bringup)/share/aps_bringup/config/graph.yaml
#   ros2 run aps_bringup aps-start --keygen        # runs/latest/{cgm,controller,pump,plant}.key
#   ros2 run aps_plant plant --ros-args --params-file $CFG     (likewise cgm, controller, pump,
#   ros2 run aps_bag recorder --ros-args --params-file $CFG     the recorder; the bridge: viz)
#   ros2 run aps_bringup aps-start                       # the start signal; waits for the end
# Generated by aps_bringup.launch_plan.graph_config() (tests/test_launch.py checks it).
"""


def graph_config(root: Path) -> dict:
    """The parameters of :data:`GRAPH_CONFIG`: :func:`aps_bringup.config.node_params` of
    aps-run's default run (recorder and bridge included), paths relative to ``root``."""
    import os

    from .config import key_files, node_params

    out = Path("runs/latest")
    cwd = Path.cwd()
    try:
        os.chdir(root)
        cfg = RunConfig(system_file="offline/configs/paper.yaml",
                        scenario_file="scenarios/paper_day.yaml", policy="self-triggered",
                        steps=288, out_dir=str(out), record=True, viz=True,
                        schedule=[0, 2, 4, 7, 10])
        params = node_params(cfg, key_files(cfg, out), out)
    finally:
        os.chdir(cwd)
    prefix = f"{Path(root).resolve()}{os.sep}"

    def rel(v):
        if isinstance(v, str):
            return v.replace(prefix, "")
        return v
    return {node: {"ros__parameters": {k: rel(v) for k, v in p["ros__parameters"].items()}}
            for node, p in params.items()}


def write_graph_config(root: Path) -> None:
    """Regenerate :data:`GRAPH_CONFIG` (after a change of the nodes' default parameters)."""
    import yaml

    (Path(root) / GRAPH_CONFIG).write_text(GRAPH_CONFIG_HEADER + yaml.safe_dump(graph_config(root),
                                                                 sort_keys=False))
