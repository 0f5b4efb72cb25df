"""The paper's model, read independently of the code under test (straight from
``offline/configs/paper.yaml``; C∞ normalized here), and helpers that check against it:
what the plain-Python tests of the controller, the pump and the plant compare with."""

from __future__ import annotations

import itertools

import numpy as np
import yaml
from aps_offline.design import load_design
from aps_pump.buffer import PumpLogic
from conftest import PAPER_PATH as CONFIG

DESIGN = load_design(CONFIG)
SYSTEM = DESIGN.system
ALPHA = DESIGN.alpha

# ----- independent model data, straight from the YAML file ---------------------------------
_DOC = yaml.safe_load(CONFIG.read_text())
A = np.array(_DOC["A"], dtype=float)
B = np.array(_DOC["B"], dtype=float)
E = np.array(_DOC["E"], dtype=float)
CY = np.array(_DOC["C"], dtype=float)
X_LO, X_HI = (np.array(_DOC["state"][k], dtype=float) for k in ("lower", "upper"))
U_LO, U_HI = (np.array(_DOC["input"][k], dtype=float) for k in ("lower", "upper"))
W_LO, W_HI = (np.array(_DOC["disturbance"][k], dtype=float) for k in ("lower", "upper"))
N, M, P = A.shape[0], B.shape[1], E.shape[1]

#: Every vertex of the box W (for W = [0, 10]: the two values 0 and 10).
W_VERTICES = [np.array(v) for v in itertools.product(*zip(W_LO, W_HI))]

# C∞ with unit-norm rows, normalized here (not with Polytope.normalized).
_norms = np.linalg.norm(DESIGN.C.H, axis=1)
C_H = DESIGN.C.H / _norms[:, None]
C_h = DESIGN.C.h / _norms
#: Tolerance of the invariance check: 1e-6 x max |h| of C∞ (3e-5 mg/dL for the paper's set).
C_TOL = 1e-6 * np.max(np.abs(C_h))
#: Tolerance of the input check: 1e-9 x max |bound| of U (1e-7), the pump's own acceptance
#: tolerance, so that every input the controller emits is one the pump accepts.
U_TOL = 1e-9 * max(np.max(np.abs(U_LO)), np.max(np.abs(U_HI)))

POLICY_HORIZON = {
    "periodic": lambda x: 1,
    "self-triggered": lambda x: ALPHA,
    "loss-tolerant": lambda x: ALPHA - 1,
}


def in_C(x: np.ndarray, tol: float = C_TOL) -> bool:
    return bool(np.all(C_H @ x <= C_h + tol))


def c_violation(x: np.ndarray) -> float:
    return float(np.max(C_H @ x - C_h))


def in_U(u: np.ndarray, tol: float = U_TOL) -> bool:
    u = np.asarray(u, dtype=float).reshape(-1, M)
    return bool(np.all(np.isfinite(u)) and np.all(u >= U_LO - tol) and np.all(u <= U_HI + tol))


def step(x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    return A @ x + B @ np.atleast_1d(u) + E @ np.atleast_1d(w)


def rollout(x0: np.ndarray, inputs: np.ndarray, ws) -> list[np.ndarray]:
    """x_1 .. x_len(ws) open loop; steps beyond the inputs get the basal input u = 0."""
    xs, x = [], np.asarray(x0, dtype=float)
    for k, w in enumerate(ws):
        u = inputs[k] if k < len(inputs) else np.zeros(M)
        x = step(x, u, w)
        xs.append(x)
    return xs


def sample_inside(rng: np.random.Generator, k: int) -> list[np.ndarray]:
    """k states uniform in C∞ by rejection sampling in the state box (strictly inside C)."""
    out: list[np.ndarray] = []
    while len(out) < k:
        x = rng.uniform(X_LO, X_HI)
        if np.all(C_H @ x <= C_h):
            out.append(x)
    return out


def sample_outside(rng: np.random.Generator, k: int, margin: float = 1e-3) -> list[np.ndarray]:
    """k states of the state box clearly outside C∞, plus a few outside the box."""
    out: list[np.ndarray] = []
    while len(out) < k:
        x = rng.uniform(X_LO, X_HI)
        if c_violation(x) > margin:
            out.append(x)
    out += [X_HI + 10.0, X_LO - 25.0, np.array([0.0, 0.0, 45.0]), np.array([-31.0, 0.0, 0.0])]
    return out


def assert_robust(x0: np.ndarray, inputs: np.ndarray, horizon: int,
                  rng: np.random.Generator, n_random: int = 20) -> None:
    """Inputs in U, and x_1..x_L in C∞ for every vertex sequence of W and random ones, where
    L = len(inputs) >= horizon (inputs beyond the horizon, if any, must be robust too)."""
    assert inputs.ndim == 2 and inputs.shape[1] == M and inputs.shape[0] >= horizon
    assert in_U(inputs), f"input outside U: {inputs.ravel()}"
    L = inputs.shape[0]
    seqs = list(itertools.product(W_VERTICES, repeat=L))
    assert len(seqs) == len(W_VERTICES) ** L
    seqs += [list(rng.uniform(W_LO, W_HI, size=(L, P))) for _ in range(n_random)]
    for ws in seqs:
        for t, x in enumerate(rollout(x0, inputs, ws), start=1):
            assert in_C(x), (f"x_{t} leaves C∞ by {c_violation(x):.3g} (tol {C_TOL:.1g}) "
                             f"from x0 = {x0} with w = {np.ravel(ws)}")


# Test points: random states of C∞ and the vertices of C∞ (the hardest states).
_RNG = np.random.default_rng(20240611)
INSIDE = sample_inside(_RNG, 25) + list(DESIGN.C.vertices())
OUTSIDE = sample_outside(_RNG, 12)
PUMP_ACCEPT = PumpLogic(SYSTEM.U, SYSTEM.m)
