"""Parameter declaration and validation shared by the nodes.

A node declares every parameter with a default, reads them into a plain dict and validates
them with plain functions; a bad value raises :class:`ParamError`, which
:func:`aps_common.node_main.run_node` turns into one log line and exit code 2.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: The longest run the harness accepts: 10 years of 5-minute steps (the plant draws its whole
#: disturbance sequence up front, 8 bytes per step and disturbance).
MAX_STEPS = 10 * 365 * 288


class ParamError(ValueError):
    """A bad parameter value; ``str()`` names the parameter and the problem."""

    def __init__(self, name: str, problem: str) -> None:
        super().__init__(f"parameter '{name}': {problem}")


#: What ``ros2 param describe`` says of a parameter that only takes effect at start.
READ_ONLY_NOTE = "read at start-up only (read-only: restart the node to change it)"


def declare(node: Any, defaults: dict[str, Any],
            changeable: dict[str, Callable[[Any], str | None]] | None = None) -> dict[str, Any]:
    """Declare ``defaults`` on ``node`` and return the values actually set.

    As ROS users expect of a node:

    - An integer given for a parameter whose default is a float (``-p rate:=600``,
      ``rate: 600`` in a parameter file) is that float: rclpy would refuse the declaration
      with InvalidParameterTypeException. Any other type mismatch is a :class:`ParamError`
      (one line, exit 2), never a traceback.
    - Every parameter is read-only (``ParameterDescriptor(read_only=True)``: ``ros2 param
      set`` is refused, as for ROS's own nodes), except those in ``changeable``: name ->
      ``apply(value)``, called from the node's set-parameters callback, which applies a new
      value and returns None, or refuses it with the reason (the set then fails with it).
    """
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.exceptions import InvalidParameterTypeException
    from rclpy.parameter import Parameter

    changeable = changeable or {}
    # The values given on the command line or in a parameter file (rclpy keeps them there
    # until the parameter is declared; the recorder reads them the same way).
    overrides = getattr(node, "_parameter_overrides", {})
    for name, value in defaults.items():
        ro = name not in changeable
        desc = ParameterDescriptor(name=name, read_only=ro,
                                   description=READ_ONLY_NOTE if ro else "changeable at run time")
        given = overrides.get(name)
        if (isinstance(value, float) and given is not None
                and given.type_ == Parameter.Type.INTEGER):
            node.declare_parameter(name, float(given.value), desc, ignore_override=True)
            continue
        try:
            node.declare_parameter(name, value, desc)
        except InvalidParameterTypeException:
            got = given.value if given is not None else "?"
            raise ParamError(name, f"must be {_type_name(value)}, got {got!r} "
                             f"({given.type_.name.lower() if given is not None else '?'})"
                             ) from None
    if changeable:
        node.add_on_set_parameters_callback(_set_callback(changeable))
    return {name: node.get_parameter(name).value for name in defaults}


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "true or false"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    return f"a {type(value).__name__}"


def _set_callback(changeable: dict[str, Callable[[Any], str | None]]):
    """The set-parameters callback of :func:`declare`: validates and applies the changeable
    parameters (read-only ones never get here: rclpy refuses them first)."""
    from rcl_interfaces.msg import SetParametersResult

    def cb(params: list) -> SetParametersResult:
        for prm in params:
            apply = changeable.get(prm.name)
            if apply is None:
                continue
            reason = apply(prm.value)
            if reason is not None:
                return SetParametersResult(successful=False,
                                           reason=f"parameter '{prm.name}': {reason}")
        return SetParametersResult(successful=True)
    return cb


def require_choice(params: dict, name: str, choices: tuple[str, ...]) -> str:
    """The value of ``name`` if it is one of ``choices``."""
    v = params[name]
    if v not in choices:
        raise ParamError(name, f"must be one of {', '.join(choices)}, got {v!r}")
    return v


def require_file(params: dict, name: str) -> Path:
    """The value of ``name`` as a path to an existing file."""
    v = params[name]
    if not isinstance(v, str) or not v:
        raise ParamError(name, "must be a file path")
    p = Path(v)
    if not p.is_file():
        raise ParamError(name, f"no such file: {v}")
    return p


def require_int(params: dict, name: str, minimum: int | None = None) -> int:
    """The value of ``name`` as an int ``>= minimum``."""
    v = params[name]
    if isinstance(v, bool) or not isinstance(v, int):
        raise ParamError(name, f"must be an integer, got {v!r}")
    if minimum is not None and v < minimum:
        raise ParamError(name, f"must be >= {minimum}, got {v}")
    return v


def require_float(params: dict, name: str, minimum: float | None = None,
                  positive: bool = False) -> float:
    """The value of ``name`` as a finite float (``> 0`` if ``positive``)."""
    v = params[name]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParamError(name, f"must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise ParamError(name, f"must be > 0, got {v}")
    if minimum is not None and v < minimum:
        raise ParamError(name, f"must be >= {minimum}, got {v}")
    return float(v)


def require_key_file(params: dict, name: str) -> bytes | None:
    """The authentication key in the file ``name`` names (None when the value is empty)."""
    if not params[name]:
        return None
    path = require_file(params, name)
    from .auth import read_key_file

    try:
        return read_key_file(path)
    except (OSError, ValueError) as exc:
        raise ParamError(name, str(exc)) from None


def require_peer_keys(params: dict, name: str, peers: tuple[str, ...],
                      authenticated: bool) -> dict[str, bytes | None]:
    """The verification keys of the senders a node listens to, from ``name``:
    ``"node=path,node=path"``. Every peer in ``peers`` needs one when the run is
    ``authenticated`` (the node has its own key); otherwise all are None."""
    text = params[name]
    if not isinstance(text, str):
        raise ParamError(name, "must be a string 'node=path,...'")
    if not authenticated:
        if text.strip():
            raise ParamError(name, "peer keys without the node's own auth_key_file")
        return dict.fromkeys(peers)
    given: dict[str, str] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        node, sep, path = part.partition("=")
        if not sep or not path:
            raise ParamError(name, f"{part!r} is not node=path")
        given[node.strip()] = path.strip()
    missing = [n for n in peers if n not in given]
    if missing:
        raise ParamError(name, f"no key for {', '.join(missing)} (authenticated run)")
    from .auth import read_key_file

    out: dict[str, bytes | None] = {}
    for n in peers:
        try:
            out[n] = read_key_file(given[n])
        except (OSError, ValueError) as exc:
            raise ParamError(name, str(exc)) from None
    return out
