"""Where the paper's guarantee applies in a run, and which state violations it excuses.

The guarantee: a plan computed at step s from a measured state inside C∞ and applied open
loop from s keeps x_{s+1}, ..., x_{s+α} inside C∞ for every disturbance in W. So x_t is
*guaranteed* when the pump's deliveries at steps s..t-1 all came, in order, from one plan
made at step s with x_s in C∞, and t - s <= α. A fallback (basal) input, a plan that ran out,
or a gap longer than α leaves x_t unguaranteed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from aps_offline.polytope import Polytope

#: Membership tolerance, relative to the set's scale (1e-6 * 30 mg/dL for the paper).
RTOL = 1e-6


def guaranteed_steps(steps: int, plan_step: dict[int, int], delivered_from: Sequence[int | None],
                     inside_at: Sequence[bool], alpha: int) -> set[int]:
    """The steps t in 1..steps whose state the guarantee covers.

    ``plan_step[q]``: the step at which schedule ``q`` was computed; ``delivered_from[k]``:
    the schedule the pump's input at step k came from (None: fallback); ``inside_at[s]``:
    whether x_s was inside C∞.
    """
    out = set()
    for t in range(1, steps + 1):
        q = delivered_from[t - 1] if t - 1 < len(delivered_from) else None
        if q is None or q not in plan_step:
            continue
        s = plan_step[q]
        if not 0 <= s < t or t - s > alpha or not inside_at[s]:
            continue
        if all(delivered_from[k] == q for k in range(s, t)):
            out.add(t)
    return out


def beyond_alpha_since_received(steps: int, received: Sequence[int], alpha: int) -> int:
    """Steps t in 1..steps more than α after the last measurement the controller received."""
    rec = sorted(received)
    n, i, last = 0, 0, None
    for t in range(1, steps + 1):
        while i < len(rec) and rec[i] < t:
            last = rec[i]
            i += 1
        if last is None or t - last > alpha:
            n += 1
    return n


def classify_violations(states: Sequence[Sequence[float]], disturbances: Sequence[Sequence[float]],
                        C: Polytope, W: Polytope, guaranteed: set[int],
                        plan_start: Sequence[int | None] | None = None) -> dict[str, int]:
    """Steps whose true state left C∞, by cause.

    ``outside_W``: a disturbance outside W occurred since the state was last inside C∞, or
    since the start of the plan the pump was applying then (``plan_start[k]``: the step at
    which the plan delivered at step k was made; a plan made before a big meal is void
    even if the state still looks inside);
    ``inside_W_guaranteed``: the guarantee covered the step (a broken promise);
    ``inside_W_unguaranteed``: it did not (loss, fallback, a gap longer than α).
    """
    out = {"inside_W_guaranteed": 0, "inside_W_unguaranteed": 0, "outside_W": 0}
    w_outside = [not W.contains_point(np.asarray(w), RTOL) for w in disturbances]
    last_inside = 0
    for t, x in enumerate(states):
        x = np.asarray(x, dtype=float)
        if x.size == 0 or np.isnan(x).any() or C.contains_point(x, RTOL):  # no truth: patients
            last_inside = t
            continue
        start = last_inside
        if plan_start is not None and last_inside < len(plan_start):
            ps = plan_start[last_inside]
            if ps is not None:
                start = min(start, ps)
        if any(w_outside[start:t]):
            out["outside_W"] += 1
        elif t in guaranteed:
            out["inside_W_guaranteed"] += 1
        else:
            out["inside_W_unguaranteed"] += 1
    return out
