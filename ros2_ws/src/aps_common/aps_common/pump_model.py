"""simglucose's insulin pump model (``simglucose.actuator.pump.InsulinPump``), as plain floats.

The same limits and increments as simglucose 0.2.11's ``pump_params.csv`` (default ``Insulet``),
applied with the same arithmetic as ``InsulinPump.basal`` / ``InsulinPump.bolus``:

1. convert the requested rate r [U/min] to pmol/min: ``r · 6000``;
2. round to the increment: ``round(r · 6000 / inc) · inc`` (``inc_basal`` / ``inc_bolus``, in
   pmol/min as simglucose applies them);
3. back to U/min, then clip to ``[min, max]`` (``min_basal..max_basal`` /
   ``min_bolus..max_bolus``, U/min).

Basal and bolus are separate channels (a bolus of B units over one 5-min step is the rate
B / 5 U/min for five 1-min simulator steps, as simglucose's own controllers do); the patient
receives their sum. No negative insulin: every minimum is 0.

Used by our controller and by the reference controllers (``bb``, ``basal``) alike. A test checks
this module against ``InsulinPump`` itself.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

#: simglucose's insulin conversion (``InsulinPump.U2PMOL``).
U2PMOL = 6000.0
DEFAULT_PUMP = "Insulet"


@functools.lru_cache(maxsize=1)
def _table():
    from importlib.resources import files

    import pandas as pd

    return pd.read_csv(files("simglucose") / "params" / "pump_params.csv")


def pump_names() -> list[str]:
    """Pumps simglucose ships (``Cozmo``, ``Insulet``)."""
    return [str(n) for n in _table()["Name"]]


@dataclass(frozen=True)
class PumpModel:
    """Limits [U/min] and increments [pmol/min] of one simglucose pump."""

    name: str
    min_bolus: float
    max_bolus: float
    inc_bolus: float
    min_basal: float
    max_basal: float
    inc_basal: float

    @classmethod
    def named(cls, name: str = DEFAULT_PUMP) -> PumpModel:
        """The pump ``name`` from simglucose's ``pump_params.csv``; ValueError if unknown."""
        t = _table()
        if name not in set(t["Name"]):
            raise ValueError(f"unknown pump {name!r}; expected one of {', '.join(pump_names())}")
        r = t.loc[t["Name"] == name].iloc[0]
        return cls(name, *(float(r[k]) for k in ("min_bolus", "max_bolus", "inc_bolus",
                                                  "min_basal", "max_basal", "inc_basal")))

    @staticmethod
    def _apply(rate: float, inc: float, lo: float, hi: float) -> float:
        r = round(float(rate) * U2PMOL / inc) * inc / U2PMOL
        return max(min(r, hi), lo)

    def basal(self, rate_u_per_min: float) -> float:
        """The basal rate [U/min] the pump delivers for a request."""
        return self._apply(rate_u_per_min, self.inc_basal, self.min_basal, self.max_basal)

    def bolus_rate(self, rate_u_per_min: float) -> float:
        """The bolus rate [U/min] the pump delivers for a request."""
        return self._apply(rate_u_per_min, self.inc_bolus, self.min_bolus, self.max_bolus)

    def bolus_units(self, units: float, minutes: float = 5.0) -> float:
        """Units delivered for a bolus of ``units`` U spread over ``minutes`` minutes."""
        return self.bolus_rate(units / minutes) * minutes

    def bolus_units_at_most(self, units: float, minutes: float = 5.0) -> float:
        """The largest bolus [U] deliverable over ``minutes`` that is not above ``units``
        (:meth:`bolus_units` rounds to the nearest increment; this one rounds down)."""
        q = self.bolus_units(units, minutes)
        if q > units:
            q = self.bolus_units(q - self.inc_bolus / U2PMOL * minutes, minutes)
        return q

    def max_bolus_units(self, minutes: float = 5.0) -> float:
        """The largest bolus [U] deliverable in ``minutes``: ``max_bolus · minutes``."""
        return self.max_bolus * minutes

    def deliver(self, basal_u_per_min: float, temp_u_per_h: float, bolus_u: float,
                minutes: float = 5.0) -> tuple[float, float]:
        """What the pump delivers in one step for a temp-basal deviation ``temp_u_per_h``
        [U/h above ``basal_u_per_min``] and a bolus ``bolus_u`` [U]: the same pair, quantized
        and limited (basal channel: the rate ``basal + temp/60``; bolus channel: ``bolus``
        over ``minutes``)."""
        rate = self.basal(basal_u_per_min + temp_u_per_h / 60.0)
        return (rate - basal_u_per_min) * 60.0, self.bolus_units(bolus_u, minutes)


def clinical_input_set(U, pump: PumpModel, minutes: float = 5.0):
    """The two-channel input set of a clinical schedule step: temp-basal deviation in the
    design's U [U/h] times bolus in ``[0, pump.max_bolus_units(minutes)]`` [U] (a Polytope)."""
    import numpy as np
    from aps_offline.polytope import Polytope

    box = U.box()
    if box is None or box[0].size != 1:
        raise ValueError("a clinical design needs a one-input box U")
    return Polytope.from_box(np.array([box[0][0], 0.0]),
                             np.array([box[1][0], pump.max_bolus_units(minutes)]))
