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
    stall:                        # a node stuck in a computation that never ends (a busy loop
      - {node: cgm, at_step: 3}   # on its main thread) once it has announced that step
    slow_release:                 # a managed node that takes `seconds` to release its
      - {node: pump, seconds: 2.5}  # endpoints after its lifecycle cleanup (a loaded DDS)
    disturbance:                  # meals outside W at given steps (added to the scenario)
      - {step: 150, w: [25.0]}
    malformed:                    # messages injected by a separate process
      - {step: 30, kind: nan_measurement}
    rogue: {from_step: 20, every: 4}   # a rogue node publishing schedules on the pump's topic
                                       # (kind: schedule | cgm | sleep | replay | meal |
                                       # sync | flood; delay for replay, sleep_steps for
                                       # sleep, carbs_g for meal, burst for sync, rate_hz
                                       # and duration_s for flood)

Loss and delay act at the receiver, as a lossy radio would: the message was sent (and
counted by the lockstep barrier and by bags) but the receiving node never sees it, or sees it
only ``by`` whole steps later. Dropped or delayed messages are faults the summary counts.

A stalled node never gets to its next step: it stands for a computation that does not end (a
solver that does not converge), which the node's stop path must cut (aps_common.node_main: a
signal ends it within its grace period) and the harness reports as a stalled run. It is how
the tests make a run's nodes spin (tests/test_no_orphans.py).

A slow release stands for a DDS that takes seconds to destroy a node's endpoints (seen on a
loaded machine when peers change at the same moment): whoever stops the graph after the last
cleanup must wait until the endpoints are gone, or it signals a node still inside the
destruction (aps_bringup.lifecycle.Supervisor: a cleanup counts as done once the node answers
again; tests/test_lifecycle.py).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from .topics import CGM_MEASUREMENT, PUMP_DELIVERY, SCHEDULE, TRANSMISSION_REQUEST

#: The modeled links, by name, and the topic and receiving node of each.
LINKS = {
    "cgm_to_controller": (CGM_MEASUREMENT, "controller"),
    "controller_to_pump": (SCHEDULE, "pump"),
    "controller_to_cgm": (TRANSMISSION_REQUEST, "cgm"),
    "pump_to_controller": (PUMP_DELIVERY, "controller"),
}
NODES_KILLABLE = ("controller", "cgm", "pump", "recorder")
NODES_STALLABLE = ("plant", "cgm", "controller", "pump")
NODES_MANAGED = ("pump", "controller")
#: Longest injected slow release [s].
MAX_RELEASE_S = 60.0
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
    stalls: tuple[dict, ...] = ()
    slow_releases: tuple[dict, ...] = ()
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

    def release_delay_s(self, node: str) -> float:
        """How long ``node``'s endpoint destruction is made to take [s] (0: no fault)."""
        return sum(r["seconds"] for r in self.slow_releases if r["node"] == node)


def injector_roles(plan: FaultPlan) -> list[str]:
    """The fault-injection processes a plan needs (``injector``, ``rogue``)."""
    return (["injector"] if plan.malformed else []) + (["rogue"] if plan.rogue else [])


def _uniform(seed: int, link: str, step: int, sequence: int) -> float:
    """A uniform number in [0, 1) that depends only on its arguments (not on process state)."""
    h = hashlib.sha256(f"{seed}:{link}:{step}:{sequence}".encode()).digest()
    return int.from_bytes(h[:8], "little") / 2**64


#: The keys each part of a fault file may have: anything else is a typo that would silently
#: inject nothing (``link:`` for ``links:``), so it is refused.
TOP_KEYS = ("name", "seed", "policy", "links", "kill", "stall", "slow_release", "disturbance",
            "malformed", "rogue")
LINK_KEYS = ("loss", "drop_steps", "delay")
DELAY_KEYS = ("steps", "by")
KILL_KEYS = ("node", "at_step", "restart_after")
STALL_KEYS = ("node", "at_step")
SLOW_RELEASE_KEYS = ("node", "seconds")
DISTURBANCE_KEYS = ("step", "w")
MALFORMED_KEYS = ("step", "kind")
ROGUE_KEYS = ("from_step", "every", "kind", "delay", "sleep_steps", "carbs_g", "burst",
              "rate_hz", "duration_s")
ROGUE_KINDS = ("schedule", "cgm", "sleep", "replay", "meal", "sync", "flood")
#: Bounds of the rogue's flood (kind flood: messages per second on each topic, seconds) and
#: of its forged StepSyncs per step (kind sync: burst).
MAX_FLOOD_HZ, MAX_FLOOD_S, MAX_BURST = 100000.0, 3600.0, 10000


#: Every integer of a fault file (steps, seeds, counts) is within +-MAX_INT (a seed numpy
#: takes; a step count far beyond any run), every number within +-MAX_VALUE (disturbance
#: units): a 400-digit integer or 1e308 is refused at load, never overflowed later.
MAX_INT = 2**32 - 1
MAX_VALUE = 1e6


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and -MAX_INT <= v <= MAX_INT


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) <= MAX_VALUE


def _mapping(v: object, where: str, keys: tuple[str, ...]) -> dict:
    """``v`` as a mapping with only ``keys`` (one-line FaultError otherwise)."""
    if not isinstance(v, dict):
        raise FaultError(f"{where}: must be a mapping")
    unknown = [str(k) for k in v if k not in keys]
    if unknown:
        name = unknown[0] if where == "<top>" else f"{where}.{unknown[0]}"
        raise FaultError(f"{name}: unknown key (known: {', '.join(keys)})")
    return v


def _list(v: object, where: str) -> list:
    """``v`` as a list (None: empty)."""
    if v is None:
        return []
    if not isinstance(v, list):
        raise FaultError(f"{where}: must be a list")
    return v


def _int_list(v: object, where: str) -> frozenset[int]:
    if v is None:
        return frozenset()
    if not isinstance(v, list) or not all(_is_int(x) and x >= 0 for x in v):
        raise FaultError(f"{where}: must be a list of integer steps >= 0")
    return frozenset(v)


def parse_fault_plan(doc: object) -> FaultPlan:
    """Validate a fault document (the YAML mapping) into a :class:`FaultPlan`."""
    if doc is None:
        return FaultPlan()
    if not isinstance(doc, dict):
        raise FaultError("<top>: the fault file must be a mapping")
    _mapping(doc, "<top>", TOP_KEYS)
    seed = doc.get("seed", 0)
    if not _is_int(seed) or seed < 0:
        raise FaultError(f"seed: must be an integer in [0, {MAX_INT}]")
    if not isinstance(doc.get("name", "faults"), str):
        raise FaultError("name: must be a string")
    links = {}
    for name, spec in _mapping(doc.get("links") or {}, "links", tuple(LINKS)).items():
        spec = _mapping(spec, f"links.{name}", LINK_KEYS)
        loss = spec.get("loss", 0.0)
        if not _is_number(loss) or not 0 <= loss <= 1:
            raise FaultError(f"links.{name}.loss: must be a probability in [0, 1]")
        delay = _mapping(spec.get("delay") or {}, f"links.{name}.delay", DELAY_KEYS)
        by = delay.get("by", 1)
        if not _is_int(by) or by < 1:
            raise FaultError(f"links.{name}.delay.by: must be an integer >= 1")
        links[name] = LinkFaults(float(loss), _int_list(spec.get("drop_steps"),
                                                         f"links.{name}.drop_steps"),
                                 _int_list(delay.get("steps"), f"links.{name}.delay.steps"), by)
    kills = []
    for i, k in enumerate(_list(doc.get("kill"), "kill")):
        k = _node_entry(k, f"kill[{i}]", KILL_KEYS, NODES_KILLABLE)
        if not _is_int(k.get("at_step")) or k["at_step"] < 1:
            raise FaultError(f"kill[{i}].at_step: must be an integer >= 1")
        if not _is_int(k.get("restart_after", 0)) or k.get("restart_after", 0) < 0:
            raise FaultError(f"kill[{i}].restart_after: must be an integer >= 0")
        kills.append(k)
    stalls = []
    for i, k in enumerate(_list(doc.get("stall"), "stall")):
        k = _node_entry(k, f"stall[{i}]", STALL_KEYS, NODES_STALLABLE)
        if not _is_int(k.get("at_step")) or k["at_step"] < 0:
            raise FaultError(f"stall[{i}].at_step: must be an integer >= 0")
        stalls.append(k)
    releases = []
    for i, k in enumerate(_list(doc.get("slow_release"), "slow_release")):
        k = _node_entry(k, f"slow_release[{i}]", SLOW_RELEASE_KEYS, NODES_MANAGED)
        v = k.get("seconds")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= MAX_RELEASE_S:
            raise FaultError(f"slow_release[{i}].seconds: must be a number in "
                             f"(0, {MAX_RELEASE_S:g}]")
        releases.append(k)
    dist = []
    for i, d in enumerate(_list(doc.get("disturbance"), "disturbance")):
        d = _mapping(d, f"disturbance[{i}]", DISTURBANCE_KEYS)
        if not _is_int(d.get("step")) or d["step"] < 0:
            raise FaultError(f"disturbance[{i}].step: must be an integer >= 0")
        w = d.get("w")
        if not isinstance(w, list) or not w or not all(_is_number(v) for v in w):
            raise FaultError(f"disturbance[{i}].w: must be a non-empty list of numbers in "
                             f"[-{MAX_VALUE:g}, {MAX_VALUE:g}]")
        dist.append(dict(d))
    mal = []
    for i, m in enumerate(_list(doc.get("malformed"), "malformed")):
        m = _mapping(m, f"malformed[{i}]", MALFORMED_KEYS)
        if m.get("kind") not in MALFORMED_KINDS:
            raise FaultError(f"malformed[{i}].kind: must be one of {', '.join(MALFORMED_KINDS)}")
        if not _is_int(m.get("step")) or m["step"] < 1:
            raise FaultError(f"malformed[{i}].step: must be an integer >= 1")
        mal.append(dict(m))
    rogue = doc.get("rogue")
    if rogue is not None:
        _mapping(rogue, "rogue", ROGUE_KEYS)
        if (not _is_int(rogue.get("from_step", 0)) or rogue.get("from_step", 0) < 0
                or not _is_int(rogue.get("every", 1)) or rogue.get("every", 1) < 1):
            raise FaultError("rogue: must be {from_step: int >= 0, every: int >= 1}")
        if rogue.get("kind", "schedule") not in ROGUE_KINDS:
            raise FaultError(f"rogue.kind: must be one of {', '.join(ROGUE_KINDS)}")
        for k in ("delay", "sleep_steps", "carbs_g", "burst"):
            if k in rogue and (not _is_int(rogue[k]) or rogue[k] < 1):
                raise FaultError(f"rogue.{k}: must be an integer >= 1")
        if rogue.get("burst", 1) > MAX_BURST:
            raise FaultError(f"rogue.burst: must be in [1, {MAX_BURST}]")
        for k, hi in (("rate_hz", MAX_FLOOD_HZ), ("duration_s", MAX_FLOOD_S)):
            v = rogue.get(k, 1.0)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= hi:
                raise FaultError(f"rogue.{k}: must be a number in (0, {hi:g}]")
    policy = doc.get("policy")
    if policy is not None and not isinstance(policy, str):
        raise FaultError("policy: must be a string")
    return FaultPlan(str(doc.get("name", "faults")), seed, policy, links, tuple(kills),
                     tuple(stalls), tuple(releases), tuple(dist), tuple(mal), rogue)


def _node_entry(entry: object, where: str, keys: tuple[str, ...],
                nodes: tuple[str, ...]) -> dict:
    """One ``{node: ..., ...}`` entry of a fault list: only ``keys``, a node of ``nodes``."""
    k = _mapping(entry, where, keys)
    if k.get("node") not in nodes:
        raise FaultError(f"{where}.node: must be one of {', '.join(nodes)}")
    return dict(k)


def check_plan_for_run(plan: FaultPlan, steps: int, disturbance_dim: int) -> None:
    """Refuse a plan that cannot act on a run of ``steps`` steps of a system with
    ``disturbance_dim`` disturbances: a kill, meal or malformed message after the run's last
    step would silently inject nothing, and a meal of the wrong length crashes the plant."""
    for i, k in enumerate(plan.kills):
        if k["at_step"] >= steps:
            raise FaultError(f"kill[{i}].at_step: {k['at_step']} is not before the run's last "
                             f"step ({steps})")
    for i, k in enumerate(plan.stalls):
        if k["at_step"] >= steps:
            raise FaultError(f"stall[{i}].at_step: {k['at_step']} is not before the run's "
                             f"last step ({steps})")
    for i, d in enumerate(plan.disturbance):
        if d["step"] >= steps:
            raise FaultError(f"disturbance[{i}].step: {d['step']} is not before the run's "
                             f"last step ({steps})")
        if len(d["w"]) != disturbance_dim:
            raise FaultError(f"disturbance[{i}].w: has {len(d['w'])} entries, the system has "
                             f"{disturbance_dim} disturbances")
    for i, m in enumerate(plan.malformed):
        if m["step"] > steps:
            raise FaultError(f"malformed[{i}].step: {m['step']} is after the run's last step "
                             f"({steps})")
    for name, lf in plan.links.items():
        for what, at in (("drop_steps", lf.drop_steps), ("delay.steps", lf.delay_steps)):
            late = sorted(t for t in at if t >= steps)
            if late:
                raise FaultError(f"links.{name}.{what}: step {late[0]} is not before the run's "
                                 f"last step ({steps})")
    if plan.rogue is not None and plan.rogue.get("from_step", 0) >= steps:
        raise FaultError(f"rogue.from_step: {plan.rogue['from_step']} is not before the run's "
                         f"last step ({steps})")


def load_fault_plan(path: str | Path | None) -> FaultPlan:
    """Read a fault file; an empty path gives the empty plan."""
    if not path:
        return FaultPlan()
    from aps_offline.system import ConfigError, read_yaml

    try:  # the one YAML reader: size and alias limits, non-UTF-8 files named as such
        doc, _, _ = read_yaml(path)
    except ConfigError as exc:
        raise FaultError(f"fault file {exc}") from None
    try:
        return parse_fault_plan(doc)
    except FaultError as exc:
        raise FaultError(f"fault file {path}: {exc}") from None
