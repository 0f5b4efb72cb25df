"""The CGM-side guard: the CGM reads glucose every step anyway; with a sleep request the
controller sends a tube, one interval of CGM values per step of the sleep, and the CGM
transmits at once when a sample leaves it.

The tube (:meth:`aps_controller.clinical_loop.ClinicalLoop.decide`) is, at each step k of the
sleep, the CGM values y whose robust state (e_k, y - Gb - e_k) lies in C∞, e_k the insulin
effect of the plan as the pump will deliver it, intersected with the band shrunk by the
sensor error bound v ([70 + v, 250 - v] mg/dL). So while every sample is in its interval,
z_k is in C∞ (the guarantee holds) and, if |CGM - BG| <= v, BG is in the band; a sample
outside it (a residual outside W, or a glucose near the band's edge) wakes the CGM within the
step. Plain logic, no ROS: the study's in-process loop uses it as the CGM's side.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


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
