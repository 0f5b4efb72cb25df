"""A patient's design file (``aps-design identify``) and the two states the clinical
controller keeps from the 5-min CGM samples and the delivered insulin.

* :class:`RobustState` ``z = (e, r)``, the state of the robust system in the design file:
  ``e(t+1) = pe e(t) + ke u(t)`` from the delivered temp-basal deviation u [U/h above basal]
  (boluses excluded: they belong to the meal they cover), and ``r(t) = CGM(t) - Gb - e(t)``.
  Exact: ``z(t+1) = A z(t) + B u(t) + E w(t)`` holds with ``w(t) = r(t+1)``, so z leaves C∞
  only when the residual left W.
* :class:`Predictor`, a steady-state Kalman filter on the identified model (insulin channel
  ``K z^-3/((1-p1 z^-1)(1-p2 z^-1)^2)`` driven by all insulin above basal including boluses, meal
  channel ``Km z^-d/((1-q1 z^-1)(1-q2 z^-1))`` driven by the announced carbohydrate) plus an
  output disturbance ``δ`` with a damped trend ``s`` (``δ⁺ = δ + s``, ``s⁺ = φ s + η``, a
  random walk on δ too). Its state carries the insulin and carbohydrate on board, so its free
  response is the glucose they will still cause plus the current offset and a trend that
  dies out (at most ``φ/(1-φ)`` steps of it); the controller's long-horizon cost uses it.
  The process noise enters only δ and s, never the insulin and meal chains: those are driven
  by the known inputs alone (noise there, through poles near 1, turned CGM noise into
  predicted swings of hundreds of mg/dL over 3 h and the plan dosed insulin into lows).

Like the paper's controller's estimator (:mod:`aps_controller.estimator`), these are updated
at every CGM sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import solve_discrete_are

#: Measurement noise [mg/dL] (simglucose GuardianRT): the Kalman filter's of the paper's
#: controller too.
from .estimator import SIGMA_V

#: Process noise [mg/dL per step] of the output offset δ and of its trend s, and the trend's
#: damping φ per step (a trend seen now is extrapolated for about 1/(1-φ) steps, not 3 h).
SIGMA_P = (1.0, 0.5)
TREND_DAMPING = 0.9
#: Largest magnitude of any number of a design file (gains, rates, ratios, glucose).
DESIGN_LIMIT = 1e6


@dataclass(frozen=True)
class PatientDesign:
    """Everything of one ``designs/<patient>.yaml`` the controller needs."""

    path: str
    patient: str
    gb: float
    basal_u_per_h: float
    cr: float
    cf: float
    pump: str
    K: float
    p1: float
    p2: float
    Km: float
    q1: float
    q2: float
    d: int
    pe: float
    ke: float
    coverage: float
    doc: dict

    @classmethod
    def load(cls, path: str | Path) -> PatientDesign:
        """Read a design file; a ConfigError (one line) when it is not one."""
        from aps_offline.system import ConfigError, read_yaml_mapping

        doc, _, src = read_yaml_mapping(path)
        try:
            pat, ide = doc["patient"], doc["identified"]
            ins, meal, fo = ide["insulin"], ide["meal"], ide["first_order"]
            des = cls(str(path), str(pat["name"]), float(pat["gb_mg_dl"]),
                      float(pat["basal_u_per_h"]), float(pat["cr_g_per_u"]),
                      float(pat["cf_mg_dl_per_u"]), str(pat.get("pump", "Insulet")),
                      float(ins["K"]), float(ins["p1"]), float(ins["p2"]), float(meal["Km"]),
                      float(meal["q1"]), float(meal["q2"]), int(meal["d"]), float(fo["pe"]),
                      float(fo["ke"]), float(doc["design"]["coverage"]), doc)
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            what = f"missing {exc}" if isinstance(exc, KeyError) else type(exc).__name__
            raise ConfigError("patient/identified/design", f"not a design file ({what})",
                              src) from None
        # Every number finite and within DESIGN_LIMIT in magnitude; the dosing ones > 0.
        for name in ("gb", "basal_u_per_h", "cr", "cf", "K", "p1", "p2", "Km", "q1", "q2",
                     "pe", "ke", "coverage"):
            v = getattr(des, name)
            if not abs(v) <= DESIGN_LIMIT:
                raise ConfigError(name, f"must be finite and in [-{DESIGN_LIMIT:g}, "
                                  f"{DESIGN_LIMIT:g}]", src)
        for name in ("gb", "basal_u_per_h", "cr", "cf"):
            if not getattr(des, name) > 0:
                raise ConfigError(name, "must be > 0", src)
        if not 0 <= des.d <= 1000:
            raise ConfigError("identified.meal.d", "must be an integer delay in [0, 1000] steps",
                              src)
        return des

    @property
    def tdi_u_per_day(self) -> float:
        """The patient's total daily insulin [U/day] of the file (``patient.tdi_u_per_day``,
        simglucose's table); inf when the file has none."""
        v = (self.doc.get("patient") or {}).get("tdi_u_per_day")
        return math.inf if v is None else float(v)

    def system(self):
        """The robust system (aps_offline.system.System) of the file."""
        from aps_offline.system import system_from_dict

        return system_from_dict(self.doc, self.path)

    def predictor_matrices(self, phi: float = TREND_DAMPING
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) of the predictor: state (insulin 3, meal max(2, d), offset δ, trend s),
        inputs (insulin above basal [U/h], carbohydrate [g/step]), output glucose deviation
        from Gb [mg/dL] (insulin and meal channels plus δ)."""
        den = np.polymul([1.0, -self.p1], np.polymul([1.0, -self.p2], [1.0, -self.p2]))
        Ai = np.array([-den[1:], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        nm = max(2, self.d)
        dm = np.polymul([1.0, -self.q1], [1.0, -self.q2])
        Am = np.zeros((nm, nm))
        Am[0, :2] = -dm[1:]
        Am[1:, :-1] = np.eye(nm - 1)
        n = 3 + nm + 2
        A = np.zeros((n, n))
        A[:3, :3], A[3:3 + nm, 3:3 + nm] = Ai, Am
        A[-2, -2], A[-2, -1], A[-1, -1] = 1.0, 1.0, float(phi)
        B = np.zeros((n, 2))
        B[0, 0], B[3, 1] = self.K, 1.0
        C = np.zeros((1, n))
        C[0, 2], C[0, 3 + self.d - 1], C[0, -2] = 1.0, self.Km, 1.0
        return A, B, C


class RobustState:
    """z = (e, r) from the delivered temp basal and the CGM (see the module docstring)."""

    def __init__(self, des: PatientDesign, cgm0: float) -> None:
        self.des = des
        self.e = 0.0
        self.r = float(cgm0) - des.gb

    @property
    def z(self) -> np.ndarray:
        """The state (e, r) [mg/dL]."""
        return np.array([self.e, self.r])

    def update(self, u_temp_u_per_h: float, cgm: float) -> float:
        """Advance by the delivered temp-basal deviation of the last step, take the new CGM
        sample; returns the realized disturbance w = r(t+1) [mg/dL]."""
        self.e = self.des.pe * self.e + self.des.ke * float(u_temp_u_per_h)
        self.r = float(cgm) - self.des.gb - self.e
        return self.r


class Predictor:
    """Steady-state Kalman filter on the identified insulin + meal model."""

    def __init__(self, des: PatientDesign, cgm0: float, sigma_v: float = SIGMA_V,
                 sigma_p: tuple[float, float] = SIGMA_P) -> None:
        self.A, self.B, self.C = des.predictor_matrices()
        n = self.A.shape[0]
        Q = np.zeros((n, n))
        Q[-2:, -2:] = np.diag(np.square(sigma_p))  # only the offset and its trend
        P = solve_discrete_are(self.A.T, self.C.T, Q, np.atleast_2d(sigma_v ** 2))
        S = float((self.C @ P @ self.C.T)[0, 0]) + sigma_v ** 2
        self.L = (P @ self.C.T)[:, 0] / S
        self.gb = des.gb
        # Start at the sample: nothing on board (steady state on basal), the offset δ = y0.
        self.x = np.zeros(n)
        self.x[-2] = float(cgm0) - des.gb

    def update(self, insulin_u_per_h: float, carbs_g: float, cgm: float) -> np.ndarray:
        """One step with the delivered insulin above basal (boluses included, U/h) and the
        announced carbohydrate of the last step; then correct with the new CGM sample."""
        xp = self.A @ self.x + self.B @ np.array([insulin_u_per_h, carbs_g])
        self.x = xp + self.L * (float(cgm) - self.gb - float((self.C @ xp)[0]))
        return self.x.copy()

    def glucose(self) -> float:
        """The filtered glucose now [mg/dL]."""
        return self.gb + float((self.C @ self.x)[0])
