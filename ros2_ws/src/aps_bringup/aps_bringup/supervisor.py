"""``aps-start``: the supervisor of a graph that ``ros2 launch`` or ``ros2 run`` brought up.

It does for nodes it did not start what ``aps-run`` does for its own: waits until every
node's endpoints are matched, configures and activates the managed nodes in order (pump, then
controller), publishes the latched RunInfo (the start signal), follows the run to its last
step, deactivates and cleans up the managed nodes, finishes the recorder's bag
(``/recorder/stop``) and writes ``summary.json`` and ``trace.json`` into ``--out``, the same
files ``aps-run`` writes (:func:`aps_bringup.harness.run` with ``launched=True``). Its options
are ``aps-run``'s; the key files (and, for ``ros2 launch``, ``params.yaml``) are read from
``--out``::

    ros2 launch aps_bringup graph.launch.py                     # all of it (launch/)
    ros2 run aps_bringup aps-start --keygen                      # or by hand: keys first,
    ros2 run aps_pump pump --ros-args --params-file $CFG ...     # every node (config/graph.yaml)
    ros2 run aps_bringup aps-start                               # then the start signal

``--prepare`` writes the key files and ``params.yaml`` of other options and prints each
node's ``ros2 run`` command. ``--composed`` builds every node in this process instead.
Exit codes: 0 ok, 2 bad input, 1 the run failed.
"""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path

from .config import HarnessError, create_key_files, key_files, remove_key_files
from .launch_plan import parse_args, prepare, prepared_config
from .rundir import lock_out_dirs
from .stop import StopSignals


def _error(msg: str) -> int:
    print(f"aps-start: error: {msg}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aps-start`` (``ros2 run aps_bringup aps-start``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in argv:  # launch_ros appends ROS arguments: this node takes none
        argv = argv[:argv.index("--ros-args")]
    if "-h" in argv or "--help" in argv:
        from .launch_plan import build_parser

        build_parser().print_help()
        return 0
    try:
        args = parse_args(argv)
        if args.prepare:
            plan = prepare([a for a in argv if a != "--prepare"])
            for n in plan.nodes:
                print(shlex.join(["ros2", "run", n.package, n.executable, *n.ros_args()]))
            print(shlex.join(["ros2", "run", "aps_bringup", "aps-start",
                              *plan.supervisor_args]))
            return 0
        cfg = prepared_config(args)
    except ValueError as exc:  # LaunchArgumentError, ConfigError, ...: one line each
        return _error(str(exc))
    out = Path(cfg.out_dir or ".")
    keys = key_files(cfg, out) or {}
    with StopSignals() as stop:
        try:  # a --keygen or a run while another run uses --out would replace its keys
            locks = lock_out_dirs([out])
        except HarnessError as exc:
            return _error(str(exc))
        with locks:
            if args.keygen:
                try:
                    create_key_files(keys)
                except HarnessError as exc:
                    return _error(str(exc))
                print(f"keys: {', '.join(keys.values()) or 'none (--no-auth)'}")
                return 0
            if not cfg.composed:
                missing = [f for f in keys.values() if not os.path.isfile(f)]
                if missing:
                    return _error(f"no key file {missing[0]}: the nodes need theirs before "
                                  "they start (aps-start --keygen, or ros2 launch aps_bringup "
                                  "graph.launch.py, writes them)")
            from .harness import run
            from .run import print_results, progress, report_interrupted

            try:
                summary = run(cfg, on_step=progress(cfg.policy), launched=True, stop=stop)
            except HarnessError as exc:
                print(f"aps-start: error: {exc}", file=sys.stderr)
                return 1
            finally:  # the nodes have read their keys at start: none stays on disk
                if not cfg.keep_keys:
                    remove_key_files(keys)
            if summary["interrupted"]:
                report_interrupted("aps-start", summary, cfg.steps, out)
                return stop.exit_code
    print_results({cfg.policy: summary}, cfg.policy, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
