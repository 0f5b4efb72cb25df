"""aps_msgs: field layout of every message type, CDR serialization, and a round trip between
two processes over DDS.

The message types are built by `make ros` (tools/build_ros.sh). Each check runs in child
processes of the venv's Python, so that this test process needs no ROS environment. Three runtime
environments are checked:

- ``ros_env``: the environment that ``source tools/ros_env.sh`` gives (colcon install tree);
- ``raw``: only the documented variables PYTHONPATH, LD_LIBRARY_PATH and AMENT_PREFIX_PATH;
- ``venv``: no ROS variable at all (aps_msgs installed into the venv prefix by build_ros.sh).

Without a build the tests are skipped, unless APS_REQUIRE_ROS=1 (then they fail).

Publisher and subscriber are separate processes on a ROS domain id derived from this process's
pid and leased exclusively (see ``domain_id``), restricted to localhost discovery. Nothing waits on a sleep: every wait is a loop on a
condition with a deadline.
"""

from __future__ import annotations

import fcntl
import json
import os
import selectors
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
VENV = REPO / ".venv"
VPY = VENV / "bin" / "python"
INSTALL = REPO / "ros2_ws" / "install" / "aps_msgs"
SITE = INSTALL / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
VENV_SITE = VENV / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"

DEADLINE_S = 60.0  # generous: two cores, DDS discovery normally takes well under 2 s

# Field name -> rosidl type string, in declaration order, as declared in ros2_ws/src/aps_msgs/msg.
EXPECTED_FIELDS: dict[str, dict[str, str]] = {
    "CgmSample": {
        "step": "int64",
        "glucose_mg_dl": "double",
        "quality": "uint8",
    },
    "CgmMeasurement": {
        "stamp": "builtin_interfaces/Time",
        "step": "int64",
        "samples": "sequence<aps_msgs/CgmSample>",
        "transmission_index": "uint32",
        "sequence": "uint64",
        "auth_tag": "sequence<uint8>",
    },
    "StateEstimate": {
        "stamp": "builtin_interfaces/Time",
        "step": "int64",
        "state": "sequence<double>",
        "estimator": "string",
        "assumed_inputs": "uint32",
        "samples_used": "uint32",
        "inside_invariant": "boolean",
    },
    "InsulinSchedule": {
        "stamp": "builtin_interfaces/Time",
        "step": "int64",
        "start_step": "int64",
        "input_dim": "uint32",
        "inputs": "sequence<double>",
        "next_transmission_step": "int64",
        "sequence": "uint64",
        "policy": "string",
        "auth_tag": "sequence<uint8>",
    },
    "TransmissionRequest": {
        "stamp": "builtin_interfaces/Time",
        "step": "int64",
        "next_transmission_step": "int64",
        "sequence": "uint64",
        "acknowledged_sequence": "uint64",
        "tube_lower_mg_dl": "sequence<double>",
        "tube_upper_mg_dl": "sequence<double>",
        "auth_tag": "sequence<uint8>",
    },
    "PumpDelivery": {
        "stamp": "builtin_interfaces/Time",
        "step": "int64",
        "input": "sequence<double>",
        "source": "uint8",
        "schedule_sequence": "uint64",
        "sequence": "uint64",
        "auth_tag": "sequence<uint8>",
    },
    "PlantState": {
        "stamp": "builtin_interfaces/Time",
        "step": "int64",
        "state": "sequence<double>",
        "disturbance": "sequence<double>",
        "input": "sequence<double>",
        "glucose_mg_dl": "double",
        "cgm_mg_dl": "double",
    },
    "SafetyEvent": {
        "stamp": "builtin_interfaces/Time",
        "step": "int64",
        "source_node": "string",
        "kind": "uint8",
        "reason": "string",
        "code": "uint8",
        "topic": "string",
        "count": "uint32",
    },
    "StepSync": {
        "stamp": "builtin_interfaces/Time",
        "step": "int64",
        "node": "string",
        "topics": "sequence<string>",
        "published_counts": "sequence<uint64>",
        "sequence": "uint64",
        "auth_tag": "sequence<uint8>",
    },
    "RunInfo": {
        "stamp": "builtin_interfaces/Time",
        "system_name": "string",
        "policy": "string",
        "alpha": "uint32",
        "state_dim": "uint32",
        "input_dim": "uint32",
        "config_yaml": "string",
        "scenario_yaml": "string",
        "seed": "int64",
        "steps": "int64",
        "sequence": "uint64",
        "auth_tag": "sequence<uint8>",
    },
    "MealAnnouncement": {
        "stamp": "builtin_interfaces/Time",
        "step": "int64",
        "meal_minute": "int64",
        "carbs_g": "double",
        "sequence": "uint64",
        "auth_tag": "sequence<uint8>",
    },
}

EXPECTED_CONSTANTS: dict[str, dict[str, int]] = {
    "PumpDelivery": {"SOURCE_SCHEDULE": 0, "SOURCE_FALLBACK": 1},
    "CgmSample": {"QUALITY_OK": 0, "QUALITY_CLIPPED": 1, "QUALITY_BACKFILL": 2},
    "SafetyEvent": {
        "FALLBACK_BASAL": 0,
        "STATE_OUTSIDE_INVARIANT": 1,
        "REJECTED_MESSAGE": 2,
        "MISSED_TRANSMISSION": 3,
        "INPUT_CLIPPED": 4,
        "INFEASIBLE": 5,
        "SLEEP_REFUSED": 6,
        "GUARD_WAKE": 7,
        "CODE_NONE": 0,
        "CODE_UNAUTHENTICATED": 1,
        "CODE_NON_FINITE": 2,
        "CODE_GLUCOSE_OUT_OF_RANGE": 3,
        "CODE_NO_SAMPLES": 4,
        "CODE_SAMPLES_OUT_OF_ORDER": 5,
        "CODE_CONFLICTING_SAMPLE": 6,
        "CODE_WRONG_LAST_SAMPLE": 7,
        "CODE_STALE_OR_REPEATED": 8,
        "CODE_PAST_START": 9,
        "CODE_OUTSIDE_U": 10,
        "CODE_WRONG_INPUT_DIM": 11,
        "CODE_LATE": 12,
        "CODE_UNEXPECTED_ACK": 13,
        "CODE_MALFORMED": 14,
        "CODE_NODE_NOT_ACTIVE": 15,
        "CODE_BOLUS_LIMITED": 16,
        "CODE_OTHER": 255,
        "OTHER": 255,
    },
}

# Shared by the child processes: a deterministic, non-default instance of every type.
_SAMPLE_SRC = r'''
import importlib
import aps_msgs.msg as M
from builtin_interfaces.msg import Time

TYPES = @TYPES@


def sample(name, i=0):
    cls = getattr(M, name)
    msg = cls()
    for k, (field, typ) in enumerate(cls.get_fields_and_field_types().items()):
        v = i + k + 1
        if typ == "builtin_interfaces/Time":
            val = Time(sec=300 * v, nanosec=v)
        elif typ in ("double", "float"):
            val = 110.0 + v + 0.25
        elif typ.startswith(("int", "uint")):
            val = v
        elif typ == "string":
            val = f"{field}-{v}: mg/dL \u00b5"
        elif typ == "sequence<double>":
            val = [0.5 * j - v for j in range(3 + k)]
        elif typ == "sequence<uint8>":
            val = bytes(range(v, v + 32))
        elif typ == "sequence<uint64>":
            val = [2**40 + v, v, 0]
        elif typ == "sequence<string>":
            val = [f"/{field}/{j}" for j in range(v % 3 + 1)]
        elif typ == "boolean":
            val = bool(v % 2)
        elif typ.startswith("sequence<aps_msgs/"):
            inner = typ[len("sequence<aps_msgs/"):-1]
            val = [sample(inner, i + j) for j in range(2)]
        else:
            raise AssertionError(f"no sample for {name}.{field}: {typ}")
        setattr(msg, field, val)
    return msg
'''


def _child_env(mode: str, domain_id: int, log_dir: Path) -> dict[str, str]:
    env = dict(os.environ)
    for var in ("PYTHONPATH", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "CMAKE_PREFIX_PATH",
                "LD_LIBRARY_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE", "ROS_LOCALHOST_ONLY"):
        env.pop(var, None)
    if mode == "ros_env":
        out = subprocess.run(
            ["bash", "-c", 'set -euo pipefail; source tools/ros_env.sh; env -0'],
            cwd=REPO, env=env, capture_output=True, timeout=60, check=True,
        ).stdout
        env = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    elif mode == "raw":
        env["PYTHONPATH"] = str(SITE)
        env["LD_LIBRARY_PATH"] = str(INSTALL / "lib")
        env["AMENT_PREFIX_PATH"] = f"{INSTALL}{os.pathsep}{VENV}"
    elif mode != "venv":
        raise ValueError(mode)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_LOG_DIR"] = str(log_dir)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def _expected_origin(mode: str) -> Path:
    return VENV_SITE if mode == "venv" else SITE


def _available(mode: str) -> bool:
    if not VPY.exists():
        return False
    if mode == "venv":
        return (VENV_SITE / "aps_msgs" / "msg" / "__init__.py").exists()
    return (SITE / "aps_msgs" / "msg" / "__init__.py").exists()


def _need(mode: str) -> None:
    if _available(mode):
        return
    why = f"aps_msgs not built for mode {mode!r}; run `make ros`"
    if os.environ.get("APS_REQUIRE_ROS") == "1":
        pytest.fail(why)
    pytest.skip(why)


# Same protocol as aps_bringup.processes.DomainLease (an flock on <tmp>/aps_domain_locks/<id>.lock,
# ids 1..100, first candidate derived from the pid), so that these tests never share a domain
# with a concurrent run of the node graph or of this test file.
DOMAIN_IDS = range(1, 101)
LOCK_DIR = Path(tempfile.gettempdir()) / "aps_domain_locks"


@pytest.fixture
def domain_id() -> Iterator[int]:
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = os.getpid() % len(DOMAIN_IDS)
    for k in range(len(DOMAIN_IDS)):
        did = DOMAIN_IDS[(start + k) % len(DOMAIN_IDS)]
        with open(LOCK_DIR / f"{did}.lock", "w") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue
            try:
                yield did
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)
            return
    pytest.fail("no free ROS_DOMAIN_ID in 1..100")


MODES = ["ros_env", "raw", "venv"]


@pytest.mark.parametrize("mode", MODES)
def test_fields_types_constants_and_serialization(mode: str, tmp_path: Path,
                                                  domain_id: int) -> None:
    _need(mode)
    code = _SAMPLE_SRC.replace("@TYPES@", repr(sorted(EXPECTED_FIELDS))) + r'''
import json, sys
from rclpy.serialization import serialize_message, deserialize_message

report = {"origin": M.__file__, "types": {}}
for name in TYPES:
    cls = getattr(M, name)
    msg = sample(name)
    data = serialize_message(msg)
    back = deserialize_message(data, cls)
    default = deserialize_message(serialize_message(cls()), cls)
    consts = type(cls).__prepare__(name, ())  # rosidl lists the constants there
    report["types"][name] = {
        "fields": list(cls.get_fields_and_field_types().items()),
        "constants": {k: [v, getattr(cls, k), getattr(msg, k)] for k, v in consts.items()},
        "roundtrip": back == msg and back != cls(),
        "default_roundtrip": default == cls(),
        "nbytes": len(data),
        "type_name": f"{cls.__module__.split('.')[0]}/msg/{name}",
    }
# Which copy of the aps_msgs C libraries did the loader pick (install tree or venv prefix)?
report["libs"] = sorted({ln.split()[-1] for ln in open("/proc/self/maps") if "aps_msgs" in ln})
print(json.dumps(report))
'''
    proc = subprocess.run(
        [str(VPY), "-c", code], env=_child_env(mode, domain_id, tmp_path),
        capture_output=True, text=True, timeout=DEADLINE_S, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert Path(report["origin"]).is_relative_to(_expected_origin(mode)), report["origin"]
    assert report["libs"], "no aps_msgs library loaded"
    if mode != "raw":
        # ros_env.sh fixes the library search order, so the Python package and its C libraries
        # come from the same copy. (With only the three raw variables the venv's bootstrapper
        # orders LD_LIBRARY_PATH at random, and the venv copy's libraries may be picked.)
        root = INSTALL if mode == "ros_env" else VENV / "lib"
        assert all(Path(lib).is_relative_to(root) for lib in report["libs"]), report["libs"]
    assert set(report["types"]) == set(EXPECTED_FIELDS)
    for name, fields in EXPECTED_FIELDS.items():
        got = report["types"][name]
        assert got["fields"] == [list(kv) for kv in fields.items()], name
        want = {k: [v, v, v] for k, v in EXPECTED_CONSTANTS.get(name, {}).items()}
        assert got["constants"] == want, name
        assert got["roundtrip"], name
        assert got["default_roundtrip"], name
        assert got["nbytes"] > 0
        assert got["type_name"] == f"aps_msgs/msg/{name}"


_PUB_SRC = r'''
import json, select, sys, time
import rclpy
from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy, HistoryPolicy

QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                 reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
deadline = time.monotonic() + float(sys.argv[1])
rclpy.init()
node = rclpy.create_node("aps_test_pub")
pubs = {n: node.create_publisher(getattr(M, n), f"/aps_test/{n}", QOS) for n in TYPES}
for n, p in pubs.items():
    p.publish(sample(n, 7))   # transient local: delivered to subscribers that join later
print(json.dumps({"published": sorted(pubs), "origin": M.__file__}), flush=True)
# Stay alive (so the samples can be delivered) until the test closes our stdin.
while time.monotonic() < deadline:
    if select.select([sys.stdin], [], [], 0)[0] and sys.stdin.read(1) == "":
        break
    rclpy.spin_once(node, timeout_sec=0.05)
else:
    print("publisher: deadline passed before stdin was closed", file=sys.stderr)
    sys.exit(3)
node.destroy_node()
rclpy.shutdown()
'''

_SUB_SRC = r'''
import json, sys, time
import rclpy
from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy, HistoryPolicy

QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                 reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
deadline = time.monotonic() + float(sys.argv[1])
rclpy.init()
node = rclpy.create_node("aps_test_sub")
got = {}
def make_cb(n):
    def cb(msg):
        got.setdefault(n, msg)
    return cb
subs = [node.create_subscription(getattr(M, n), f"/aps_test/{n}", make_cb(n), QOS) for n in TYPES]
while len(got) < len(TYPES) and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
result = {
    "origin": M.__file__,
    "received": sorted(got),
    "equal": {n: got[n] == sample(n, 7) for n in got},
    "glucose": got["CgmSample"].glucose_mg_dl if "CgmSample" in got else None,
}
print(json.dumps(result), flush=True)
node.destroy_node()
rclpy.shutdown()
sys.exit(0 if len(got) == len(TYPES) else 2)
'''


def _read_line(proc: subprocess.Popen, deadline: float) -> str:
    """One line of proc's stdout, waiting on the pipe (not on a sleep) until deadline."""
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    try:
        while time.monotonic() < deadline:
            if sel.select(timeout=max(0.0, deadline - time.monotonic())):
                return proc.stdout.readline()
        return ""
    finally:
        sel.unregister(proc.stdout)


def _pub_sub_exchange(pub: subprocess.Popen, prelude: str, env: dict[str, str], deadline: float,
                      mode: str) -> subprocess.CompletedProcess:
    line = _read_line(pub, deadline)
    assert line, f"publisher printed nothing (exit code {pub.poll()})"
    pub_info = json.loads(line)
    assert pub_info["published"] == sorted(EXPECTED_FIELDS)
    assert Path(pub_info["origin"]).is_relative_to(_expected_origin(mode))

    sub = subprocess.run(
        [str(VPY), "-c", prelude + _SUB_SRC, str(max(1.0, deadline - time.monotonic()))],
        env=env, capture_output=True, text=True, timeout=DEADLINE_S + 10, check=False,
    )
    assert sub.stdout.strip(), sub.stderr
    result = json.loads(sub.stdout.strip().splitlines()[-1])
    assert result["received"] == sorted(EXPECTED_FIELDS), (result, sub.stderr)
    assert all(result["equal"].values()), result
    # sample(): second field (k=1) of instance i=7 is 110 + (7 + 1 + 1) + 0.25
    assert result["glucose"] == 119.25
    assert Path(result["origin"]).is_relative_to(_expected_origin(mode))
    return sub


@pytest.mark.parametrize("mode", MODES)
def test_pub_sub_round_trip_between_processes(mode: str, tmp_path: Path,
                                              domain_id: int) -> None:
    _need(mode)
    env = _child_env(mode, domain_id, tmp_path)
    prelude = _SAMPLE_SRC.replace("@TYPES@", repr(sorted(EXPECTED_FIELDS)))
    deadline = time.monotonic() + DEADLINE_S
    # stderr to a file: a full pipe would block the child
    with open(tmp_path / "pub.stderr", "w+") as pub_err:
        pub = subprocess.Popen(
            [str(VPY), "-c", prelude + _PUB_SRC, str(DEADLINE_S)], env=env, text=True,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=pub_err,
        )
        try:
            sub = _pub_sub_exchange(pub, prelude, env, deadline, mode)
        finally:
            pub.stdin.close()  # tells the publisher to exit
            try:
                pub.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pub.kill()
                pub.wait()
            pub.stdout.close()
        pub_err.seek(0)
        pub_stderr = pub_err.read()
    assert sub.returncode == 0, sub.stderr
    assert pub.returncode == 0, pub_stderr
