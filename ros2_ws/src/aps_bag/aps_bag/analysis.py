"""What a run's bag says: transmissions counted from the bag, the run's description, traces.

Everything here is read from the bag alone (decoded with the schemas stored in it), so it
works on any machine with the bag, without the run's other outputs.

Two formats of ``/cgm/measurement`` exist: today's (``samples``: the glucose samples of a
transmission, with backfill) and the one recorded before output feedback (one glucose
``glucose_mg_dl`` and the model ``state`` per transmission). Both decode with their own
schema; :func:`samples_of` reads either (an old message is one sample).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aps_offline.schedule import gaps as schedule_gaps
from aps_offline.schedule import reduction_percent, transmissions_periodic

from .bagfile import BagReader

CLOCK = "/clock"
PLANT_STATE = "/plant/state"
CGM_MEASUREMENT = "/cgm/measurement"
SCHEDULE = "/controller/schedule"
PUMP_DELIVERY = "/pump/delivery"
SAFETY_EVENTS = "/safety/events"
RUN_INFO = "/run/info"
SOURCE_FALLBACK = 1


@dataclass
class RunData:
    """The decoded content of a run's bag that the tools use."""

    info: Any = None  # the (last) RunInfo, None if the bag has none
    states: dict[int, Any] = field(default_factory=dict)  # step -> PlantState
    measurements: list[Any] = field(default_factory=list)  # CgmMeasurement, recorded order
    schedules: list[Any] = field(default_factory=list)
    deliveries: dict[int, Any] = field(default_factory=dict)  # step -> PumpDelivery
    events: list[Any] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)


def load_run(bag: str | Path, topics: tuple[str, ...] | None = None) -> RunData:
    """Decode the run's topics (default: all the tools use) from ``bag``."""
    reader = BagReader(bag)
    wanted = topics or (RUN_INFO, PLANT_STATE, CGM_MEASUREMENT, SCHEDULE, PUMP_DELIVERY,
                        SAFETY_EVENTS)
    present = [t for t in wanted if t in reader.topics]
    data = RunData(counts={t: r.count for t, r in reader.topics.items()})
    for m, msg in reader.decoded(present):
        if m.topic == RUN_INFO:
            data.info = msg
        elif m.topic == PLANT_STATE:
            data.states[int(msg.step)] = msg
        elif m.topic == CGM_MEASUREMENT:
            data.measurements.append(msg)
        elif m.topic == SCHEDULE:
            data.schedules.append(msg)
        elif m.topic == PUMP_DELIVERY:
            data.deliveries[int(msg.step)] = msg
        elif m.topic == SAFETY_EVENTS:
            data.events.append(msg)
    return data


def measurement_format(msg: Any) -> str:
    """``samples`` (glucose samples with backfill) or ``state`` (older bags)."""
    return "samples" if hasattr(msg, "samples") else "state"


def samples_of(msg: Any) -> list[tuple[int, float]]:
    """(step, glucose mg/dL) of a transmission's samples, whichever format it has."""
    if hasattr(msg, "samples"):
        return [(int(s.step), float(s.glucose_mg_dl)) for s in msg.samples]
    return [(int(msg.step), float(msg.glucose_mg_dl))]


def count(bag: str | Path, data: RunData | None = None) -> dict[str, Any]:
    """CGM transmissions in the bag against a periodic scheme over the same steps.

    ``steps`` (the steps the run covers) and ``alpha`` come from the recorded RunInfo; a bag
    without one falls back to the plant's last recorded step (steps) and leaves alpha None.
    Gaps are the differences between consecutive transmission steps, as in the run summary.
    """
    if data is None:
        data = load_run(bag, (RUN_INFO, CGM_MEASUREMENT, PLANT_STATE))
    tx = [int(m.step) for m in data.measurements]
    info = data.info
    if info is not None:
        steps, alpha = int(info.steps), int(info.alpha)
    else:
        steps = max(data.states) if data.states else (tx[-1] + 1 if tx else 0)
        alpha = None
    g = schedule_gaps(tx)
    max_gap = max(g) if g else None
    n_samples = [len(samples_of(m)) for m in data.measurements]
    return {
        "bag": str(bag),
        "system": getattr(info, "system_name", None),
        "policy": getattr(info, "policy", None),
        "transmissions": len(tx),
        "steps": steps,
        "periodic_transmissions": transmissions_periodic(steps) if steps else 0,
        "reduction_percent": round(reduction_percent(len(tx), steps), 4) if steps else None,
        "alpha": alpha,
        "first_transmission_step": tx[0] if tx else None,
        "min_gap": min(g) if g else None,
        "max_gap": max_gap,
        "gaps": g,
        "gap_histogram": {str(k): v for k, v in sorted(Counter(g).items())},
        "all_gaps_within_alpha": (None if alpha is None else
                                  bool(max_gap is None or max_gap <= alpha)),
        "transmission_steps": tx,
        "measurement_format": (measurement_format(data.measurements[0])
                               if data.measurements else None),
        "samples": sum(n_samples),
        "samples_per_transmission": (round(sum(n_samples) / len(n_samples), 4)
                                     if n_samples else None),
        "max_samples_per_transmission": max(n_samples) if n_samples else None,
    }


def format_count(c: dict[str, Any]) -> str:
    """Human-readable ``aps-bag count`` output."""
    lines = [f"bag:                     {c['bag']}"]
    if c["policy"] is not None:
        lines.append(f"run:                     policy {c['policy']}, system {c['system']}, "
                     f"alpha {c['alpha']}")
    red = "-" if c["reduction_percent"] is None else f"{c['reduction_percent']:.2f} %"
    lines += [
        f"steps covered:           {c['steps']}",
        f"CGM transmissions:       {c['transmissions']}  (topic {CGM_MEASUREMENT})",
        f"periodic transmissions:  {c['periodic_transmissions']}",
        f"reduction:               {red}",
        (f"samples:                 {c['samples']} ({c['samples_per_transmission']} per "
        f"transmission, at most {c['max_samples_per_transmission']}; format "
        f"{c['measurement_format']})"),
        "gaps between transmissions (steps: count):",
    ]
    hist = c["gap_histogram"]
    top = max(hist.values(), default=1)
    for k, v in hist.items():
        lines.append(f"  {int(k):4d}: {v:5d}  " + "#" * max(1, round(40 * v / top)))
    if not hist:
        lines.append("  (fewer than two transmissions)")
    if c["alpha"] is None:
        lines.append(f"max gap:                 {c['max_gap']} (no RunInfo in the bag: alpha "
                     "unknown)")
    else:
        ok = "yes" if c["all_gaps_within_alpha"] else "NO"
        lines.append(f"every gap <= alpha ({c['alpha']}):  {ok} (max gap {c['max_gap']})")
    return "\n".join(lines)
