"""The control-relevant model of one patient and its identification (no ROS, no simglucose).

Glucose deviation ``y = G - Gb`` [mg/dL] (Gb: the patient's steady state on basal), 5-min steps,
two input channels:

* **insulin** (the paper's structure, van Heusden et al.): ``u`` = insulin rate above basal
  [U/h] (a bolus of B U in one step is ``u = 12 B``)::

      y_i(z) = K z^-3 / ((1 - p1 z^-1)(1 - p2 z^-1)^2) u(z)            K [mg/dL per U/h]

* **meal** (a richer channel, because carbohydrate reaches plasma faster than insulin acts):
  ``c`` = carbohydrate eaten in the step [g]::

      y_m(z) = Km z^-d / ((1 - q1 z^-1)(1 - q2 z^-1)) c(z)             Km [mg/dL per g]

``y = y_i + y_m``. Identification is output-error least squares (``scipy.optimize.
least_squares``, trust-region reflective, bounds on the poles, multistart over a fixed grid so
that it is deterministic): the insulin channel on a day of insulin excursions without meals,
then the meal channel on a day of bolused meals with the insulin channel fixed. Fit quality is
``NRMSE = ||y - ŷ||_2 / ||y - mean(y)||_2`` (1 = no better than the mean, 0 = exact).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

#: Bounds of the identified poles.
POLE_BOUNDS = (0.5, 0.999)
MEAL_DELAYS = (1, 2, 3, 4, 5, 6, 7, 8)


@dataclass(frozen=True)
class InsulinModel:
    """``K z^-3 / ((1 - p1 z^-1)(1 - p2 z^-1)^2)``, input U/h above basal, output mg/dL."""

    K: float
    p1: float
    p2: float

    @property
    def den(self) -> np.ndarray:
        """Denominator coefficients in z^-1: ``[1, a1, a2, a3]``."""
        return np.polymul([1.0, -self.p1], np.polymul([1.0, -self.p2], [1.0, -self.p2]))

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """y_i(t), t = 0..len(u), from rest (zero initial state)."""
        u = np.append(np.asarray(u, dtype=float), 0.0)
        return lfilter([0.0, 0.0, 0.0, self.K], self.den, u)

    def steady_state_gain(self) -> float:
        """mg/dL per U/h of sustained extra insulin: ``K / ((1 - p1)(1 - p2)^2)``."""
        return self.K / float(np.sum(self.den))

    def canonical(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) in the paper's controllable canonical form: x = (y(t+2), y(t+1), y(t))
        without disturbance, ``x1+ = -a·x + K u``, ``x2+ = x1``, ``x3+ = x2``, ``y = x3``."""
        a = self.den[1:]
        A = np.array([-a, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        return A, np.array([[self.K], [0.0], [0.0]]), np.array([[0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class MealModel:
    """``Km z^-d / ((1 - q1 z^-1)(1 - q2 z^-1))``, input g per step, output mg/dL."""

    Km: float
    q1: float
    q2: float
    d: int

    @property
    def den(self) -> np.ndarray:
        """Denominator coefficients in z^-1."""
        return np.polymul([1.0, -self.q1], [1.0, -self.q2])

    def simulate(self, c: np.ndarray) -> np.ndarray:
        """y_m(t), t = 0..len(c), from rest."""
        c = np.append(np.asarray(c, dtype=float), 0.0)
        b = np.zeros(self.d + 1)
        b[self.d] = self.Km
        return lfilter(b, self.den, c)

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) of a minimal-delay realization with n = max(2, d) states."""
        n = max(2, self.d)
        a = np.zeros(n)
        a[:2] = self.den[1:]
        A = np.zeros((n, n))
        A[0] = -a
        A[1:, :-1] = np.eye(n - 1)
        B = np.zeros((n, 1))
        B[0, 0] = 1.0
        C = np.zeros((1, n))
        C[0, self.d - 1] = self.Km
        return A, B, C


def nrmse(y: np.ndarray, yhat: np.ndarray) -> float:
    """``||y - ŷ|| / ||y - mean(y)||`` (dimensionless)."""
    y, yhat = np.asarray(y, dtype=float), np.asarray(yhat, dtype=float)
    den = float(np.linalg.norm(y - y.mean()))
    return float(np.linalg.norm(y - yhat)) / den if den > 0 else float("inf")


def fit_insulin(y: np.ndarray, u: np.ndarray, k_guess: float = -1.0) -> InsulinModel:
    """Output-error fit of (K, p1, p2) to y (len(u)+1 samples, deviations) from u [U/h].

    Deterministic multistart over a 3 x 3 grid of pole guesses; the best residual wins.
    """
    y = np.asarray(y, dtype=float)
    lo, hi = POLE_BOUNDS

    def res(th: np.ndarray) -> np.ndarray:
        return InsulinModel(th[0], th[1], th[2]).simulate(u) - y

    best = None
    for p1 in (0.95, 0.98, 0.99):
        for p2 in (0.9, 0.95, 0.97):
            # Scale K so that the guess matches the data's largest excursion.
            unit = InsulinModel(-1.0, p1, p2).simulate(u)
            peak = float(np.max(np.abs(unit))) or 1.0
            k0 = -float(np.max(np.abs(y))) / peak if np.any(y) else k_guess
            r = least_squares(res, [k0, p1, p2], bounds=([-np.inf, lo, lo], [0.0, hi, hi]),
                              method="trf", x_scale=[abs(k0) or 1.0, 0.01, 0.01])
            if best is None or r.cost < best.cost:
                best = r
    return InsulinModel(*map(float, best.x))


def fit_meal(y: np.ndarray, c: np.ndarray) -> MealModel:
    """Output-error fit of (Km, q1, q2) and the delay d in :data:`MEAL_DELAYS` to y."""
    y = np.asarray(y, dtype=float)
    lo, hi = POLE_BOUNDS
    best, best_d = None, 1
    for d in MEAL_DELAYS:
        def res(th: np.ndarray, d: int = d) -> np.ndarray:
            return MealModel(th[0], th[1], th[2], d).simulate(c) - y

        for q1, q2 in ((0.9, 0.95), (0.95, 0.98), (0.8, 0.97)):
            unit = MealModel(1.0, q1, q2, d).simulate(c)
            peak = float(np.max(np.abs(unit))) or 1.0
            k0 = max(float(np.max(y)), 1.0) / peak
            r = least_squares(res, [k0, q1, q2], bounds=([0.0, lo, lo], [np.inf, hi, hi]),
                              method="trf", x_scale=[k0, 0.01, 0.01])
            if best is None or r.cost < best.cost:
                best, best_d = r, d
    return MealModel(float(best.x[0]), float(best.x[1]), float(best.x[2]), best_d)
