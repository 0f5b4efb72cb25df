"""Authentication of insulin schedules: HMAC-SHA256 over the schedule's content.

The tag covers a canonical serialization of every field except the tag itself (struct-packed,
little-endian), so any change to a field invalidates it. The key is per run, read from a key
file the harness creates with mode 0600. (Fast DDS in the PyPI wheels has no DDS Security; on
a full ROS install SROS2 enclaves are the transport-level answer.)
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
import struct
from collections.abc import Sequence
from pathlib import Path

KEY_BYTES = 32


def schedule_bytes(step: int, start_step: int, input_dim: int, inputs: Sequence[float],
                   next_transmission_step: int, sequence: int, policy: str) -> bytes:
    """Canonical bytes of a schedule's content (what the tag signs)."""
    head = struct.pack("<qqIqQ", step, start_step, input_dim, next_transmission_step, sequence)
    body = struct.pack(f"<I{len(inputs)}d", len(inputs), *inputs)
    return head + body + policy.encode()


def sign(key: bytes, content: bytes) -> bytes:
    """HMAC-SHA256 tag of ``content``."""
    return hmac.new(key, content, hashlib.sha256).digest()


def verify(key: bytes, content: bytes, tag: bytes) -> bool:
    """Constant-time check of a tag."""
    return hmac.compare_digest(sign(key, content), bytes(tag))


def create_key_file(path: str | Path) -> bytes:
    """Write a fresh random key to ``path`` with permissions 0600 and return it."""
    path = Path(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    key = secrets.token_bytes(KEY_BYTES)
    with os.fdopen(fd, "wb") as f:
        f.write(key.hex().encode())
    os.chmod(path, 0o600)
    return key


def read_key_file(path: str | Path) -> bytes:
    """Read a key file; refuses files readable by group or others."""
    path = Path(path)
    mode = stat.S_IMODE(path.stat().st_mode)
    if mode & 0o077:
        raise PermissionError(f"key file {path} has mode {mode:o}; expected 600")
    key = bytes.fromhex(path.read_text().strip())
    if len(key) < 16:
        raise ValueError(f"key file {path} holds {len(key)} bytes; expected >= 16")
    return key
