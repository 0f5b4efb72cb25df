"""Open-loop prediction over a horizon: the stacked form of the paper's eq. (5).

    x_t = A^t x0 + sum_{i<t} A^{t-1-i} B u_i + sum_{i<t} A^{t-1-i} E w_i,   t = 1..j

stacked as ``x̂ = Phi x0 + Gamma û + Psi ŵ`` with ``x̂ = [x_1; ...; x_j]``,
``û = [u_0; ...; u_{j-1}]`` and ``ŵ = [w_0; ...; w_{j-1}]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .system import System


@dataclass(frozen=True)
class Prediction:
    """``Phi`` (j*n x n), ``Gamma`` (j*n x j*m), ``Psi`` (j*n x j*p) for horizon ``j``."""

    j: int
    Phi: np.ndarray
    Gamma: np.ndarray
    Psi: np.ndarray


def prediction_matrices(system: System, j: int) -> Prediction:
    """Build the stacked prediction matrices of horizon ``j >= 1``."""
    if j < 1:
        raise ValueError("horizon j must be >= 1")
    n, m, p = system.n, system.m, system.p
    Apow = [np.eye(n)]
    for _ in range(j):
        Apow.append(system.A @ Apow[-1])
    Phi = np.vstack([Apow[t] for t in range(1, j + 1)])
    Gamma = np.zeros((j * n, j * m))
    Psi = np.zeros((j * n, j * p))
    for t in range(1, j + 1):
        r = slice((t - 1) * n, t * n)
        for i in range(t):
            Gamma[r, i * m:(i + 1) * m] = Apow[t - 1 - i] @ system.B
            Psi[r, i * p:(i + 1) * p] = Apow[t - 1 - i] @ system.E
    return Prediction(j, Phi, Gamma, Psi)
