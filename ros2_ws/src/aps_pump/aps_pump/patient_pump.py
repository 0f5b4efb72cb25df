"""A patient's pump in the graph (a design file's run): what it delivers of a two-channel
input (temp-basal deviation [U/h above the design's basal], bolus [U]), quantized by the
pump's increments (:class:`aps_common.pump_model.PumpModel`), each bolus held to the patient's
limits on what the pump itself delivered (:mod:`aps_pump.bolus_guard`). Plain Python.
"""

from __future__ import annotations

from typing import Any

from aps_common.params import ParamError
from aps_common.pump_model import PumpModel
from aps_common.reasons import BOLUS_LIMITED, Reason


class PatientPump:
    """What a patient's pump delivers of a two-channel input (temp basal [U/h above basal],
    bolus [U]): quantized by the pump's increments (:class:`PumpModel`), each bolus held to
    the patient's limits on what the pump itself delivered (:mod:`aps_pump.bolus_guard`)."""

    def __init__(self, pump: PumpModel, basal_u_per_min: float, guard: Any,
                 sample_time_min: float) -> None:
        self.pump, self.basal, self.guard = pump, basal_u_per_min, guard
        self.sample_time_min = sample_time_min

    def deliver(self, u: list[float]) -> tuple[list[float], str | None]:
        """The delivered pair, and the INPUT_CLIPPED reason if the guard cut the bolus."""
        u = list(self.pump.deliver(self.basal, u[0], u[1], self.sample_time_min))
        if self.guard is None:
            return u, None
        asked = u[1]
        u[1] = self.guard.bolus(asked)
        self.guard.delivered(u[0], u[1])
        if not u[1] < asked:
            return u, None
        lim = self.guard.limits
        return u, Reason(f"bolus limited: {asked:.2f} U asked, {u[1]:.2f} U delivered (at "
                         f"most {lim.max_bolus_u:.2f} U a bolus, {lim.max_iob_u:.2f} U on "
                         "board)", BOLUS_LIMITED)


def patient_pump(info: Any, limits: Any, sample_time_min: float) -> PatientPump | None:
    """The pump of a design file's patient (``info``, :class:`aps_common.design_file.
    ClinicalDesignInfo`; None on the paper's model: the input is delivered as planned)."""
    if info is None:
        return None
    if limits is not None:
        raise ParamError("infusion_limits", "not with a design file: the limits are "
                         "the design's pump's")
    pump = PumpModel.named(info.pump)
    guard = None
    if info.tdi_u_per_day > 0:
        from aps_common.insulin import BolusLimits

        from .bolus_guard import BolusGuard

        guard = BolusGuard(pump, BolusLimits.for_patient(info.tdi_u_per_day), sample_time_min)
    return PatientPump(pump, info.basal_u_per_h / 60.0, guard, sample_time_min)
