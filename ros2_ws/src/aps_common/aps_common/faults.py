"""Fault plans: what goes wrong in a run, decided deterministically from a seed.

A fault file (``scenarios/faults/*.yaml``)::

    name: loss30
    seed: 3                       # loss draws are a pure function of (seed, link, message)
    policy: loss-tolerant         # optional: the policy the run should use
    links:                        # message loss / delay on the modeled network links
      cgm_to_controller:  {loss: 0.3, drop_steps: [10, 11], delay: {steps: [40], by: 1}}
      controller_to_pump: {loss: 0.3}
      controller_to_cgm:  {loss: 0.3}
    kill:                         # kill a node mid-run, restart it `restart_after` steps later
      - {node: controller, at_step: 100, restart_after: 3}
    disturbance:                  # meals outside W at given steps (added to the scenario)
      - {step: 150, w: [25.0]}
    malformed:                    # messages injected by a separate process
      - {step: 30, kind: nan_measurement}
    rogue: {from_step: 20, every: 4}   # a rogue node publishing schedules on the pump's topic

Loss and delay act at the receiver, as a lossy radio would: the message was sent (and
counted by the lockstep barrier and by bags) but the receiving node never sees it, or sees it
only ``by`` whole steps later. Dropped or delayed messages are faults the summary counts.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .topics import CGM_MEASUREMENT, PUMP_DELIVERY, SCHEDULE, TRANSMISSION_REQUEST

#: The modeled links, by name, and the topic and receiving node of each.
LINKS = {
    "cgm_to_controller": (CGM_MEASUREMENT, "controller"),
    "controller_to_pump": (SCHEDULE, "pump"),
    "controller_to_cgm": (TRANSMISSION_REQUEST, "cgm"),
    "pump_to_controller": (PUMP_DELIVERY, "controller"),
}
NODES_KILLABLE = ("controller", "cgm", "pump", "recorder")
MALFORMED_KINDS = ("nan_measurement", "inf_measurement", "neg_inf_measurement",
                   "glucose_out_of_range", "unordered_samples", "empty_samples", "stale_sequence",
                   "repeated_sequence", "schedule_outside_U", "schedule_past",
                   "schedule_nan", "schedule_wrong_dim")


class FaultError(ValueError):
    """A malformed fault file; ``str()`` names the field."""


@dataclass(frozen=True)
class LinkFaults:
    """Loss and delay of one link."""

    loss: float = 0.0
    drop_steps: frozenset[int] = frozenset()
    delay_steps: frozenset[int] = frozenset()
    delay_by: int = 1


@dataclass(frozen=True)
class FaultPlan:
    """A parsed fault file (an empty plan injects nothing)."""

    name: str = "none"
    seed: int = 0
    policy: str | None = None
    links: dict[str, LinkFaults] = field(default_factory=dict)
    kills: tuple[dict, ...] = ()
    disturbance: tuple[dict, ...] = ()
    malformed: tuple[dict, ...] = ()
    rogue: dict | None = None

    def link_for(self, topic: str, receiver: str) -> str | None:
        """The link name of messages on ``topic`` received by ``receiver``, if modeled."""
        for name, (t, r) in LINKS.items():
            if t == topic and r == receiver:
                return name
        return None

    def action(self, link: str, step: int, sequence: int) -> tuple[str, int]:
        """What happens to one message on ``link``: ``("deliver", 0)``, ``("drop", 0)`` or
        ``("delay", d)``. Deterministic in (seed, link, step, sequence)."""
        lf = self.links.get(link)
        if lf is None:
            return "deliver", 0
        if step in lf.drop_steps:
            return "drop", 0
        if step in lf.delay_steps:
            return "delay", lf.delay_by
        if lf.loss > 0 and _uniform(self.seed, link, step, sequence) < lf.loss:
            return "drop", 0
        return "deliver", 0


def _uniform(seed: int, link: str, step: int, sequence: int) -> float:
    """A uniform number in [0, 1) that depends only on its arguments (not on process state)."""
    h = hashlib.sha256(f"{seed}:{link}:{step}:{sequence}".encode()).digest()
    return int.from_bytes(h[:8], "little") / 2**64


def _int_list(v: object, where: str) -> frozenset[int]:
    if v is None:
        return frozenset()
    if not isinstance(v, list) or not all(isinstance(x, int) and not isinstance(x, bool)
                                          for x in v):
        raise FaultError(f"{where}: must be a list of integer steps")
    return frozenset(v)


def parse_fault_plan(doc: object) -> FaultPlan:
    """Validate a fault document (the YAML mapping) into a :class:`FaultPlan`."""
    if doc is None:
        return FaultPlan()
    if not isinstance(doc, dict):
        raise FaultError("<top>: the fault file must be a mapping")
    seed = doc.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise FaultError("seed: must be an integer")
    links = {}
    for name, spec in (doc.get("links") or {}).items():
        if name not in LINKS:
            raise FaultError(f"links.{name}: unknown link (known: {', '.join(LINKS)})")
        if not isinstance(spec, dict):
            raise FaultError(f"links.{name}: must be a mapping")
        loss = spec.get("loss", 0.0)
        if isinstance(loss, bool) or not isinstance(loss, (int, float)) or not 0 <= loss <= 1:
            raise FaultError(f"links.{name}.loss: must be a probability in [0, 1]")
        delay = spec.get("delay") or {}
        by = delay.get("by", 1)
        if not isinstance(by, int) or by < 1:
            raise FaultError(f"links.{name}.delay.by: must be an integer >= 1")
        links[name] = LinkFaults(float(loss), _int_list(spec.get("drop_steps"),
                                                         f"links.{name}.drop_steps"),
                                 _int_list(delay.get("steps"), f"links.{name}.delay.steps"), by)
    kills = []
    for i, k in enumerate(doc.get("kill") or []):
        if not isinstance(k, dict) or k.get("node") not in NODES_KILLABLE:
            raise FaultError(f"kill[{i}].node: must be one of {', '.join(NODES_KILLABLE)}")
        if not isinstance(k.get("at_step"), int) or k["at_step"] < 1:
            raise FaultError(f"kill[{i}].at_step: must be an integer >= 1")
        if not isinstance(k.get("restart_after", 0), int) or k.get("restart_after", 0) < 0:
            raise FaultError(f"kill[{i}].restart_after: must be an integer >= 0")
        kills.append(dict(k))
    dist = []
    for i, d in enumerate(doc.get("disturbance") or []):
        if not isinstance(d, dict) or not isinstance(d.get("step"), int) or not isinstance(
                d.get("w"), list):
            raise FaultError(f"disturbance[{i}]: needs an integer step and a list w")
        dist.append(dict(d))
    mal = []
    for i, m in enumerate(doc.get("malformed") or []):
        if not isinstance(m, dict) or m.get("kind") not in MALFORMED_KINDS:
            raise FaultError(f"malformed[{i}].kind: must be one of {', '.join(MALFORMED_KINDS)}")
        if not isinstance(m.get("step"), int) or m["step"] < 1:
            raise FaultError(f"malformed[{i}].step: must be an integer >= 1")
        mal.append(dict(m))
    rogue = doc.get("rogue")
    if rogue is not None and (not isinstance(rogue, dict)
                              or not isinstance(rogue.get("from_step", 0), int)
                              or not isinstance(rogue.get("every", 1), int)
                              or rogue.get("every", 1) < 1):
        raise FaultError("rogue: must be {from_step: int, every: int >= 1}")
    policy = doc.get("policy")
    if policy is not None and not isinstance(policy, str):
        raise FaultError("policy: must be a string")
    return FaultPlan(str(doc.get("name", "faults")), seed, policy, links, tuple(kills),
                     tuple(dist), tuple(mal), rogue)


def load_fault_plan(path: str | Path | None) -> FaultPlan:
    """Read a fault file; an empty path gives the empty plan."""
    if not path:
        return FaultPlan()
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise FaultError(f"{path}: cannot read ({exc.strerror})") from None
    except yaml.YAMLError:
        raise FaultError(f"{path}: not valid YAML") from None
    try:
        return parse_fault_plan(doc)
    except FaultError as exc:
        raise FaultError(f"{path}: {exc}") from None
