"""One run of the APS node graph with ROS's own tools.

    ros2 launch aps_bringup graph.launch.py [config:=...] [scenario:=...] [policy:=...]
        [steps:=288] [seed:=-1] [mode:=lockstep|realtime] [rate:=600.0] [out:=runs/latest]
        [composed:=false] [viz:=false] [record:=true]

(``ros2 launch aps_bringup graph.launch.py --show-args`` lists them.) The same run as
``aps-run`` with the same options: the output directory gets the key files (0600),
``params.yaml``, ``summary.json``, ``trace.json`` and the bag (``<out>/bag``). Relative paths
are relative to the working directory (run it from the repository root).

What it starts (aps_bringup.launch_plan, shared with the tests): one node process per graph
node (plant, cgm, controller, pump; the recorder with ``record``, the Foxglove bridge with
``viz``), each with ``params.yaml``, and the supervisor ``aps-start``, which waits for the
graph to connect, configures and activates the managed nodes in order, publishes RunInfo,
follows the run, finishes the bag and writes the summary. When the supervisor exits the launch
shuts every node down and exits. ``composed:=true``: the supervisor alone, with every node in
its process.
"""

from aps_bringup.launch_plan import (
    LAUNCH_ARGUMENTS,
    SIGTERM_TIMEOUT_S,
    SUPERVISOR_EXECUTABLE,
    SUPERVISOR_PACKAGE,
    launch_argv,
    prepare,
)
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _run_ended(event, _context):
    reason = f"the run has ended (aps-start exited with {event.returncode})"
    return [LogInfo(msg=reason), EmitEvent(event=Shutdown(reason=reason))]


def _graph(context):
    values = {name: LaunchConfiguration(name).perform(context) for name in LAUNCH_ARGUMENTS}
    try:
        plan = prepare(launch_argv(values))
    except ValueError as exc:  # a bad argument or input file: one line, launch exits 1
        raise RuntimeError(f"aps-start: error: {exc}") from None
    stop_s = str(SIGTERM_TIMEOUT_S)
    nodes = [Node(package=n.package, executable=n.executable, name=n.name,
                  parameters=[n.params_file], output="screen", sigterm_timeout=stop_s)
             for n in plan.nodes]
    supervisor = Node(package=SUPERVISOR_PACKAGE, executable=SUPERVISOR_EXECUTABLE,
                      arguments=plan.supervisor_args, output="screen", sigterm_timeout=stop_s)
    return [*nodes, supervisor,
            RegisterEventHandler(OnProcessExit(target_action=supervisor, on_exit=_run_ended))]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in LAUNCH_ARGUMENTS.items()),
        OpaqueFunction(function=_graph),
    ])
