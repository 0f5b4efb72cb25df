"""Parameters as ROS users expect them, on real node processes (``ros2 param`` equivalents).

Each node runs as its own OS process on a leased ROS_DOMAIN_ID; this test process talks to its
standard parameter services with rclpy (GetParameters, SetParameters, DescribeParameters: what
``ros2 param get/set/describe`` call). An integer given for a double parameter is that double
(``-p rate:=600``), a wrong type is our one-line error with exit 2, every parameter that only
takes effect at start is read-only (a set is refused, the value unchanged), and a parameter
that may change at run time (the recorder's flush period) is validated and applied.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from aps_bringup.processes import DomainLease, ros_env
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
PAPER = str(ROOT / "offline/configs/paper.yaml")
WAIT_S = 120.0


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    """A pump (rate given as the integer 600), a controller and a recorder, each a process,
    and an rclpy node of this test on their domain."""
    lease = DomainLease()
    env = ros_env(lease.domain_id)
    tmp = tmp_path_factory.mktemp("params")
    cmds = {
        "pump": [str(BIN / "pump"), "--ros-args", "-p", f"system_file:={PAPER}",
                 "-p", "rate:=600"],
        "controller": [str(BIN / "controller"), "--ros-args", "-p", f"system_file:={PAPER}"],
        "recorder": [str(BIN / "recorder"), "--ros-args", "-p", f"output:={tmp / 'bag'}"],
    }
    procs = {n: subprocess.Popen(c, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                 text=True) for n, c in cmds.items()}
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=lease.domain_id)
    node = rclpy.create_node("param_test", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)  # node.executor
    try:
        yield node, procs
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        for p in procs.values():
            p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        lease.release()


def _call(node, procs, target: str, srv_type, service: str, request):
    client = node.create_client(srv_type, f"/{target}/{service}")
    try:
        if not client.wait_for_service(timeout_sec=WAIT_S):
            p = procs[target]
            out = p.stdout.read() if p.poll() is not None else "(still running)"
            pytest.fail(f"no /{target}/{service} after {WAIT_S:g} s: {out}")
        fut = client.call_async(request)
        node.executor.spin_until_future_complete(fut, timeout_sec=WAIT_S)
        assert fut.done(), f"/{target}/{service} did not answer"
        return fut.result()
    finally:
        node.destroy_client(client)


def _get(node, procs, target: str, name: str):
    res = _call(node, procs, target, GetParameters, "get_parameters",
                GetParameters.Request(names=[name]))
    return res.values[0]


def _set(node, procs, target: str, name: str, value):
    msg = Parameter(name, value=value).to_parameter_msg()
    res = _call(node, procs, target, SetParameters, "set_parameters",
                SetParameters.Request(parameters=[msg]))
    return res.results[0]


def test_integer_for_a_double_is_the_double(graph):
    node, procs = graph
    v = _get(node, procs, "pump", "rate")
    assert v.type == ParameterType.PARAMETER_DOUBLE and v.double_value == 600.0
    assert procs["pump"].poll() is None


def test_start_up_parameters_are_read_only(graph):
    node, procs = graph
    before = _get(node, procs, "controller", "policy").string_value
    assert before == "self-triggered"
    r = _set(node, procs, "controller", "policy", "periodic")
    assert not r.successful and "read-only" in r.reason, r.reason
    assert _get(node, procs, "controller", "policy").string_value == before
    desc = _call(node, procs, "pump", DescribeParameters, "describe_parameters",
                 DescribeParameters.Request(names=["rate", "steps", "system_file"]))
    assert all(d.read_only for d in desc.descriptors)
    r = _set(node, procs, "pump", "steps", 10)
    assert not r.successful and _get(node, procs, "pump", "steps").integer_value == 288


def test_changeable_parameter_is_validated_and_applied(graph):
    node, procs = graph
    desc = _call(node, procs, "recorder", DescribeParameters, "describe_parameters",
                 DescribeParameters.Request(names=["flush_period_s", "output"]))
    assert [d.read_only for d in desc.descriptors] == [False, True]
    r = _set(node, procs, "recorder", "flush_period_s", 0.25)
    assert r.successful, r.reason
    assert _get(node, procs, "recorder", "flush_period_s").double_value == 0.25
    r = _set(node, procs, "recorder", "flush_period_s", -1.0)
    assert not r.successful and r.reason == "parameter 'flush_period_s': must be > 0, got -1.0"
    assert _get(node, procs, "recorder", "flush_period_s").double_value == 0.25
    assert procs["recorder"].poll() is None


@pytest.mark.parametrize("arg, needle", [
    ("rate:=fast", "parameter 'rate': must be a number, got 'fast' (string)"),
    ("steps:=2.5", "parameter 'steps': must be an integer, got 2.5 (double)"),
])
def test_wrong_type_is_one_line_exit_2(arg, needle):
    lease = DomainLease()
    try:
        p = subprocess.run([str(BIN / "pump"), "--ros-args", "-p", f"system_file:={PAPER}",
                            "-p", arg], env=ros_env(lease.domain_id), capture_output=True,
                           text=True, timeout=120, check=False)
    finally:
        lease.release()
    out = p.stdout + p.stderr
    assert p.returncode == 2, out
    assert needle in out and "Traceback" not in out, out
    assert len([ln for ln in out.splitlines() if ln.strip()]) == 1, out


def test_parameter_msg_types():
    """The helper above builds the messages ``ros2 param set`` sends (typed values)."""
    assert Parameter("x", value=1).to_parameter_msg().value.type == ParameterType.PARAMETER_INTEGER
    assert isinstance(Parameter("x", value=1.0).to_parameter_msg(), ParameterMsg)
