"""The CGM-side guard: the CGM reads glucose every step anyway; with a sleep request the
controller sends a tube, one interval of CGM values per step of the sleep, and the CGM
transmits at once when a sample leaves it.

The tube (:meth:`aps_controller.clinical_loop.ClinicalLoop.decide`) is, at each step k of the
sleep, the CGM values y whose robust state (e_k, y - Gb - e_k) lies in C∞, e_k the insulin
effect of the plan as the pump will deliver it, intersected with the band shrunk by the
sensor error bound v ([70 + v, 250 - v] mg/dL). So while every sample is in its interval,
z_k is in C∞ (the guarantee holds) and, if |CGM - BG| <= v, BG is in the band; a sample
outside it (a residual outside W, or a glucose near the band's edge) wakes the CGM within the
step. Plain logic, no ROS: the study's in-process loop uses it as the CGM's side, and so does
the CGM node (:mod:`aps_cgm.cgm_node`), which gets the tube in the signed transmission request
(``tube_lower_mg_dl`` / ``tube_upper_mg_dl``, element i for step ``step + 1 + i``):

1. a request's tube is checked before the request is taken (:func:`tube_of_request`: as many
   lower as upper bounds, no more than the sleep has steps, lower <= upper or both NaN);
   a malformed one refuses the whole request;
2. each sample the CGM takes while it sleeps (before the requested step, no acknowledgment
   awaited) is checked against the tube before the transmission logic sees it
   (:func:`wake_if_outside`); one outside wakes it for a transmission at that step, counted;
3. a transmission ends the sleep its tube was for (:meth:`GuardTube.clear`): the request
   that answers it brings the next tube.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from aps_common.reasons import Reason

from .sensor import CgmLogic


class GuardTube:
    """The tube of the last sleep request: ``{step: (lo, hi)}`` [mg/dL]."""

    def __init__(self) -> None:
        self.tube: dict[int, tuple[float, float]] = {}
        #: Transmissions the guard caused (a sample outside its interval).
        self.wakes = 0

    def set(self, first_step: int, intervals: Sequence[tuple[float, float]]) -> None:
        """A new request: ``intervals[i]`` holds for step ``first_step + i``; replaces the old
        tube (a request supersedes the last)."""
        self.tube = {first_step + i: (float(lo), float(hi))
                     for i, (lo, hi) in enumerate(intervals)}

    def leaves(self, step: int, glucose: float) -> bool:
        """Does the sample of ``step`` leave the tube (then the CGM transmits now; counted)?
        A step the tube does not cover, or an empty interval (nan), is not a wake: the
        request's own next transmission covers it."""
        iv = self.tube.get(step)
        if iv is None or math.isnan(iv[0]):
            return False
        out = not (iv[0] <= glucose <= iv[1])
        if out:
            self.wakes += 1
            self.tube = {}
        return out

    def clear(self) -> None:
        """The CGM transmitted: the sleep the tube was for is over."""
        self.tube = {}

    def snapshot(self) -> dict:
        """What to keep across a restart of the CGM (the tube and the count)."""
        return {"tube": [[k, lo, hi] for k, (lo, hi) in sorted(self.tube.items())],
                "wakes": self.wakes}

    def restore(self, state: dict) -> None:
        """Restore what :meth:`snapshot` saved (missing keys keep their defaults)."""
        self.tube = {int(k): (float(lo), float(hi)) for k, lo, hi in state.get("tube", [])}
        self.wakes = int(state.get("wakes", self.wakes))


def tube_of_request(step: int, next_transmission_step: int, lower: Sequence[float],
                    upper: Sequence[float]) -> list[tuple[float, float]] | Reason:
    """Step 1: the intervals of a request of ``step`` (for steps ``step + 1`` on), or why it
    is malformed."""
    lo, hi = [float(v) for v in lower], [float(v) for v in upper]
    if len(lo) != len(hi):
        return Reason(f"malformed request: tube of {len(lo)} lower and {len(hi)} upper bounds",
                      "malformed")
    sleep = max(0, int(next_transmission_step) - int(step) - 1)
    if len(lo) > sleep:
        return Reason(f"malformed request: tube of {len(lo)} steps for a sleep of {sleep}",
                      "malformed")
    for i, (a, b) in enumerate(zip(lo, hi)):
        if math.isnan(a) != math.isnan(b) or a > b:
            return Reason(f"malformed request: tube interval [{a}, {b}] of step "
                          f"{int(step) + 1 + i}", "malformed")
    return list(zip(lo, hi))


def wake_if_outside(guard: GuardTube, logic: CgmLogic, step: int,
                    glucose: float) -> tuple[float, float] | None:
    """Step 2, before :meth:`CgmLogic.on_sample` of ``step``: if the CGM would sleep through
    this sample and it leaves the tube, wake the CGM for a transmission now; returns the
    interval it left (counted in ``guard.wakes``), else None. A sample the CGM transmits
    anyway (the requested step, a meal wake, a retry) is not checked: as in the study's
    loop, which checks only samples at which no decision is due."""
    if step >= logic.next_step or logic.awaiting_ack is not None:
        return None
    iv = guard.tube.get(int(step))
    if not guard.leaves(int(step), float(glucose)):
        return None
    logic.wake(int(step))
    return iv
