"""What a run's bag says: transmissions counted from the bag, the run's description, traces.

Everything here is read from the bag alone (decoded with the schemas stored in it), so it
works on any machine with the bag, without the run's other outputs.

Two formats of ``/cgm/measurement`` exist: today's (``samples``: the glucose samples of a
transmission, with backfill) and the one recorded before output feedback (one glucose
``glucose_mg_dl`` and the model ``state`` per transmission). Both decode with their own
schema; :func:`samples_of` reads either (an old message is one sample).
"""

from __future__ import annotations

import bisect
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
CGM_SYNC = "/sim/sync/cgm"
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
    # step -> measurements the CGM had published by the end of it (its StepSync counts)
    cgm_published: dict[int, int] = field(default_factory=dict)
    damaged_files: list[str] = field(default_factory=list)  # truncated or repaired storage


def load_run(bag: str | Path, topics: tuple[str, ...] | None = None) -> RunData:
    """Decode the run's topics (default: all the tools use) from ``bag``."""
    reader = BagReader(bag)
    wanted = topics or (RUN_INFO, PLANT_STATE, CGM_MEASUREMENT, SCHEDULE, PUMP_DELIVERY,
                        SAFETY_EVENTS)
    present = [t for t in wanted if t in reader.topics]
    data = RunData(counts={t: r.count for t, r in reader.topics.items()})
    data.damaged_files = damaged_files(reader)
    if CGM_SYNC in reader.topics and CGM_MEASUREMENT in present and CGM_SYNC not in present:
        present.append(CGM_SYNC)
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
        elif m.topic == CGM_SYNC and int(msg.step) >= 0:  # negative: heartbeats
            counts = dict(zip(msg.topics, msg.published_counts))
            data.cgm_published[int(msg.step)] = int(counts.get(CGM_MEASUREMENT, 0))
    return data


def measurement_format(msg: Any) -> str:
    """``samples`` (glucose samples with backfill) or ``state`` (older bags)."""
    return "samples" if hasattr(msg, "samples") else "state"


def samples_of(msg: Any) -> list[tuple[int, float]]:
    """(step, glucose mg/dL) of a transmission's samples, whichever format it has."""
    if hasattr(msg, "samples"):
        return [(int(s.step), float(s.glucose_mg_dl)) for s in msg.samples]
    return [(int(msg.step), float(msg.glucose_mg_dl))]
def damaged_files(reader: BagReader) -> list[str]:
    """Storage files of the bag that were cut short: truncated now, or repaired by
    ``aps-bag reindex`` (which keeps the original as ``<file>.truncated``)."""
    out = [f.name for f in reader.truncated]
    out += [f.name for f in reader.files
            if f.with_suffix(".mcap.truncated").exists() and f.name not in out]
    return out


def covered_steps(data: RunData, steps: int) -> int:
    """How many of the run's ``steps`` steps (0..steps-1) the bag covers completely.

    The CGM announces each finished step t on its StepSync topic with the number of
    measurements it had published by then; steps 0..t are complete when the bag holds at least
    that many measurements of steps <= t (the last announced step for which it does). Bags
    without that topic fall back to the plant's states (x_k recorded: steps 0..k-1 done).
    """
    if data.cgm_published:
        tx = sorted(int(m.step) for m in data.measurements)
        for t in sorted(data.cgm_published, reverse=True):
            if bisect.bisect_right(tx, t) >= data.cgm_published[t]:
                return min(steps, t + 1)
        return 0
    return min(steps, max(data.states)) if data.states else 0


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
    steps_expected, recovered = steps, sum(data.counts.values())
    incomplete = bool(data.damaged_files)
    if info is not None:
        covered = covered_steps(data, steps)
        incomplete = incomplete or covered < steps
        if incomplete:  # count only over the steps the bag holds completely
            steps = covered
            tx = [t for t in tx if t < covered]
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
        "incomplete": incomplete,
        "damaged_files": list(data.damaged_files),
        "recovered_messages": recovered,
        "steps_expected": steps_expected,
        "last_step_covered": steps - 1 if steps else None,
    }


def incomplete_warning(c: dict[str, Any]) -> str | None:
    """The one-line warning for a count over an incomplete bag (None when complete)."""
    if not c.get("incomplete"):
        return None
    why = (f"truncated: {', '.join(c['damaged_files'])}" if c["damaged_files"]
           else "recording stopped before the run's end")
    last = "none" if c["last_step_covered"] is None else f"0..{c['last_step_covered']}"
    return (f"bag incomplete ({why}): recovered {c['recovered_messages']} "
            f"messages covering steps {last} of {c['steps_expected']}; the counts cover "
            "those steps only")


def format_count(c: dict[str, Any]) -> str:
    """Human-readable ``aps-bag count`` output."""
    lines = [f"bag:                     {c['bag']}"]
    warning = incomplete_warning(c)
    if warning is not None:
        lines.append(f"WARNING: {warning}")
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
