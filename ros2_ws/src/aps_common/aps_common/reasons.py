"""Why a message was refused, as a code the monitor counts and a text people read.

A refusal (an authentication or freshness check, an unreadable or implausible message) is a
:class:`Reason`: a ``str`` (the text, as every log line and ``SafetyEvent.reason`` shows it)
that carries its ``code``, the name of one of ``SafetyEvent``'s ``CODE_*`` constants in lower
case (``"stale_or_repeated"`` is ``SafetyEvent.CODE_STALE_OR_REPEATED``). The code is set
where the refusal is decided (:mod:`aps_common.auth`, :mod:`aps_controller.observer`,
:mod:`aps_pump.buffer`, :mod:`aps_cgm.sensor`, the nodes), travels in ``SafetyEvent.code``,
and the monitor counts ``rejected_messages`` by it (never by the text). Plain Python.
"""

from __future__ import annotations

from typing import Self

#: The codes a refusal can have (``SafetyEvent.CODE_<NAME>``), as ``rejected_messages`` of
#: the run's summary counts them.
REJECT_CODES = ("unauthenticated", "non_finite", "glucose_out_of_range", "no_samples",
                "samples_out_of_order", "conflicting_sample", "wrong_last_sample",
                "stale_or_repeated", "past_start", "outside_U", "wrong_input_dim", "late",
                "unexpected_ack", "malformed", "node_not_active", "other")
#: The code of an INPUT_CLIPPED event that held a bolus to the patient's limits.
BOLUS_LIMITED = "bolus_limited"


class Reason(str):
    """A refusal's text with its code (a ``SafetyEvent.CODE_*`` name, lower case)."""

    code: str

    def __new__(cls, text: str, code: str) -> Self:
        r = super().__new__(cls, text)
        r.code = code
        return r

    def __reduce__(self) -> tuple:
        return Reason, (str(self), self.code)


def code_of(reason: str | None) -> str:
    """The code of ``reason`` (``other`` for a plain string: a refusal nobody coded)."""
    return getattr(reason, "code", "other")


def prefixed(prefix: str, reason: str) -> Reason:
    """``"<prefix>: <reason>"`` with the code of ``reason``: the node's event text for a
    refusal its logic decided (``measurement rejected: stale or repeated ...``)."""
    return Reason(f"{prefix}: {reason}", code_of(reason))


def event_code(reason: str, msg_type: type) -> int:
    """The ``SafetyEvent.code`` of ``reason`` (``msg_type`` is ``aps_msgs.msg.SafetyEvent``):
    CODE_NONE for an uncoded text (events that are not refusals)."""
    code = getattr(reason, "code", None)
    return msg_type.CODE_NONE if code is None else getattr(msg_type, "CODE_" + code.upper())


def code_names(msg_type: type) -> dict[int, str]:
    """``SafetyEvent.code`` value -> its name (:data:`REJECT_CODES`, :data:`BOLUS_LIMITED`)."""
    return {getattr(msg_type, "CODE_" + n.upper()): n for n in (*REJECT_CODES, BOLUS_LIMITED)}
