"""Message definitions and type hashes for bag schemas, from the installed interface files.

rosbag2 stores, per type, the *complete* ``ros2msg`` definition: the type's own ``.msg`` text,
then every type it depends on (recursively), each preceded by a line of 80 ``=`` and a line
``MSG: pkg/Type`` -- the short name, without ``msg/``, as rosbag2 writes it (compare
``../shared/fixtures/rosbag2/talker``: ``MSG: builtin_interfaces/Time``); Foxglove's
``@foxglove/rosmsg`` resolves a field ``std_msgs/Header header`` only against a section named
``std_msgs/Header`` and fails on ``std_msgs/msg/Header``. The ``.msg`` texts and
the RIHS01 type hashes come from the interface packages' share directories
(``<prefix>/share/<pkg>/msg/<Type>.msg`` and ``<Type>.json``, written by rosidl); types not
installed fall back to the rosbags type store (standard ROS 2 types only).
"""

from __future__ import annotations

import importlib
import json
import os
import sys
from functools import cache
from pathlib import Path

PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring", "duration", "time"})
DELIMITER = "=" * 80


def normalize(msgtype: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``."""
    parts = msgtype.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3:
        return msgtype.strip()
    raise ValueError(f"not a message type name: {msgtype!r}")


def short_name(msgtype: str) -> str:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``pkg/Type`` (the name in a ``MSG:`` line)."""
    pkg, _, name = normalize(msgtype).split("/")
    return f"{pkg}/{name}"


def share_dirs() -> list[Path]:
    """Share directories searched for interface files (AMENT_PREFIX_PATH, then this prefix)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [sys.prefix]
    out: list[Path] = []
    for p in prefixes:
        d = Path(p) / "share"
        if d.is_dir() and d not in out:
            out.append(d)
    return out


def interface_file(msgtype: str, suffix: str) -> Path | None:
    """The installed ``<Type><suffix>`` file of ``msgtype`` (``.msg`` or ``.json``), if any."""
    pkg, kind, name = normalize(msgtype).split("/")
    for d in share_dirs():
        f = d / pkg / kind / f"{name}{suffix}"
        if f.is_file():
            return f
    return None


def field_types(text: str, pkg: str) -> list[str]:
    """The non-primitive field types of a ``.msg`` text, as ``pkg/msg/Type``, in order."""
    out: list[str] = []
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#") or line == "---":
            continue
        tokens = line.split(None, 2)
        if len(tokens) < 2 or "=" in tokens[1]:  # constants are primitive
            continue
        t = tokens[0].split("[", 1)[0].split("<=", 1)[0]
        if t in PRIMITIVES:
            continue
        if t == "Header":
            t = "std_msgs/msg/Header"
        elif "/" in t:
            t = normalize(t)
        else:
            t = f"{pkg}/msg/{t}"
        if t not in out:
            out.append(t)
    return out


@cache
def msg_text(msgtype: str) -> str | None:
    """The installed ``.msg`` text of ``msgtype`` (None if not installed)."""
    f = interface_file(msgtype, ".msg")
    return f.read_text() if f is not None else None


@cache
def message_definition(msgtype: str) -> str:
    """The complete ``ros2msg`` definition of ``msgtype`` (its text, then its dependencies).

    Raises KeyError if neither the installed files nor the rosbags type store know the type.
    """
    msgtype = normalize(msgtype)
    own = msg_text(msgtype)
    if own is None:
        return _rosbags_definition(msgtype)
    parts = [own]
    seen = {msgtype}
    queue = field_types(own, msgtype.split("/")[0])
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = msg_text(dep)
        if text is None:  # a dependency only the type store knows: take its generated text
            text = _rosbags_definition(dep).split(f"\n{DELIMITER}\n", 1)[0]
        parts.append(f"{DELIMITER}\nMSG: {short_name(dep)}\n{text}")
        queue.extend(field_types(text, dep.split("/")[0]))
    return "".join(p if p.endswith("\n") else p + "\n" for p in parts)


@cache
def type_hash(msgtype: str) -> str:
    """The RIHS01 type description hash of ``msgtype`` (rosidl's, else computed by rosbags)."""
    msgtype = normalize(msgtype)
    f = interface_file(msgtype, ".json")
    if f is not None:
        for entry in json.loads(f.read_text()).get("type_hashes", []):
            if entry.get("type_name") == msgtype:
                return str(entry["hash_string"])
    return rosbags_type_hash(msgtype, message_definition(msgtype))


def rosbags_type_hash(msgtype: str, definition: str) -> str:
    """RIHS01 of ``msgtype`` computed by rosbags from a complete ``ros2msg`` definition."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(_types_from_definition(msgtype, definition, get_types_from_msg))
    return store.hash_rihs01(normalize(msgtype))


def _types_from_definition(msgtype: str, definition: str, parse) -> dict:
    types: dict = {}
    chunks = definition.split(f"{DELIMITER}\n")
    types.update(parse(chunks[0], normalize(msgtype)))
    for chunk in chunks[1:]:
        head, _, body = chunk.partition("\n")
        name = head.removeprefix("MSG:").strip()
        types.update(parse(body, normalize(name)))
    return types


def _rosbags_definition(msgtype: str) -> str:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    if msgtype not in store.fielddefs:
        raise KeyError(f"unknown message type {msgtype}: no {msgtype}.msg installed in "
                       f"{', '.join(map(str, share_dirs()))}")
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text


def message_class(msgtype: str) -> type:
    """The Python class of an installed message type (for publishers)."""
    pkg, kind, name = normalize(msgtype).split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
