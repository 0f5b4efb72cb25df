"""The leading fields the scene needs, read straight from a message's CDR bytes.

PlantState, StateEstimate and CgmMeasurement all begin ``builtin_interfaces/Time stamp,
int64 step`` and the first two continue with ``float64[] state``. The bridge forwards every
message as bytes; deserializing a whole PlantState into a Python message only to read three
numbers of it was its largest cost per step. Layout (XCDR1, as rmw_fastrtps writes it): a
4-byte encapsulation header (``00 01``: little-endian, ``00 00``: big-endian), then, with
offsets from the end of the header, stamp at 0 (int32 sec, uint32 nanosec), step at 8 (int64,
8-aligned), the sequence length at 16 (uint32) and its doubles from 24 (8-aligned).
"""

from __future__ import annotations

import struct

_HEADER = 4


def _endian(data: bytes) -> str | None:
    if len(data) < _HEADER or data[0] != 0 or data[1] not in (0, 1):
        return None  # not plain CDR: let the caller deserialize
    return "<" if data[1] == 1 else ">"


def leading_step(data: bytes) -> int | None:
    """The ``step`` after the leading stamp; None if ``data`` is too short or not CDR."""
    e = _endian(data)
    if e is None or len(data) < _HEADER + 16:
        return None
    return struct.unpack_from(e + "q", data, _HEADER + 8)[0]


def leading_state(data: bytes, k: int = 3) -> tuple[int, list[float]] | None:
    """``(step, state[:k])`` of a message laid out stamp, step, float64[] state; None if
    ``data`` is too short for what its sequence length announces, or not CDR."""
    step = leading_step(data)
    if step is None or len(data) < _HEADER + 20:
        return None
    e = _endian(data)
    n = struct.unpack_from(e + "I", data, _HEADER + 16)[0]
    take = min(n, k)
    if len(data) < _HEADER + 24 + 8 * n:
        return None
    return step, list(struct.unpack_from(f"{e}{take}d", data, _HEADER + 24))
