"""The plant: ``x(t+1) = A x(t) + B u(t) + E w(t)`` with glucose ``110 + C x`` in mg/dL.

The physical quantity is the glucose G = 110 + C x in mg/dL (what the patient has and the
sensor reads); where C picks one state (``C = e_i``, the paper's canonical form), the plant
keeps that state as ``x_i = G - 110`` computed from the float G. That subtraction is exact
(Sterbenz: G and 110 within a factor 2, i.e. G in [55, 220] mg/dL), so a noise-free CGM that
sends G lets the controller recover x_i bit for bit, which the exact estimator
(:mod:`aps_controller.estimator`) needs: its error grows 1.68x per step from any ulp.

Sensor: the CGM reads ``G + v(t)`` with ``|v| <= v_max`` (``sensor_error_mg_dl``), v uniform
and seeded; v_max = 0 is a noise-free sensor.
"""

from __future__ import annotations

import numpy as np
from aps_offline.system import GLUCOSE_SETPOINT_MG_DL, System


class Plant:
    """Integrates the linear model one step at a time from ``x0`` with a known disturbance."""

    def __init__(self, system: System, disturbance: np.ndarray, x0: np.ndarray | None = None,
                 sensor_error_mg_dl: float = 0.0, seed: int = 0) -> None:
        self.system = system
        self.w = np.asarray(disturbance, dtype=float)
        self.x = np.zeros(system.n) if x0 is None else np.asarray(x0, dtype=float).copy()
        self.t = 0
        self.last_u = np.zeros(system.m)
        self._i = system.measured_state
        self.v_max = float(sensor_error_mg_dl)
        if not (np.isfinite(self.v_max) and self.v_max >= 0):
            raise ValueError(f"sensor error bound must be finite and >= 0, got {self.v_max}")
        n = len(self.w) + 1
        self.v = (np.random.default_rng([int(seed), 0x5E45]).uniform(-self.v_max, self.v_max, n)
                  if self.v_max > 0 else np.zeros(n))
        self._snap()

    def _snap(self) -> None:
        if self._i is not None:
            g = GLUCOSE_SETPOINT_MG_DL + self.x[self._i]
            self.x[self._i] = g - GLUCOSE_SETPOINT_MG_DL

    def disturbance(self, t: int) -> np.ndarray:
        """w(t) of the scenario."""
        return self.w[t]

    def glucose(self) -> float:
        """True glucose of the current state in mg/dL."""
        return self.system.glucose(self.x)

    def cgm(self) -> float:
        """What the CGM reads now [mg/dL]: glucose plus the bounded sensor error v(t)."""
        return self.glucose() + float(self.v[min(self.t, len(self.v) - 1)])

    def advance(self, u: np.ndarray) -> np.ndarray:
        """Apply u(t) and w(t); returns x(t+1)."""
        u = np.asarray(u, dtype=float).reshape(self.system.m)
        self.x = self.system.step(self.x, u, self.w[self.t])
        self._snap()
        self.last_u = u
        self.t += 1
        return self.x
