"""Units between the paper's linear model and a simglucose (UVa/Padova) virtual patient.

Pure functions, no simglucose import. The linear model (``offline/configs/paper.yaml``) is the
control-relevant model of van Heusden et al. (IEEE TBME 59(7), 2012) in controllable canonical
form::

    y(z) / u(z) = K z^-3 / ((1 - p1 z^-1) (1 - p2 z^-1)^2),   p1 = 0.98, p2 = 0.965, Ts = 5 min

with the paper's K = -2 per *model unit* of input. Mapping to a patient:

* **Glucose.** ``y = G - 110`` mg/dL, G the CGM reading (the model's set point is 110 mg/dL).
* **Gain.** The patient's gain from its total daily insulin TDI [U/day] (1800 rule, correction
  factor CF = 1800 / TDI mg/dL per U)::

      K_i = -60 (1 - p1) (1 - p2)^2 * F * 1800 / TDI      [mg/dL per (U/min)]

  with the input in U/min (simglucose's unit). The factor 60 is min/h: the model's steady-state
  gain ``K_i / ((1 - p1)(1 - p2)^2) = -F * 1800 / TDI`` mg/dL per U/h of sustained extra insulin,
  i.e. one correction factor per U/h. ``F`` is a safety factor, 1 by default (plain 1800 rule).
  This is our reading of van Heusden et al.'s personalization (reconstructed from secondary
  descriptions of that model, not from the original text).
* **Input.** The model input is insulin *deviation from the patient's basal* rate. Equating
  the paper's ``K u_model`` with the patient's ``K_i (rate - basal)`` gives the model unit::

      scale = K / K_i                                      [U/min per model unit]
      rate  = basal + scale * u_model                      [U/min]

  For TDI = 36.7 U/day (adolescent#001) one model unit is about 27.7 U/min, so the paper's
  U = [-10, 100] model units is far beyond any pump: the physical pump limits (no negative
  insulin, a maximum rate) are applied by the patient backend, see :func:`clip_rate`.
"""

from __future__ import annotations

import numpy as np
from aps_offline.system import glucose_deviation

#: van Heusden et al.'s poles (5-min sampling).
P1, P2 = 0.98, 0.965
#: The model's glucose set point [mg/dL].
SETPOINT_MG_DL = 110.0
#: simglucose's insulin conversion: 1 U = 6000 pmol.
PMOL_PER_U = 6000.0


def vh_gain(tdi_u_per_day: float, safety_factor: float = 1.0, p1: float = P1,
            p2: float = P2) -> float:
    """K_i = -60 (1-p1)(1-p2)^2 * F * 1800/TDI in mg/dL per (U/min); TDI in U/day."""
    if not tdi_u_per_day > 0:
        raise ValueError(f"total daily insulin must be > 0, got {tdi_u_per_day}")
    if not safety_factor > 0:
        raise ValueError(f"safety factor must be > 0, got {safety_factor}")
    return -60.0 * (1.0 - p1) * (1.0 - p2) ** 2 * safety_factor * 1800.0 / tdi_u_per_day


def steady_state_gain_per_u_per_h(k_i: float, p1: float = P1, p2: float = P2) -> float:
    """The model's steady-state glucose change [mg/dL] per U/h of sustained extra insulin."""
    return k_i / ((1.0 - p1) * (1.0 - p2) ** 2) / 60.0


def model_unit(k_model: float, tdi_u_per_day: float, safety_factor: float = 1.0) -> float:
    """U/min per model unit of input: ``K / K_i`` (positive when both gains are negative)."""
    s = k_model / vh_gain(tdi_u_per_day, safety_factor)
    if not s > 0:
        raise ValueError(f"model gain K = {k_model} must be negative like the patient's")
    return s


def to_rate(u_model: float, basal_u_per_min: float, scale: float) -> float:
    """Insulin rate [U/min] for an input in model units (deviation from basal)."""
    return basal_u_per_min + scale * float(u_model)


def to_model(rate_u_per_min: float, basal_u_per_min: float, scale: float) -> float:
    """Model-unit input for an insulin rate [U/min]: ``(rate - basal) / scale``."""
    return (float(rate_u_per_min) - basal_u_per_min) / scale


def clip_rate(rate_u_per_min: float, max_rate_u_per_min: float) -> float:
    """The rate a pump can deliver: within ``[0, max_rate]`` (no negative insulin)."""
    return float(np.clip(rate_u_per_min, 0.0, max_rate_u_per_min))


def deviation(glucose_mg_dl: float) -> float:
    """Glucose deviation of the model: ``G - 110`` mg/dL (one definition, in aps_offline)."""
    return glucose_deviation(glucose_mg_dl)


def basal_u_per_min(u2ss_pmol_per_kg_min: float, body_weight_kg: float) -> float:
    """A simglucose patient's steady-state basal rate [U/min] from ``u2ss`` and ``BW``
    (the simulator's own formula ``u2ss * BW / 6000``)."""
    return u2ss_pmol_per_kg_min * body_weight_kg / PMOL_PER_U


def check_vh_structure(A: np.ndarray, B: np.ndarray, C: np.ndarray, p1: float = P1,
                       p2: float = P2, tol: float = 1e-6) -> float:
    """Check that (A, B, C) is van Heusden's model in canonical form and return its K.

    Raises ValueError otherwise (the unit mapping is only meaningful for that model).
    """
    A, B, C = (np.asarray(M, dtype=float) for M in (A, B, C))
    row = np.array([p1 + 2 * p2, -(2 * p1 * p2 + p2 ** 2), p1 * p2 ** 2])
    expect_A = np.vstack([row, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    if A.shape != (3, 3) or not np.allclose(A, expect_A, atol=tol):
        raise ValueError("the system is not van Heusden's model (poles 0.98, 0.965, 0.965 in "
                         "controllable canonical form): the unit mapping does not apply")
    if B.shape != (3, 1) or B[1, 0] != 0 or B[2, 0] != 0 or not np.allclose(C, [[0, 0, 1]]):
        raise ValueError("expected B = [K, 0, 0]^T and C = [0, 0, 1]")
    return float(B[0, 0])
