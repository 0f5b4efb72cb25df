"""The managed nodes' lifecycle, on real node processes (``ros2 lifecycle`` equivalents).

Each node runs as its own OS process on a leased ROS_DOMAIN_ID; this test process drives its
standard ``change_state`` / ``get_state`` services with rclpy (what ``ros2 lifecycle set/get``
call). An unconfigured node has read nothing and made no topic; ``configure`` reads and
validates its parameters, keys and design and creates its endpoints; a bad input (a key file
group-readable, a missing file, a value out of range) fails the transition with the reason
logged as one line, and the node stays unconfigured and alive; once the input is fixed the
same process configures; ``cleanup`` destroys its endpoints again.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
import yaml
from aps_bringup.lifecycle import carried_out, change_request
from aps_bringup.processes import DomainLease, ros_env
from aps_common.lifecycle import CONFIGURE_FAILED
from aps_common.topics import PUMP_DELIVERY, SCHEDULE
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "offline/configs/paper.yaml")
WAIT_S = 120.0
#: How long a call waits for its reply before it is checked and, if not carried out, sent again.
REPLY_S = 5.0
KEY_HEX = "00112233445566778899aabbccddeeff" * 2


class ManagedProcess:
    """A managed node as its own process (``python -m <module>``, a parameter file) and an
    rclpy node of this test on the same leased domain that calls its lifecycle services."""

    def __init__(self, module: str, name: str, params: dict, workdir: Path) -> None:
        self.name = name
        self.lease = DomainLease()
        pfile = workdir / f"{name}_params.yaml"
        pfile.write_text(yaml.safe_dump({name: {"ros__parameters": params}}))
        self.log = workdir / f"{name}.log"
        with open(self.log, "wb") as f:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", module, "--ros-args", "-r", f"__node:={name}",
                 "--params-file", str(pfile)],
                env=ros_env(self.lease.domain_id), stdout=f, stderr=subprocess.STDOUT)
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=self.lease.domain_id)
        self.node = rclpy.create_node("lifecycle_test", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def _call(self, srv_type, service: str, request, resend=None):
        """Call ``/<node>/<service>``. A reply can be lost while the node has not yet matched
        this client's reply reader (the request path is what ``wait_for_service`` sees): after
        :data:`REPLY_S` without one, ``resend()`` says whether to send again (default: yes)
        or gives the answer itself."""
        client = self.node.create_client(srv_type, f"/{self.name}/{service}")
        try:
            if not client.wait_for_service(timeout_sec=WAIT_S):
                pytest.fail(f"no /{self.name}/{service} after {WAIT_S:g} s: {self.output()}")
            deadline = time.monotonic() + WAIT_S
            while True:
                fut = client.call_async(request)
                self.executor.spin_until_future_complete(fut, timeout_sec=REPLY_S)
                if fut.done():
                    return fut.result()
                assert time.monotonic() < deadline, f"/{self.name}/{service}: no answer"
                if resend is not None:
                    answer = resend()
                    if answer is not None:
                        return answer
        finally:
            self.node.destroy_client(client)

    def state(self) -> str:
        """``ros2 lifecycle get``: the current state's label."""
        return self._call(GetState, "get_state", GetState.Request()).current_state.label

    def change(self, transition: str) -> bool:
        """``ros2 lifecycle set``: whether the transition succeeded (a lost reply: the node's
        state tells, and a request the node did not carry out is sent again)."""
        req = change_request(transition)
        before = self.state()

        def resend():
            now = self.state()
            if carried_out(transition, now):
                return ChangeState.Response(success=True)
            assert now == before, (transition, before, now)
            return None
        return bool(self._call(ChangeState, "change_state", req, resend).success)

    def publishes(self, topic: str) -> bool:
        """Whether the ROS graph shows a publisher of the node on ``topic``. The node itself
        must be known to this test's node first (asking by name before discovery has seen it
        raises NodeNameNonExistentError: a race seen under load, though its service had
        already answered)."""
        deadline = time.monotonic() + WAIT_S
        while (self.name, "/") not in self.node.get_node_names_and_namespaces():
            assert time.monotonic() < deadline, f"{self.name} never discovered: {self.output()}"
            self.executor.spin_once(timeout_sec=0.1)  # graph events arrive while spinning
        pubs = self.node.get_publisher_names_and_types_by_node(self.name, "/")
        return any(t == topic for t, _ in pubs)

    def wait_publishes(self, topic: str, want: bool) -> None:
        """Spin until discovery shows the node's publisher on ``topic`` (or its removal)."""
        deadline = time.monotonic() + WAIT_S
        while self.publishes(topic) != want:
            assert time.monotonic() < deadline, (topic, want, self.output())
            self.executor.spin_once(timeout_sec=0.1)  # graph events arrive while spinning

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def failures(self) -> list[str]:
        """The reasons of the configure failures the node logged, in order."""
        return [ln.split(CONFIGURE_FAILED, 1)[1] for ln in self.output().splitlines()
                if CONFIGURE_FAILED in ln]

    def close(self) -> int:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        self.proc.send_signal(signal.SIGINT)
        try:
            rc = self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self.lease.release()
        return rc


def _key(path: Path, mode: int) -> str:
    path.write_text(KEY_HEX + "\n")
    os.chmod(path, mode)
    return str(path)


def test_bad_key_file_fails_configure_then_the_fixed_one_configures(tmp_path):
    own = _key(tmp_path / "pump.key", 0o644)  # group- and world-readable: refused
    peer = _key(tmp_path / "controller.key", 0o600)
    m = ManagedProcess("aps_pump.pump_node", "pump",
                       {"system_file": PAPER, "auth_key_file": own,
                        "peer_key_files": f"controller={peer}"}, tmp_path)
    try:
        assert m.state() == "unconfigured"
        assert not m.publishes(PUMP_DELIVERY)  # nothing is made before configure
        assert m.change("configure") is False
        assert m.state() == "unconfigured" and m.proc.poll() is None
        want = f"parameter 'auth_key_file': key file {own} has mode 644; expected 600"
        assert set(m.failures()) == {want}, m.output()
        assert "Traceback" not in m.output()
        assert not m.publishes(PUMP_DELIVERY)
        os.chmod(own, 0o600)
        assert m.change("configure") is True  # the failed configure left it unconfigured
        assert m.state() == "inactive"
        m.wait_publishes(PUMP_DELIVERY, True)
        assert m.change("activate") and m.state() == "active"
        assert m.change("deactivate") and m.state() == "inactive"
        assert m.change("cleanup") and m.state() == "unconfigured"
        m.wait_publishes(PUMP_DELIVERY, False)  # released
        # A key that became unreadable while unconfigured is found at the next configure.
        os.chmod(own, 0o640)
        assert m.change("configure") is False and m.state() == "unconfigured"
        assert m.failures()[-1] == want.replace("644", "640"), m.output()
        os.chmod(own, 0o600)
        assert m.change("configure") is True and m.state() == "inactive"
    finally:
        rc = m.close()
    assert rc == 0, m.output()


def test_controller_configure_loads_keys_and_design(tmp_path):
    """The controller: a peer key file that is no key fails configure; fixed, configure
    loads the design (its log line names α) and creates the schedule topic."""
    own = _key(tmp_path / "controller.key", 0o600)
    peers = {n: tmp_path / f"{n}.key" for n in ("cgm", "pump", "plant")}
    for p in peers.values():
        _key(p, 0o600)
    peers["pump"].write_text("not a key\n")
    m = ManagedProcess("aps_controller.controller_node", "controller",
                       {"system_file": PAPER, "auth_key_file": own,
                        "peer_key_files": ",".join(f"{n}={p}" for n, p in peers.items())},
                       tmp_path)
    try:
        assert m.change("configure") is False and m.state() == "unconfigured"
        want = f"parameter 'peer_key_files': key file {peers['pump']} does not hold a hex key"
        assert set(m.failures()) == {want}, m.output()
        assert not m.publishes(SCHEDULE)
        _key(peers["pump"], 0o600)
        assert m.change("configure") is True and m.state() == "inactive"
        assert "policy self-triggered, alpha" in m.output()
        m.wait_publishes(SCHEDULE, True)
    finally:
        rc = m.close()
    assert rc == 0, m.output()


@pytest.mark.parametrize("module,name,params,needle", [
    ("aps_controller.controller_node", "controller",
     {"system_file": PAPER, "policy": "sometimes"}, "parameter 'policy': must be one of"),
    ("aps_controller.controller_node", "controller", {"system_file": "/nonexistent.yaml"},
     "parameter 'system_file': no such file: /nonexistent.yaml"),
    ("aps_controller.controller_node", "controller",
     {"system_file": PAPER, "policy": "schedule", "schedule": [0, 3, 7]}, "gap of 4"),
    ("aps_pump.pump_node", "pump", {"system_file": PAPER, "rate": -1.0},
     "parameter 'rate': must be > 0, got -1.0"),
    ("aps_pump.pump_node", "pump", {"system_file": PAPER, "auth_key_file": "/nonexistent.key"},
     "parameter 'auth_key_file': no such file: /nonexistent.key"),
])
def test_bad_parameter_fails_configure(tmp_path, module, name, params, needle):
    """A managed node's bad parameter value is a failed configure: one line naming it, no
    traceback, the node unconfigured and still running."""
    m = ManagedProcess(module, name, params, tmp_path)
    try:
        assert m.change("configure") is False
        assert m.state() == "unconfigured" and m.proc.poll() is None
    finally:
        rc = m.close()
    out = m.output()
    assert m.failures() and all(needle in f for f in m.failures()), out
    assert "Traceback" not in out and rc == 0, out


def test_run_cleans_up_and_every_node_exits_0(tmp_path):
    """Through the harness: the managed nodes are configured, activated, deactivated and
    cleaned up while their peers still run, then every process exits with 0 (destroying the
    released endpoints on rclpy's events executor crashed the nodes, ros2/rclpy#1644:
    aps_common.node_main.renew_executor)."""
    from aps_bringup.harness import RunConfig, run

    s = run(RunConfig(system_file=PAPER, scenario_file=str(ROOT / "scenarios/paper_day.yaml"),
                      steps=12, out_dir=str(tmp_path / "run")))
    assert s["steps"] == 12
    assert [(e["node"], e["transition"]) for e in s["lifecycle"]][-2:] == [
        ("controller", "cleanup"), ("pump", "cleanup")]
    assert all(e["success"] for e in s["lifecycle"])
    assert s["exit_codes"] and set(s["exit_codes"].values()) == {0}, s["exit_codes"]


def test_a_slow_release_after_cleanup_is_waited_for(tmp_path):
    """Destroying a node's released endpoints happens after its cleanup reply and was seen to
    take seconds on a loaded machine: the graph must not be stopped until it is over. With
    that destruction made to last longer than a node's stop deadline (a slow_release fault),
    a harness that stopped the nodes on the cleanup reply alone sees the managed nodes cut by
    their deadline (exit 130, the CI flake of test_faults); waiting for their next answer, every
    node exits with 0."""
    from aps_bringup.harness import RunConfig, run
    from aps_common.node_main import STOP_GRACE_S

    slow = STOP_GRACE_S + 1.0
    faults = tmp_path / "slow_release.yaml"
    faults.write_text(yaml.safe_dump({"name": "slow_release", "slow_release": [
        {"node": "controller", "seconds": slow}, {"node": "pump", "seconds": slow}]}))
    s = run(RunConfig(system_file=PAPER, scenario_file=str(ROOT / "scenarios/paper_day.yaml"),
                      steps=6, out_dir=str(tmp_path / "run"), faults_file=str(faults)))
    assert s["steps"] == 6
    cleanups = [e for e in s["lifecycle"] if e["transition"] == "cleanup"]
    assert [e["node"] for e in cleanups] == ["controller", "pump"]
    assert all(e["success"] for e in s["lifecycle"])
    assert s["exit_codes"] and set(s["exit_codes"].values()) == {0}, s["exit_codes"]
    for name in ("controller", "pump"):
        log = (tmp_path / "run" / f"{name}.log").read_text()
        assert "still busy" not in log, log


def test_requests_during_a_slow_release_are_each_answered(tmp_path):
    """``get_state`` calls that reach a node while it releases its endpoints after a cleanup
    (the old events executor still holds the node; slow_release makes that last 2 s) are
    each answered once it is done: the new executor answers one request per new arrival, so
    without serving the queued ones first these calls stay unanswered (and every later call
    would get the answer of the one before it)."""
    faults = tmp_path / "slow_release.yaml"
    faults.write_text(yaml.safe_dump({"name": "slow_release",
                                      "slow_release": [{"node": "pump", "seconds": 2.0}]}))
    m = ManagedProcess("aps_pump.pump_node", "pump",
                       {"system_file": PAPER, "auth_key_file": _key(tmp_path / "pump.key", 0o600),
                        "peer_key_files": "controller=" + _key(tmp_path / "controller.key", 0o600),
                        "faults_file": str(faults)}, tmp_path)
    client = None
    try:
        for transition in ("configure", "activate", "deactivate"):
            assert m.change(transition), (transition, m.output())
        # One client, matched both ways (its requests reach the node, the replies come back)
        # before the cleanup: what is then lost is lost in the node.
        client = m.node.create_client(GetState, "/pump/get_state")
        assert client.wait_for_service(timeout_sec=WAIT_S)
        first = client.call_async(GetState.Request())
        m.executor.spin_until_future_complete(first, timeout_sec=WAIT_S)
        assert first.done() and first.result().current_state.label == "inactive"
        assert m.change("cleanup"), m.output()
        during = [client.call_async(GetState.Request()) for _ in range(3)]
        for fut in during:
            m.executor.spin_until_future_complete(fut, timeout_sec=30.0)
            assert fut.done(), ([f.done() for f in during], m.output())
            assert fut.result().current_state.label == "unconfigured"
        after = client.call_async(GetState.Request())
        m.executor.spin_until_future_complete(after, timeout_sec=30.0)
        assert after.done() and after.result().current_state.label == "unconfigured"
    finally:
        if client is not None:
            m.node.destroy_client(client)
        rc = m.close()
    assert rc == 0, m.output()
