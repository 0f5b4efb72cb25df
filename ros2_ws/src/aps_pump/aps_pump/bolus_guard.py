"""The pump's own bolus limits, independent of the controller and of the announcer.

A clinical pump delivers each step a temp-basal deviation and a bolus
(:meth:`aps_common.pump_model.PumpModel.deliver`). Whatever a schedule asks for (a controller
misled by forged meal announcements, or one with a bug), the pump:

1. counts the insulin on board from what it delivered itself (bolus plus the temp-basal
   deviation, U above basal per step; :class:`aps_common.insulin.InsulinOnBoard`);
2. cuts a bolus to the patient's limits (:class:`aps_common.insulin.BolusLimits`: at most a
   fraction of TDI per bolus, and never above the insulin-on-board ceiling), rounded down to
   its increments, and says by how much (the node reports an ``INPUT_CLIPPED`` event).

Plain Python, no ROS.
"""

from __future__ import annotations

from aps_common.insulin import TOL_U, BolusLimits, InsulinOnBoard
from aps_common.pump_model import PumpModel


class BolusGuard:
    """Steps 1-2 for one pump and patient."""

    def __init__(self, pump: PumpModel, limits: BolusLimits, minutes: float = 5.0) -> None:
        self.pump, self.limits, self.minutes = pump, limits, float(minutes)
        self.iob = InsulinOnBoard()
        self.cut = 0  # boluses cut
        self.cut_u = 0.0  # insulin [U] they took off

    def bolus(self, units: float) -> float:
        """Step 2: the bolus [U] this step may deliver of a (quantized) ``units``."""
        allowed = self.limits.allowed(units, self.iob.iob())
        if allowed >= units - TOL_U:
            return units
        allowed = self.pump.bolus_units_at_most(allowed, self.minutes)
        self.cut += 1
        self.cut_u += units - allowed
        return allowed

    def delivered(self, temp_u_per_h: float, bolus_u: float) -> None:
        """Step 1: what the pump delivered this step (temp-basal deviation [U/h], bolus [U])."""
        self.iob.record(temp_u_per_h / 60.0 * self.minutes + bolus_u)
