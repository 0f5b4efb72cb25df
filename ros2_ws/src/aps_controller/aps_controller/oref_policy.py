"""OpenAPS oref0 / oref1 as a clinical policy: what an OpenAPS rig would see and do, every 5 min.

Per patient a profile as an OpenAPS user would set it up (:func:`profile_inputs`, built by
oref0's own ``lib/profile``; every choice is listed in docs/clinical.md, "OpenAPS oref0 and
oref1"), then at every step k (clock ``START + 5 k min``):

1. **CGM**: the sample is rounded to an integer mg/dL (as a CGM reports it) and added to the
   glucose history (newest first, 5 min apart: oref0 computes its deltas from it).
2. **Meal**: an announced meal is a carb entry (the patient's count, with its error) and a bolus
   from the pump's bolus wizard as AndroidAPS's would compute it: carbs / CR + (BG - target) /
   ISF - IOB (IOB: oref0's net insulin on board of the previous decision), not below 0, rounded
   down to the pump's bolus increment. The bolus goes into the pump history.
3. **Decision**: oref0's ``determine-basal`` (through :mod:`aps_controller.oref_worker`) with
   oref0's IOB and meal (COB) data from the pump history, the carb entries and the glucose
   history, the current temp basal, and SMB allowed for oref1.
4. **Pump**: a new temp basal (rate, duration) replaces the running one (duration 0 cancels
   it); a super micro-bolus (oref1) is given. Both go through simglucose's pump model
   (:class:`aps_common.pump_model.PumpModel`: its increments and limits); the pump history
   records what the pump delivers (the quantized rate, the delivered units), Medtronic-style
   records as oref0 reads them. The running temp basal is delivered until it ends, then the
   scheduled basal.

Pump-history and carb-entry times are epoch milliseconds (oref0 passes every timestamp to
moment-timezone or Date, which take either): oref0 parses them thousands of times per
decision, and an ISO string costs about half of a decision's CPU time. tests/test_oref.py
checks that the suggestions are the same with ISO strings.
"""

from __future__ import annotations

import datetime as dt
from collections import deque
from dataclasses import dataclass

from aps_common.policy import OREF_POLICIES

from .oref_worker import OrefWorker, shared_worker

#: Simulation start: midnight UTC (simglucose's meal times are minutes from midnight).
START = dt.datetime(2024, 1, 1, tzinfo=dt.UTC)
STEP_MIN = 5
#: Profile choices (docs/clinical.md): target [mg/dL], DIA [h], max IOB = this many hours of
#: basal plus the bolus of MEAL_G grams, max basal = MAX_BASAL_X x basal (our pump limit).
TARGET_MG_DL = 100
DIA_H = 6
MAX_IOB_BASAL_H = 3.0
MEAL_G = 60.0
MAX_BASAL_X = 4.0
#: History kept for oref0: pump history and carb entries over DIA + 2 h (older insulin has no
#: effect on IOB; carbs older than oref0's 6-h carb window are ignored by it); glucose 8 h.
HISTORY_MIN = (DIA_H + 2) * 60
GLUCOSE_SAMPLES = HISTORY_MIN // STEP_MIN
#: The CGM device name in the glucose records (not "fakecgm": oref0's flat-data safety check,
#: skipped for that simulator name, applies as for a real sensor).
DEVICE = "GuardianRT"
#: oref1's SMB preferences (oref0's names; the rest of oref0's defaults are kept).
SMB_PREFERENCES = {"enableSMB_with_COB": True, "enableSMB_after_carbs": True,
                   "enableSMB_high_bg": True}
POLICIES = OREF_POLICIES


def iso(t: dt.datetime) -> str:
    """ISO 8601 with an explicit UTC offset (oref0 warns on unzoned clocks)."""
    return t.strftime("%Y-%m-%dT%H:%M:%S.000Z")


def stamp(t: dt.datetime) -> int:
    """A pump-history / carb-entry time: epoch milliseconds (see the module docstring)."""
    return round(t.timestamp() * 1000.0)


def clock(step: int) -> dt.datetime:
    """The wall clock of step ``step``."""
    return START + dt.timedelta(minutes=STEP_MIN * step)


def max_iob_u(basal_u_per_h: float, cr: float) -> float:
    """max IOB [U]: MAX_IOB_BASAL_H hours of basal plus a MEAL_G-gram meal's bolus (OpenAPS's
    guidance for SMB users: average meal bolus + 3 x the highest basal)."""
    return round(MAX_IOB_BASAL_H * basal_u_per_h + MEAL_G / cr, 2)


def profile_inputs(basal_u_per_h: float, cf: float, cr: float, smb: bool) -> dict:
    """The files an OpenAPS user sets up (``oref0-get-profile``'s inputs): pump settings,
    BG targets, ISF, basal profile, preferences, carb ratios; one entry each for the day."""
    prefs = {"max_iob": max_iob_u(basal_u_per_h, cr)}
    if smb:
        prefs.update(SMB_PREFERENCES)
    return {
        "settings": {"insulin_action_curve": DIA_H,
                     "maxBasal": round(MAX_BASAL_X * basal_u_per_h, 3)},
        "bg_targets": {"units": "mg/dL", "user_preferred_units": "mg/dL",
                       "targets": [{"i": 0, "start": "00:00:00", "offset": 0,
                                    "low": TARGET_MG_DL, "high": TARGET_MG_DL}]},
        "isf": {"units": "mg/dL", "user_preferred_units": "mg/dL",
                "sensitivities": [{"i": 0, "start": "00:00:00", "offset": 0, "x": 0,
                                   "endOffset": 1440, "sensitivity": round(cf, 1)}]},
        "basal_profile": [{"i": 0, "start": "00:00:00", "minutes": 0,
                           "rate": round(basal_u_per_h, 3)}],
        "preferences": prefs,
        "carb_ratios": {"units": "grams", "schedule": [{"i": 0, "x": 0, "offset": 0,
                                                        "start": "00:00:00",
                                                        "ratio": round(cr, 1), "r": 0}]},
    }


@dataclass
class Temp:
    """The running temp basal: absolute rate [U/h] (as delivered), start step, duration [min]."""

    rate: float
    start: int
    duration_min: float

    def remaining_min(self, step: int) -> float:
        return max(0.0, self.duration_min - STEP_MIN * (step - self.start))


class OrefPolicy:
    """Steps 1-4 of the module docstring for one patient."""

    def __init__(self, basal_u_per_h: float, cf: float, cr: float, pump, smb: bool,
                 worker: OrefWorker | None = None) -> None:
        self.basal = float(basal_u_per_h)
        self.pump = pump
        self.smb = bool(smb)
        self.worker = worker or shared_worker()
        self.inputs = profile_inputs(basal_u_per_h, cf, cr, smb)
        self.profile = self.worker.request("profile", **self.inputs)["profile"]
        self.glucose: deque[dict] = deque(maxlen=GLUCOSE_SAMPLES)
        self.pumphistory: list[dict] = []  # newest first
        self.carbs: list[dict] = []  # newest first
        self.temp: Temp | None = None
        self.iob_u = 0.0
        self.last_request: dict | None = None
        self.last_reply: dict | None = None
        self.smb_u = self.wizard_u = 0.0

    def scheduled_rate(self) -> float:
        """The scheduled basal as the pump delivers it [U/h]."""
        return self.pump.basal(self.basal / 60.0) * 60.0

    def currenttemp(self, step: int) -> dict:
        """What the pump reports as its current temp (``currenttemp.json``)."""
        if self.temp is None or self.temp.remaining_min(step) <= 0:
            return {"duration": 0, "rate": 0, "temp": "absolute"}
        return {"duration": self.temp.remaining_min(step), "rate": self.temp.rate,
                "temp": "absolute"}

    def _forget(self, step: int) -> None:
        cut = stamp(clock(step) - dt.timedelta(minutes=HISTORY_MIN))
        self.pumphistory = [r for r in self.pumphistory if r["timestamp"] >= cut]
        self.carbs = [r for r in self.carbs if r["created_at"] >= cut]

    def _bolus(self, step: int, units: float) -> float:
        """Give ``units`` (rounded down to the pump's increment); record it; the delivered U."""
        u = self.pump.bolus_units_at_most(units) if units > 0 else 0.0
        if u > 0:
            t = clock(step)
            self.pumphistory.insert(0, {"_type": "Bolus", "amount": round(u, 4),
                                        "programmed": round(u, 4), "unabsorbed": 0,
                                        "duration": 0, "timestamp": stamp(t)})
        return u

    def _set_temp(self, step: int, rate: float, duration: float) -> None:
        t = clock(step)
        if duration <= 0:
            delivered, self.temp = 0.0, None
        else:
            delivered = self.pump.basal(max(rate, 0.0) / 60.0) * 60.0
            self.temp = Temp(delivered, step, float(duration))
        self.pumphistory.insert(0, {"_type": "TempBasal", "temp": "absolute",
                                    "rate": round(delivered, 4), "timestamp": stamp(t)})
        self.pumphistory.insert(0, {"_type": "TempBasalDuration",
                                    "duration (min)": round(duration),
                                    "timestamp": stamp(t)})

    def request(self, step: int) -> dict:
        """oref0's inputs at ``step`` (the ``determine`` request)."""
        return {"profile": self.profile, "pumphistory": list(self.pumphistory),
                "clock": iso(clock(step)), "glucose": list(self.glucose),
                "carbhistory": list(self.carbs), "currenttemp": self.currenttemp(step),
                "autosens": None, "microbolus": self.smb}

    def step(self, step: int, cgm: float, announced_g: float | None) -> tuple[float, float]:
        """Steps 1-4 at ``step``: (basal rate to deliver over the step [U/h, absolute, as the
        pump delivers it], bolus [U] delivered at the step)."""
        t = clock(step)
        g = round(min(max(cgm, 39.0), 400.0))
        self.glucose.appendleft({"date": int(t.timestamp() * 1000), "dateString": iso(t),
                                 "sgv": g, "glucose": g, "type": "sgv", "device": DEVICE})
        self._forget(step)
        bolus = 0.0
        if announced_g is not None and announced_g > 0:
            self.carbs.insert(0, {"carbs": round(float(announced_g), 1),
                                  "created_at": stamp(t), "eventType": "Carb Correction",
                                  "enteredBy": "aps-study"})
            p = self.profile
            want = (announced_g / p["carb_ratio"] + (g - p["min_bg"]) / p["sens"]
                    - self.iob_u)
            w = self._bolus(step, max(0.0, want))
            self.wizard_u += w
            bolus += w
        req = self.request(step)
        rep = self.worker.request("determine", **req)
        self.last_request, self.last_reply = req, rep
        s = rep["suggested"]
        self.iob_u = float(rep["iob"]["iob"])
        if "rate" in s and "duration" in s:
            self._set_temp(step, float(s["rate"]), float(s["duration"]))
        if s.get("units"):
            u = self._bolus(step, float(s["units"]))
            self.smb_u += u
            bolus += u
        cur = self.currenttemp(step)
        rate = cur["rate"] if cur["duration"] > 0 else self.scheduled_rate()
        return float(rate), float(bolus)
