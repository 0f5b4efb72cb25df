"""The run's summary and trace, computed from what a :class:`~aps_bringup.monitor.Monitor`
recorded (its tables and counters; ``mon`` below is that monitor)."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
from aps_common.glycemia import consensus_metrics
from aps_common.topics import CGM_MEASUREMENT, MEAL_ANNOUNCEMENT
from aps_offline.schedule import gaps as schedule_gaps
from aps_offline.schedule import reduction_percent

from .records import MONITORED


def _latency_stats(values_s: list[float]) -> dict | None:
    """Median, 95th percentile and maximum of latencies [ms] (None without any)."""
    if not values_s:
        return None
    ms = np.asarray(values_s) * 1e3
    return {"n": int(ms.size), "median": round(float(np.median(ms)), 3),
            "p95": round(float(np.percentile(ms, 95)), 3), "max": round(float(ms.max()), 3)}


def trace(mon: Any) -> dict:
    """Per-step true state, disturbance, delivered input and transmissions."""
    n, m = mon._n, mon._m
    steps = mon.states.steps()
    rows, dl = mon.states.rows, mon.deliveries.rows
    return {
        "step": steps,
        "state": [rows[t, :n].tolist() if not np.isnan(rows[t, 0]) else []
                  for t in steps],
        "disturbance": [rows[t, n:n + mon._p].tolist() for t in steps],
        "input": [dl[t, :m].tolist() if t in mon.deliveries else None for t in steps],
        "fallback": [bool(dl[t, m]) if t in mon.deliveries else None for t in steps],
        "transmissions": mon._tx.a.tolist(),
        "glucose": [float(rows[t, n + mon._p]) for t in steps],
        "cgm": [float(rows[t, n + mon._p + 1]) for t in steps],
        "estimate": {str(t): e for t, (e, _) in sorted(mon.estimates.items())},
    }


def fault_summary(mon: Any, tx: list[tuple[int, int]], sched: list[tuple[int, int]]) -> dict:
    """The fault-related summary fields (issue 5)."""
    from .guarantee import beyond_alpha_since_received, classify_violations, guaranteed_steps

    steps, C, s = mon.cfg.steps, mon.design.C, mon.design.system
    n, m = mon._n, mon._m
    by_kind: Counter = Counter()
    for link, msgs in (("cgm_to_controller", tx), ("controller_to_pump",
                                                   [(t, q) for q, t in sched]),
                       ("controller_to_cgm", mon._requests.pairs())):
        for step, seq in msgs:
            act, _ = mon.plan.action(link, step, seq)
            if act != "deliver":
                by_kind[f"{link}_{act}"] += 1
    by_kind["disturbance_outside_W"] = sum(1 for d in mon.plan.disturbance
                                           if 0 <= d["step"] < steps)
    by_kind["malformed"] = sum(1 for m_ in mon.plan.malformed if m_["step"] <= steps)
    by_kind["rogue_schedules"] = mon.rogue_schedules
    rogue = mon.syncs.get("rogue")
    if rogue is not None and (mon.plan.rogue or {}).get("kind", "schedule") != "schedule":
        # What the rogue published on each link (its own StepSync counts).
        kind = mon.plan.rogue["kind"]
        for t, c in zip(rogue.topics, rogue.published_counts):
            if c:
                by_kind[f"rogue_{kind}:{t}"] += int(c)
    authentic = dict(sched)
    rows = mon.states.rows[mon.states.steps()]
    states, dist = rows[:, :n], rows[:, n:n + mon._p]
    dsteps = mon.deliveries.steps()
    dl = mon.deliveries.rows[dsteps]
    # A delivery counts as from its plan only if the plant applied it (x_{k+1} reports
    # u_k): in realtime a delivery that misses the plant's tick is not applied (basal).
    applied = [k + 1 not in mon.states or bool(np.array_equal(
        mon.states.rows[k + 1, n + mon._p + 2:], row[:m])) for k, row in zip(dsteps, dl)]
    from_plan = [None if f or not ok else int(q)
                 for f, q, ok in zip(dl[:, m], dl[:, m + 1], applied)]
    inside = [bool(np.isnan(x).any()) or C.contains_point(x, 1e-6) for x in states]
    guaranteed = guaranteed_steps(steps, authentic, from_plan, inside, mon.design.alpha)
    U = mon.U
    return {
        "faults": mon.plan.name,
        "faults_injected": sum(by_kind.values()),
        "faults_injected_by_kind": {k: v for k, v in by_kind.items() if v},
        "deliveries_outside_U": sum(not U.contains_point(u, 1e-9) for u in dl[:, :m]),
        "deliveries_not_applied": applied.count(False),
        "rejected_messages": dict(mon.rejected),
        "unauthenticated_accepted": sum(
            1 for q in from_plan if q is not None and q not in authentic and q != 0),
        "unguaranteed_steps": steps - len(guaranteed),
        "steps_beyond_alpha_since_received": beyond_alpha_since_received(
            steps, [t for _, t in sched], mon.design.alpha),
        "state_violations": classify_violations(
            states, dist, C, s.W, guaranteed,
            [None if q is None else authentic.get(q) for q in from_plan]),
    }


def summary(mon: Any) -> dict:
    """The run's summary (the keys `make run` and the tests rely on)."""
    steps = mon.cfg.steps
    C = mon.design.C
    n, m = mon._n, mon._m
    cgm_tx = mon.cgm_measurements()
    tx_steps = [t for t, _ in cgm_tx]
    g = schedule_gaps(tx_steps)
    pub = mon.published()
    cgm_sync = mon.syncs.get("cgm")
    tx = (dict(zip(cgm_sync.topics, cgm_sync.published_counts)).get(CGM_MEASUREMENT, 0)
          if cgm_sync is not None else len(tx_steps))
    state_steps = mon.states.steps()
    rows = mon.states.rows
    violations = [t for t in state_steps
                  if not np.isnan(rows[t, 0]) and not C.contains_point(rows[t, :n], 1e-6)]
    est_out = [t for t, (e, _) in sorted(mon.estimates.items())
               if not C.contains_point(np.asarray(e), 1e-6)]
    errors = [float(np.max(np.abs(np.asarray(e) - rows[t, :n])))
              for t, (e, _) in mon.estimates.items()
              if t in mon.states and len(e) == n and not np.isnan(rows[t, 0])]
    n_samples = mon._tx_samples
    fallback = int(mon.deliveries.rows[mon.deliveries.steps(), m].sum())
    glucose = [float(rows[t, n + mon._p]) for t in state_steps]
    faults = fault_summary(mon, cgm_tx, mon.controller_schedules())
    return {
        "system": mon.design.system.name,
        "policy": mon.cfg.policy,
        "mode": mon.cfg.mode,
        "seed": mon.cfg.seed,
        "steps": steps,
        "alpha": mon.design.alpha,
        "transmissions": tx,
        "transmissions_received": len(tx_steps),
        "periodic_transmissions": steps,
        "reduction_percent": round(reduction_percent(tx, steps), 4),
        "min_gap": min(g) if g else None,
        "max_gap": max(g) if g else None,
        "gap_histogram": {str(k): v for k, v in sorted(Counter(g).items())},
        "transmission_steps": tx_steps,
        "state_violations_total": len(violations),
        "violation_steps": violations,
        # judged on the true state (above: every step) and on the controller's estimate
        # (at the transmissions, where it has one)
        "state_violations_estimate": len(est_out),
        "estimate_violation_steps": est_out,
        "estimation_error_max": max(errors) if errors else None,
        "estimates": len(mon.estimates),
        "assumed_inputs": max((a for _, a in mon.estimates.values()), default=0),
        "samples": sum(n_samples),
        "samples_per_transmission": {
            "mean": round(sum(n_samples) / len(n_samples), 4) if n_samples else None,
            "max": max(n_samples) if n_samples else None,
            "histogram": {str(k): v for k, v in sorted(Counter(n_samples).items())}},
        "fallback_steps": fallback,
        "safety_events": mon.n_events,
        "safety_events_by_kind": dict(mon.event_kinds),
        "schedules": mon.n_schedules,
        "deliveries": len(mon.deliveries),
        "glucose_min_mg_dl": min(glucose) if glucose else None,
        "glucose_max_mg_dl": max(glucose) if glucose else None,
        "glucose_metrics": consensus_metrics(glucose) if glucose else None,
        # a sleeping CGM judged (aps_common.sleep_metrics), on the patient's glucose
        "sleep_metrics": _sleep_metrics(mon, state_steps, glucose, tx_steps),
        # transmissions the CGM-side guard caused: a sample outside the request's tube
        "guard_wakes": mon.guard_wakes,
        "meal_announcements": len(mon.announced_carbs),
        "announced_carbs_g": sum(mon.announced_carbs),
        # forged announcements seen (not the announcer's) and the controller's
        # rejections of announcements (what its bolus logic refused)
        "meal_announcements_forged": mon.forged_announcements,
        "meal_announcements_rejected": mon.rejected_by_link.get(
            ("controller", MEAL_ANNOUNCEMENT), 0),
        # boluses the controller's and the pump's limits cut (aps_common.insulin)
        "boluses_limited": dict(mon.bolus_limited),
        # StepSyncs seen here that were not the run's (forged, replayed, another node's
        # name): none of them moved the run's end or a figure of this summary
        "sync_messages_rejected": mon.sync_auth.rejected,
        # every message refused by a node (its safety events) or by this monitor's
        # sync check: what a flood of forgeries amounted to
        "messages_rejected_total": sum(mon.rejected.values()) + mon.sync_auth.rejected,
        "loop_latency_ms": _latency_stats(mon._loop_latency),
        "bolus_u": (None if (b := mon.profile.bolus_channel) is None else
                    float(mon.deliveries.rows[mon.deliveries.steps(), b].sum())),
        "published": dict(pub),
        "received_by_monitor": {t: mon.received[t] for t in MONITORED},
        **faults,
    }


def _sleep_metrics(mon: Any, steps: list[int], glucose: list[float],
                   tx_steps: list[int]) -> dict | None:
    """Detection delay, unguarded band exits and time below on the CGM of a run on a
    virtual patient (None on the linear model); CGM samples are the transmitted ones
    (backfilled, so every sample the controller received)."""
    from aps_common.sleep_metrics import sleep_metrics

    band = mon.profile.band_mg_dl
    if not glucose or band is None:
        return None
    n = max(steps) + 1
    bg = np.full(n, np.nan)
    bg[list(steps)] = glucose
    cgm = np.full(n, np.nan)
    for t, v in mon._cgm_samples.items():
        if 0 <= t < n:
            cgm[t] = v
    return sleep_metrics(bg, cgm, tx_steps, band)
