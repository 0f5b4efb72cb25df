"""The model state from CGM glucose and delivered insulin (a real CGM measures glucose only).

The controller needs the full state x of ``x(t+1) = A x + B u + E w``, ``y = C x``, but the
CGM sends glucose samples ``G(t) = 110 + y(t) + v(t)`` (mg/dL) and the pump reports the inputs
it delivered. For the paper's canonical form (``C = E = [0 0 1]``) x3 is glucose now and x2,
x1 glucose 5 and 10 min ahead, fixed by insulin already delivered. The estimate, step by step:

1. **Initial condition.** x̂(0) = ``x0`` when given, else a flat glucose history
   (y0, ..., y0): exact when the run starts at rest, as the paper's scenario does (x0 = 0).
2. **Predict** with the plant's own arithmetic: p = ``System.step(x̂, u, w̄)`` (w̄ = 0 for
   ``exact``, the nominal meal otherwise), u the delivered input.
3. **Correct** with the new sample's deviation y = G - 110 (exact in floating point for
   G in [55, 220] mg/dL):

   * ``exact``: overwrite the measured state with y (``C = e_i``); the other states keep the
     prediction. With v = 0 and the plant's arithmetic this reproduces the state bit for
     bit: rows 1..n-1 of A x + B u do not see w (E = e_i), and x_i is measured. The error
     dynamics are those of the disturbance channel's zeros, ``e⁺ = M e`` on (x1, x2) with
     M = [[2.91, -2.822625], [1, 0]] (|λ| = 1.68): a one-ulp difference from the plant
     would grow 1.68x per step, so the estimator must see exactly what the plant computed —
     it does, and any sensor noise or wrong input makes it diverge (``aps_offline.output_feedback``).
   * ``kalman``: x̂ = p + L (y - C p), L the steady-state Kalman gain for process noise
     E σw² Eᵀ and measurement noise σv² (stable; error of order W: the patient backend).
   * ``deadbeat``: x̂ from the last n samples and the inputs between them (exact without
     disturbance; differencing amplifies noise).
4. **Missing sample** (a gap the CGM could not backfill): predict only, and count it.
5. **Missing delivery report**: the caller passes the scheduled input and flags it; the
   estimate counts how many inputs were assumed.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from aps_offline.system import System
from scipy.linalg import solve_discrete_are

KINDS = ("exact", "kalman", "deadbeat")
#: Default measurement-noise standard deviation [mg/dL] (simglucose GuardianRT, measured).
SIGMA_V = 11.7
#: Default process-noise standard deviation [model meal units]: uniform on W = [0, 10].
SIGMA_W = 10.0 / np.sqrt(12.0)


class StateEstimator:
    """Builds x̂(t) from y(0..t) and u(0..t-1); call :meth:`update` once per step, in order.

    ``system``: the model (its :meth:`~aps_offline.system.System.step` is the prediction);
    ``kind``: one of :data:`KINDS`; ``x0``: the assumed initial state (None: flat history);
    ``sigma_v`` [mg/dL], ``sigma_w`` [model units]: Kalman noise levels; ``w_nominal``: the
    disturbance the ``kalman``/``deadbeat`` prediction assumes (default 0).
    """

    def __init__(self, system: System, kind: str = "exact", x0: np.ndarray | None = None,
                 sigma_v: float = SIGMA_V, sigma_w: float = SIGMA_W,
                 w_nominal: float = 0.0) -> None:
        if kind not in KINDS:
            raise ValueError(f"unknown estimator {kind!r}; expected one of {', '.join(KINDS)}")
        self.system, self.kind = system, kind
        self.A, self.B, self.C, self.E = (np.asarray(M, dtype=float)
                                          for M in (system.A, system.B, system.C, system.E))
        self.n, self.m = self.B.shape
        self.x0 = None if x0 is None else np.asarray(x0, dtype=float).reshape(self.n)
        self.w_nominal = np.full(self.E.shape[1], 0.0 if kind == "exact" else float(w_nominal))
        self.x: np.ndarray | None = None
        self.step = -1  # step of the current estimate
        self.missing_samples = 0
        self.assumed_inputs = 0
        self.samples_used = 0
        self._i = system.measured_state
        if kind == "exact" and self._i is None:
            raise ValueError("the exact estimator needs a single output that is one state "
                             "(C = e_i)")
        if kind == "kalman":
            Q = self.E @ self.E.T * sigma_w ** 2
            R = np.atleast_2d(sigma_v ** 2)
            P = solve_discrete_are(self.A.T, self.C.T, Q, R)  # prior covariance
            S = self.C @ P @ self.C.T + R
            self.L = P @ self.C.T @ np.linalg.inv(S)
        elif kind == "deadbeat":
            n = self.n
            O = np.vstack([self.C @ np.linalg.matrix_power(self.A, k) for k in range(n)])
            if np.linalg.matrix_rank(O) < n:
                raise ValueError("(A, C) is not observable: no deadbeat estimator")
            self._Oinv = np.linalg.inv(O)
            self._ys: deque[float] = deque(maxlen=n)
            self._us: deque[np.ndarray] = deque(maxlen=n - 1)

    def update(self, y: float | None, u_prev: np.ndarray | None = None,
               assumed: bool = False) -> np.ndarray:
        """The estimate of the next step after sample ``y`` (glucose deviation [mg/dL]; None
        when the sample is missing); ``u_prev`` is the input delivered since the previous
        sample (ignored for the first call); ``assumed``: it is the scheduled input, no
        delivery report came."""
        if self.x is None:
            if y is None:
                raise ValueError("the first sample is needed to start the estimate")
            y = float(y)
            self.x = self.x0.copy() if self.x0 is not None else np.full(self.n, y)
            if self._i is not None and self.x0 is None:
                self.x[self._i] = y
            if self.kind == "deadbeat":
                self._ys.clear()
                self._us.clear()
                for _ in range(self.n - 1):
                    self._ys.append(y)
                    self._us.append(np.zeros(self.m))
                self._ys.append(y)
            self.step = 0
            self.samples_used = 1
            return self.x.copy()
        u = (np.zeros(self.m) if u_prev is None
             else np.asarray(u_prev, dtype=float).reshape(self.m))
        self.assumed_inputs += int(assumed)
        self.step += 1
        p = self.system.step(self.x, u, self.w_nominal)
        if y is None:
            self.missing_samples += 1
            self.x = p
            if self.kind == "deadbeat":  # keep the window consistent: predicted output
                self._ys.append(float((self.C @ p)[0]))
                self._us.append(u)
            return self.x.copy()
        y = float(y)
        self.samples_used += 1
        if self.kind == "exact":
            p[self._i] = y
            self.x = p
        elif self.kind == "kalman":
            self.x = p + self.L[:, 0] * (y - float((self.C @ p)[0]))
        else:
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

    # ----- restart ------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """What to keep across a controller restart."""
        s = {"x": None if self.x is None else self.x.tolist(), "step": self.step,
             "missing_samples": self.missing_samples, "assumed_inputs": self.assumed_inputs,
             "samples_used": self.samples_used}
        if self.kind == "deadbeat" and self.x is not None:
            s["ys"] = list(self._ys)
            s["us"] = [u.tolist() for u in self._us]
        return s

    def restore(self, s: dict) -> None:
        """Restore a :meth:`snapshot`."""
        if s.get("x") is None:
            return
        self.x = np.asarray(s["x"], dtype=float)
        self.step = int(s["step"])
        self.missing_samples = int(s.get("missing_samples", 0))
        self.assumed_inputs = int(s.get("assumed_inputs", 0))
        self.samples_used = int(s.get("samples_used", 0))
        if self.kind == "deadbeat":
            self._ys = deque((float(v) for v in s.get("ys", [])), maxlen=self.n)
            self._us = deque((np.asarray(u, dtype=float) for u in s.get("us", [])),
                             maxlen=self.n - 1)
