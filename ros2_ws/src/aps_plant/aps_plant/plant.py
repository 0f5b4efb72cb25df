"""The plant: ``x(t+1) = A x(t) + B u(t) + E w(t)`` with glucose ``110 + C x`` in mg/dL."""

from __future__ import annotations

import numpy as np
from aps_offline.system import System


class Plant:
    """Integrates the linear model one step at a time from ``x0`` with a known disturbance."""

    def __init__(self, system: System, disturbance: np.ndarray, x0: np.ndarray | None = None):
        self.system = system
        self.w = np.asarray(disturbance, dtype=float)
        self.x = np.zeros(system.n) if x0 is None else np.asarray(x0, dtype=float).copy()
        self.t = 0
        self.last_u = np.zeros(system.m)

    def disturbance(self, t: int) -> np.ndarray:
        """w(t) of the scenario."""
        return self.w[t]

    def glucose(self) -> float:
        """Glucose of the current state in mg/dL."""
        return self.system.glucose(self.x)

    def advance(self, u: np.ndarray) -> np.ndarray:
        """Apply u(t) and w(t); returns x(t+1)."""
        u = np.asarray(u, dtype=float).reshape(self.system.m)
        self.x = self.system.step(self.x, u, self.w[self.t])
        self.last_u = u
        self.t += 1
        return self.x
