"""Plain-Python tests of aps_common (no ROS): the lockstep barrier and message
authentication (HMAC contents, key files).
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import os
import stat

import pytest
from aps_common import auth
from aps_common.lockstep import Barrier
from aps_pump.buffer import PumpLogic, ScheduleData
from paper_model import (
    SYSTEM,
    M,
)

# ----- Barrier -----------------------------------------------------------------------------

def test_barrier_waits_for_sync_and_counts():
    b = Barrier(("plant", "controller"), frozenset({"/a", "/b"}))
    assert not b.ready(0)
    b.on_sync("plant", 0, ["/a", "/x"], [2, 5])   # /x is not listened to
    assert not b.ready(0)
    assert not b.ready(0, ("plant",))             # /a: 0 of 2 received
    b.on_message("/a")
    assert not b.ready(0, ("plant",))
    b.on_message("/a")
    assert b.ready(0, ("plant",))                 # /x's count of 5 is ignored
    assert not b.ready(0)                         # controller has not finished step 0
    b.on_sync("controller", 0, ["/b"], [1])
    assert not b.ready(0)                         # /b: 0 of 1
    b.on_message("/b")
    assert b.ready(0)
    assert not b.ready(1)


def test_barrier_ignores_non_upstream_nodes():
    b = Barrier(("plant",), frozenset({"/a"}))
    b.on_sync("pump", 0, ["/a"], [0])
    assert not b.ready(0)                         # a sync from a non-upstream node
    b.on_sync("plant", 0, ["/a"], [1])
    b.on_message("/a")
    assert b.ready(0)
    b.on_sync("pump", 0, ["/a"], [100])           # does not raise the count to wait for
    assert b.ready(0)


def test_barrier_counts_are_cumulative_and_forget_keeps_newer_steps():
    b = Barrier(("plant",), frozenset({"/a"}))
    b.on_sync("plant", 0, ["/a"], [1])
    b.on_sync("plant", 1, ["/a"], [1])            # nothing new published at step 1
    b.on_sync("plant", 2, ["/a"], [3])
    b.on_message("/a")
    assert b.ready(0) and b.ready(1) and not b.ready(2)
    b.on_message("/a")
    b.on_message("/a")
    assert b.ready(2)
    b.forget_before(2)
    assert b.ready(2)


# ----- auth --------------------------------------------------------------------------------

def test_sign_verify_round_trip():
    key, other = os.urandom(32), os.urandom(32)
    content = b"some schedule content"
    tag = auth.sign(key, content)
    assert tag == hmac.new(key, content, hashlib.sha256).digest()
    assert len(tag) == 32
    assert auth.verify(key, content, tag)
    assert not auth.verify(other, content, tag)
    assert not auth.verify(key, content + b"!", tag)
    assert not auth.verify(key, content, tag[:-1])
    assert not auth.verify(key, content, b"")
    assert not auth.verify(key, content, bytes([tag[0] ^ 1]) + tag[1:])


BASE_SCHEDULE = ScheduleData(12, 12, 1, (1.5, -2.0, 30.0), 15, 7, "self-triggered")
CHANGES = [
    ("step", 13), ("step", -12), ("start_step", 13), ("input_dim", 2),
    ("inputs", (1.5, -2.0, 30.000001)), ("inputs", (1.5, -2.0)), ("inputs", (1.5, -2.0, 30.0, 0.0)),
    ("inputs", ()), ("inputs", (-2.0, 1.5, 30.0)), ("next_transmission_step", 16),
    ("sequence", 8), ("policy", "periodic"), ("policy", "self-triggered "), ("policy", ""),
]


def test_every_content_field_is_covered():
    fields = {f.name for f in dataclasses.fields(ScheduleData)} - {"auth_tag"}
    assert fields == {name for name, _ in CHANGES}


@pytest.mark.parametrize("field, value", CHANGES)
def test_changing_a_field_changes_content_and_breaks_tag(field, value):
    key = os.urandom(32)
    tag = auth.sign(key, BASE_SCHEDULE.content())
    changed = dataclasses.replace(BASE_SCHEDULE, **{field: value})
    assert changed.content() != BASE_SCHEDULE.content()
    assert not auth.verify(key, changed.content(), tag)
    pump = PumpLogic(SYSTEM.U, M, key=key)
    assert pump.offer(dataclasses.replace(changed, auth_tag=tag)) is not None


def test_changing_the_tag_breaks_verification():
    key = os.urandom(32)
    tag = auth.sign(key, BASE_SCHEDULE.content())
    assert auth.verify(key, BASE_SCHEDULE.content(), tag)
    for bad in (bytes(32), tag[::-1], tag + b"\0", os.urandom(32)):
        assert not auth.verify(key, BASE_SCHEDULE.content(), bad)


def test_create_key_file_is_0600_and_round_trips(tmp_path):
    old = os.umask(0)  # even with a permissive umask
    try:
        path = tmp_path / "key"
        key = auth.create_key_file(path)
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert len(key) >= 16
    assert auth.read_key_file(path) == key
    # An existing file is never overwritten, truncated or chmod-ed (O_EXCL|O_NOFOLLOW: issue
    # 19); the harness removes a previous run's key before it creates a new one.
    path2 = tmp_path / "key2"
    path2.write_text("00" * 32)
    path2.chmod(0o644)
    with pytest.raises(FileExistsError):
        auth.create_key_file(path2)
    assert stat.S_IMODE(path2.stat().st_mode) == 0o644
    assert path2.read_text() == "00" * 32


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_read_key_file_refuses_readable_by_others(tmp_path, mode):
    path = tmp_path / "key"
    auth.create_key_file(path)
    path.chmod(mode)
    with pytest.raises(PermissionError):
        auth.read_key_file(path)


def test_refusal_codes_travel_with_their_text() -> None:
    """A refusal's code survives the node's prefix, maps to a SafetyEvent constant, and the
    monitor's names cover every code (aps_common.reasons)."""
    from aps_common import auth
    from aps_common.reasons import REJECT_CODES, Reason, code_names, code_of, event_code, prefixed
    from aps_msgs.msg import SafetyEvent

    v = auth.Verifier(b"k" * 32, 12)
    stale = v.check(b"x", b"", -1, 0, 0)
    assert code_of(stale) == "stale_or_repeated"
    bad = v.check(b"x", b"\0" * 32, 5, 0, 0)
    assert code_of(bad) == "unauthenticated" and "unauthenticated" in bad
    r = prefixed("measurement rejected", bad)
    assert r.startswith("measurement rejected: ") and code_of(r) == "unauthenticated"
    assert event_code(r, SafetyEvent) == SafetyEvent.CODE_UNAUTHENTICATED
    assert event_code("no code", SafetyEvent) == SafetyEvent.CODE_NONE
    names = code_names(SafetyEvent)
    assert set(REJECT_CODES) <= set(names.values()) and len(names) == len(set(names))
    assert names[event_code(Reason("x", "outside_U"), SafetyEvent)] == "outside_U"
