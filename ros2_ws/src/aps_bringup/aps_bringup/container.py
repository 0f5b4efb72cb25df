"""Composed mode: every node of the graph in one process, on one executor.

ROS 2 composition (a component container) for the graph's rclpy nodes: :func:`build_nodes`
builds the nodes a run needs from the same parameter file the separate processes read, in one
rclpy context, and adds them to one executor. They exchange the same messages on the same
topics; with every endpoint in one DDS participant, discovery is immediate and Fast DDS
delivers between them inside the process (rclpy itself has no intra-process transport).
The harness composes the graph into its own process (``RunConfig(composed=True)``,
``aps-run --composed``); ``aps-container`` (``python -m aps_bringup.container``) is the
stand-alone container::

    aps-container --nodes plant,cgm,controller,pump --ros-args --params-file params.yaml

Fault injection by killing a node needs the node to be a process: composed runs refuse plans
with ``kills`` (separate processes stay the default).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from collections.abc import Iterable
from typing import Any

from aps_common.topology import INJECTOR_ROLES, NODE_CLASSES


class ComposeError(RuntimeError):
    """A node could not be built (its parameters were refused)."""


def node_class(name: str) -> type:
    """The node class of ``name`` (imported on first use)."""
    mod, _, cls = NODE_CLASSES[name].partition(":")
    return getattr(importlib.import_module(mod), cls)


def build_node(name: str, context: Any = None, params_file: str | None = None) -> Any:
    """Build node ``name``; with ``params_file``, its parameters come from that file only
    (node-local arguments, as ``--ros-args --params-file`` of its own process)."""
    from aps_common.params import ParamError

    kwargs: dict[str, Any] = {}
    if context is not None:
        kwargs["context"] = context
    if params_file is not None:
        kwargs.update(cli_args=["--ros-args", "--params-file", str(params_file)],
                      use_global_arguments=False)
    cls = node_class(name)
    try:
        return cls(name, **kwargs) if name in INJECTOR_ROLES else cls(**kwargs)
    except ParamError as exc:
        raise ComposeError(f"node '{name}' refused to start: {exc}") from None


def build_nodes(names: Iterable[str], executor: Any, nodes: dict[str, Any],
                context: Any = None, params_file: str | None = None) -> None:
    """Build every node of ``names`` into ``nodes`` and add it to ``executor``. On a refusal
    (:class:`ComposeError`) ``nodes`` holds those already built: the caller stops and
    destroys them (:func:`stop_nodes`, :func:`destroy_nodes`)."""
    for name in names:
        nodes[name] = build_node(name, context, params_file)
        executor.add_node(nodes[name])


def stop_nodes(nodes: dict[str, Any], executor: Any) -> None:
    """Take ``nodes`` off ``executor`` (none of their callbacks runs again), then finish
    the recorder's bag. The nodes still exist: destroy them once the executor is shut down
    (:func:`destroy_nodes`), since the events executor may still hold queued events of their
    entities."""
    for node in nodes.values():
        if node in executor.get_nodes():
            executor.remove_node(node)
    for node in nodes.values():
        finish = getattr(node, "finish", None)
        if finish is not None:
            finish()


def destroy_nodes(nodes: dict[str, Any], executor: Any | None = None) -> None:
    """Stop ``nodes`` (if ``executor`` is given) and destroy them."""
    if executor is not None:
        stop_nodes(nodes, executor)
    for name in list(nodes):
        nodes.pop(name).destroy_node()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aps-container``: build the listed nodes, spin until SIGINT/SIGTERM."""
    import rclpy
    from aps_common.node_main import StopRequest, die_with_parent, enable_stack_dumps, leave
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if argv is None else argv)
    ap = argparse.ArgumentParser(prog="aps-container", description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", default="plant,cgm,controller,pump",
                    help=f"comma-separated, of: {', '.join(NODE_CLASSES)}")
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    args = ap.parse_args(argv[1:len(argv) - len(ros_args)])
    names = [n.strip() for n in args.nodes.split(",") if n.strip()]
    unknown = [n for n in names if n not in NODE_CLASSES]
    if unknown or not names:
        print(f"aps-container: error: unknown node(s) {', '.join(unknown) or '(none)'}; "
              f"choose from {', '.join(NODE_CLASSES)}", file=sys.stderr)
        return 2
    rclpy.init(args=[argv[0], *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()  # as a node process stops (aps_common.node_main.run_node)
    enable_stack_dumps()
    die_with_parent()
    executor = SingleThreadedExecutor()
    stop.attach(executor)
    nodes: dict[str, Any] = {}
    code = 0
    try:
        build_nodes(names, executor, nodes)
        while not stop and rclpy.ok():
            executor.spin_once()
        stop.leaving()
        if "recorder" in nodes:
            nodes["recorder"].drain(executor)
    except ComposeError as exc:
        print(f"aps-container: error: {exc}", file=sys.stderr)
        code = 2
    except Exception:  # noqa: BLE001 - a callback failed: its traceback, the same exit
        traceback.print_exc()
        code = 1
    stop.leaving()
    stop.detach()
    stop_nodes(nodes, executor)  # the recorder's bag is finished here
    leave(code)  # as a node process ends: no rclpy teardown (aps_common.node_main.leave)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
