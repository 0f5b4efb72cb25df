"""The model state from CGM glucose and delivered insulin (a real CGM measures glucose only).

The paper's controller needs the full state x of ``x(t+1) = A x + B u + E w``, ``y = C x``.
For van Heusden's model in controllable canonical form (``C = [0 0 1]``, ``E = [0 0 1]``,
relative degree 3) the state has a plain meaning: with w = 0,

    x3(t) = y(t),   x2(t) = y(t+1),   x1(t) = y(t+2)

glucose deviation now and one and two steps (5 and 10 min) ahead: the input reaches y only
after three steps, so x(t) is fixed by the insulin already delivered. Two estimators, driven by
the glucose deviation ``y = CGM - 110`` of every 5-min CGM sample and the insulin actually
delivered (model units):

``deadbeat``
    Exact for the model without disturbance or noise: x(t) from the last n samples
    y(t-n+1..t) and the inputs between them, ``x(t-n+1) = O^-1 (Y - T U)`` with the
    observability matrix O, then propagated to t. Differencing amplifies CGM noise.
``kalman`` (default)
    Steady-state Kalman filter: predict with ``A x + B u + E w̄`` (w̄ = 0, no meal
    announced), correct with the gain L of the discrete Riccati equation for process noise
    ``E σw² Eᵀ`` and measurement noise σv². Defaults: σw = 10/√12 (the spread of a uniform w
    in the paper's W = [0, 10]) and σv = 11.7 mg/dL (the standard deviation of simglucose's
    GuardianRT noise model, measured over 20 days of its generator).

Both start from a flat history, x(0) = (y0, y0, y0).
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.linalg import solve_discrete_are

KINDS = ("kalman", "deadbeat")
#: Default measurement-noise standard deviation [mg/dL] (simglucose GuardianRT, measured).
SIGMA_V = 11.7
#: Default process-noise standard deviation [model meal units]: uniform on W = [0, 10].
SIGMA_W = 10.0 / np.sqrt(12.0)


class StateEstimator:
    """Builds x(t) from y(0..t) and u(0..t-1); call :meth:`update` once per sample."""

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, E: np.ndarray,
                 kind: str = "kalman", sigma_v: float = SIGMA_V, sigma_w: float = SIGMA_W,
                 w_nominal: float = 0.0) -> None:
        if kind not in KINDS:
            raise ValueError(f"unknown estimator {kind!r}; expected one of {', '.join(KINDS)}")
        self.A, self.B, self.C, self.E = (np.asarray(M, dtype=float) for M in (A, B, C, E))
        self.n, self.m = self.B.shape
        self.kind = kind
        self.w_nominal = np.full(self.E.shape[1], float(w_nominal))
        self.x: np.ndarray | None = None
        if kind == "kalman":
            Q = self.E @ self.E.T * sigma_w ** 2
            R = np.atleast_2d(sigma_v ** 2)
            P = solve_discrete_are(self.A.T, self.C.T, Q, R)  # prior covariance
            S = self.C @ P @ self.C.T + R
            self.L = P @ self.C.T @ np.linalg.inv(S)
        else:
            n = self.n
            O = np.vstack([self.C @ np.linalg.matrix_power(self.A, k) for k in range(n)])
            if np.linalg.matrix_rank(O) < n:
                raise ValueError("(A, C) is not observable: no deadbeat estimator")
            self._Oinv = np.linalg.inv(O)
            self._ys: deque[float] = deque(maxlen=n)
            self._us: deque[np.ndarray] = deque(maxlen=n - 1)

    def update(self, y: float, u_prev: np.ndarray | None = None) -> np.ndarray:
        """The estimate after sample ``y`` (glucose deviation, mg/dL); ``u_prev`` is the input
        delivered since the previous sample (None for the first sample)."""
        y = float(y)
        if self.x is None or u_prev is None:
            self.x = np.full(self.n, y)
            if self.kind == "deadbeat":
                self._ys.clear()
                self._us.clear()
                for _ in range(self.n - 1):
                    self._ys.append(y)
                    self._us.append(np.zeros(self.m))
                self._ys.append(y)
            return self.x.copy()
        u = np.asarray(u_prev, dtype=float).reshape(self.m)
        if self.kind == "kalman":
            xp = self.A @ self.x + self.B @ u + self.E @ self.w_nominal
            self.x = xp + self.L[:, 0] * (y - float((self.C @ xp)[0]))
            return self.x.copy()
        self._ys.append(y)
        self._us.append(u)
        self.x = self._deadbeat(list(self._ys), list(self._us))
        return self.x.copy()

    def _deadbeat(self, ys: list[float], us: list[np.ndarray]) -> np.ndarray:
        """x(t) from y(t-n+1..t) and u(t-n+1..t-1), disturbance-free."""
        n, A, B, C = self.n, self.A, self.B, self.C
        # y(t-n+1+k) = C A^k x0 + sum_{i<k} C A^{k-1-i} B u_i
        Y = np.array(ys, dtype=float)
        for k in range(n):
            for i in range(k):
                Y[k] -= float((C @ np.linalg.matrix_power(A, k - 1 - i) @ B @ us[i])[0])
        x = self._Oinv @ Y
        for u in us:
            x = A @ x + B @ u
        return x
