"""Authentication of every control-relevant link: HMAC-SHA256 over each message's content.

Links and signers: CGM measurements (the CGM's key), transmission requests and insulin
schedules (the controller's key), delivery reports (the pump's key), meal announcements (the
announcer's key: the patient's phone, played by the plant in the emulation). Each sender has
its own key; a receiver holds only the keys of the senders it listens to. A receiver accepts a
message when (1) its sequence number is above the last accepted one from that sender (no
replay, even of authentic messages), (2) its step is within a freshness window of the
receiver's own step, (3) its tag verifies (:class:`Verifier`; the two cheap checks first, so a
flood of stale forgeries costs no hashing), and (4) the receiver finds its content valid:
only then is the sequence recorded (:meth:`Verifier.commit`), so a signed message that is
refused for its content (a wrong acknowledgement) cannot make later genuine ones look stale. The tag covers a canonical serialization of every
field except the tag itself (struct-packed, little-endian), so any change to a field
invalidates it. Keys are per run, in key files the harness creates with mode 0600; a key file
readable by others or owned by another user is refused. (Fast DDS in the PyPI wheels has no
DDS Security; on a full ROS install SROS2 enclaves are the transport-level answer.)
"""

from __future__ import annotations

import hmac
import os
import secrets
import stat
import struct
from collections.abc import Callable, Sequence
from pathlib import Path

from .reasons import Reason

KEY_BYTES = 32


def schedule_bytes(step: int, start_step: int, input_dim: int, inputs: Sequence[float],
                   next_transmission_step: int, sequence: int, policy: str) -> bytes:
    """Canonical bytes of a schedule's content (what the tag signs)."""
    head = struct.pack("<qqIqQ", step, start_step, input_dim, next_transmission_step, sequence)
    body = struct.pack(f"<I{len(inputs)}d", len(inputs), *inputs)
    return head + body + policy.encode()


def measurement_bytes(step: int, samples: Sequence[tuple[int, float, int]],
                      transmission_index: int, sequence: int) -> bytes:
    """Canonical bytes of a CGM transmission: its step, (step, glucose, quality) samples and
    counters."""
    head = struct.pack("<qIQI", step, transmission_index, sequence, len(samples))
    return head + b"".join(struct.pack("<qdB", k, g, q) for k, g, q in samples)


def request_bytes(step: int, next_transmission_step: int, sequence: int,
                  acknowledged_sequence: int, tube_lower: Sequence[float] = (),
                  tube_upper: Sequence[float] = (), stamp: tuple[int, int] = (0, 0)) -> bytes:
    """Canonical bytes of a transmission request: its steps and counters, the guard's tube
    (lower and upper bounds, each with its length: :mod:`aps_cgm.guard`) and the stamp
    (sec, nanosec)."""
    lo, hi = list(tube_lower), list(tube_upper)
    return (struct.pack("<qqQQiI", step, next_transmission_step, sequence,
                        acknowledged_sequence, *stamp)
            + struct.pack(f"<I{len(lo)}d", len(lo), *lo)
            + struct.pack(f"<I{len(hi)}d", len(hi), *hi))


def delivery_bytes(step: int, inputs: Sequence[float], source: int, schedule_sequence: int,
                   sequence: int) -> bytes:
    """Canonical bytes of a pump delivery report."""
    return struct.pack(f"<qBQQI{len(inputs)}d", step, source, schedule_sequence, sequence,
                       len(inputs), *inputs)


def announcement_bytes(step: int, meal_minute: int, carbs_g: float, sequence: int) -> bytes:
    """Canonical bytes of a meal announcement."""
    return struct.pack("<qqdQ", step, meal_minute, carbs_g, sequence)


def announcement_content(msg) -> bytes:
    """What a MealAnnouncement's tag signs."""
    return announcement_bytes(msg.step, msg.meal_minute, msg.carbs_g, msg.sequence)


def measurement_content(msg) -> bytes:
    """What a CgmMeasurement's tag signs (any object with its fields)."""
    return measurement_bytes(msg.step, [(s.step, s.glucose_mg_dl, s.quality)
                                        for s in msg.samples],
                             msg.transmission_index, msg.sequence)


def request_content(msg) -> bytes:
    """What a TransmissionRequest's tag signs: every field but the tag."""
    return request_bytes(msg.step, msg.next_transmission_step, msg.sequence,
                         msg.acknowledged_sequence, msg.tube_lower_mg_dl,
                         msg.tube_upper_mg_dl, (msg.stamp.sec, msg.stamp.nanosec))


def delivery_content(msg) -> bytes:
    """What a PumpDelivery's tag signs."""
    return delivery_bytes(msg.step, list(msg.input), msg.source, msg.schedule_sequence,
                          msg.sequence)


def _str_bytes(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def sync_bytes(step: int, node: str, topics: Sequence[str], counts: Sequence[int],
               sequence: int) -> bytes:
    """Canonical bytes of a StepSync (the lockstep barrier, readiness and progress reports)."""
    return (struct.pack("<qQ", step, sequence) + _str_bytes(node)
            + struct.pack("<I", len(topics)) + b"".join(_str_bytes(t) for t in topics)
            + struct.pack(f"<I{len(counts)}Q", len(counts), *counts))


def run_info_bytes(msg) -> bytes:
    """Canonical bytes of a RunInfo (the start signal and the run's description)."""
    return (struct.pack("<QIIIqq", msg.sequence, msg.alpha, msg.state_dim, msg.input_dim,
                        msg.seed, msg.steps)
            + b"".join(_str_bytes(s) for s in (msg.system_name, msg.policy, msg.config_yaml,
                                               msg.scenario_yaml)))


class SyncAuth:
    """Signs this process's StepSyncs and RunInfo and verifies those it receives, with the
    run's sync key (one per run, held by every process of the graph and the harness; a
    process on the machine without it cannot end a run early, release a barrier or change
    a summary).

    Sequence numbers are the publisher's CLOCK_MONOTONIC in ns, made strictly increasing:
    system-wide on Linux, so a node restarted mid-run continues above its earlier syncs and
    above the harness's stand-in for it. A receiver keeps the last sequence accepted per node
    name and refuses one not above it (a replay). ``key`` None: nothing is signed or checked
    (a run without authentication)."""

    def __init__(self, key: bytes | None) -> None:
        self.key = key
        self._last_sent = 0
        self.last: dict[str, int] = {}  # node -> last accepted sequence
        self.rejected = 0

    def next_sequence(self) -> int:
        """A fresh sequence number (monotonic ns, strictly above the previous one)."""
        import time

        self._last_sent = max(self._last_sent + 1, time.monotonic_ns())
        return self._last_sent

    def sign_sync(self, step: int, node: str, topics: Sequence[str],
                  counts: Sequence[int]) -> tuple[int, bytes]:
        """(sequence, tag) for a StepSync of ``node``."""
        seq = self.next_sequence()
        if self.key is None:
            return seq, b""
        return seq, sign(self.key, sync_bytes(step, node, topics, counts, seq))

    def check_sync(self, step: int, node: str, topics: Sequence[str], counts: Sequence[int],
                   sequence: int, tag: bytes) -> bool:
        """Accept a StepSync: a sequence above the node's last one (checked first: a replay
        costs no hashing), then the tag. Counts the refused ones in :attr:`rejected`."""
        if self.key is None:
            return True
        if sequence <= self.last.get(node, 0) or not verify(
                self.key, sync_bytes(step, node, topics, counts, sequence), tag):
            self.rejected += 1
            return False
        self.last[node] = sequence
        return True

    def sign_run_info(self, msg) -> None:
        """Fill a RunInfo's sequence and tag."""
        msg.sequence = self.next_sequence()
        if self.key is not None:
            msg.auth_tag = list(sign(self.key, run_info_bytes(msg)))

    def check_run_info(self, msg) -> bool:
        """Accept a RunInfo only with the harness's tag (counts the refused ones)."""
        if self.key is None:
            return True
        try:
            ok = verify(self.key, run_info_bytes(msg), bytes(msg.auth_tag))
        except (struct.error, ValueError, TypeError, OverflowError):
            ok = False
        self.rejected += not ok
        return ok


class Verifier:
    """Accepts a sender's messages: increasing sequence, fresh step, valid tag.

    ``key`` None: no authentication (tags are not checked; sequence and freshness still are).
    ``window``: largest |message step - receiver step| accepted [steps].
    """

    def __init__(self, key: bytes | None, window: int, last_sequence: int = -1) -> None:
        self.key, self.window, self.last_sequence = key, int(window), int(last_sequence)

    def check(self, content: bytes | Callable[[], bytes], tag: bytes, sequence: int,
              step: int, now: int, commit: bool = True) -> str | None:
        """Why the message must be refused (stale or repeated sequence, outside the freshness
        window, ``unauthenticated``), or None. ``content``: the signed bytes, or a function
        returning them (built only when the cheap checks pass). A None result records the
        sequence unless ``commit`` is False: then the caller checks the content and calls
        :meth:`commit` only if it accepts the message."""
        if sequence <= self.last_sequence:
            return Reason(f"stale or repeated sequence {sequence} (last {self.last_sequence})",
                          "stale_or_repeated")
        if abs(int(step) - int(now)) > self.window:
            return Reason(f"step {step} outside the freshness window of {self.window} "
                          f"steps around {now} (stale or repeated)", "stale_or_repeated")
        if self.key is not None:
            data = content() if callable(content) else content
            if not verify(self.key, data, bytes(tag)):
                return Reason("authentication failed (unauthenticated)", "unauthenticated")
        if commit:
            self.commit(sequence)
        return None

    def commit(self, sequence: int) -> None:
        """Record ``sequence`` as the last accepted one (a message valid in every respect)."""
        self.last_sequence = max(self.last_sequence, int(sequence))


def sign(key: bytes, content: bytes) -> bytes:
    """HMAC-SHA256 tag of ``content``."""
    return hmac.digest(key, content, "sha256")  # one-shot (OpenSSL): no HMAC object per tag


def verify(key: bytes, content: bytes, tag: bytes) -> bool:
    """Constant-time check of a tag."""
    return hmac.compare_digest(sign(key, content), bytes(tag))


def create_key_file(path: str | Path) -> bytes:
    """Write a fresh random key to ``path`` with permissions 0600 and return it."""
    path = Path(path)
    # O_EXCL|O_NOFOLLOW: an existing file, directory or symlink is an error, never followed,
    # truncated or chmod-ed (a planted controller.key -> ~/.bashrc used to get the key).
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC,
                 0o600)
    key = secrets.token_bytes(KEY_BYTES)
    with os.fdopen(fd, "wb") as f:
        f.write(key.hex().encode())
    return key


def read_key_file(path: str | Path) -> bytes:
    """Read a key file; refuses files readable by group or others, or owned by another user."""
    path = Path(path)
    st = path.stat()
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o077:
        raise PermissionError(f"key file {path} has mode {mode:o}; expected 600")
    if st.st_uid != os.getuid():
        raise PermissionError(f"key file {path} is owned by uid {st.st_uid}, not this user "
                              f"({os.getuid()})")
    try:
        key = bytes.fromhex(path.read_text().strip())
    except (UnicodeDecodeError, ValueError):
        raise ValueError(f"key file {path} does not hold a hex key") from None
    if len(key) < 16:
        raise ValueError(f"key file {path} holds {len(key)} bytes; expected >= 16")
    return key
