"""aps_plant.patient_ode: the same UVa/Padova model as simglucose's, only faster.

Compared against simglucose's own ``T1DPatient.model`` (the reference, not our code): the
right-hand side at random states (every branch: eating or not, renal excretion on/off,
negative states clamped), and whole trajectories integrated by the same dopri5.
Tolerance: relative 1e-9 per state (scale-aware: |a - b| <= 1e-9 * max(|a|, 1e-6)); the two
differ only by rounding (math.tanh vs np.tanh, Python vs numpy float arithmetic).
"""

from __future__ import annotations

import numpy as np
import pytest
from aps_plant.patient import make_patient, patient_names
from aps_plant.patient_ode import bind
from simglucose.patient.t1dpatient import Action, T1DPatient

RTOL = 1e-9
FLOOR = 1e-6


def close(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return bool(np.all(np.abs(a - b) <= RTOL * np.maximum(np.abs(a), FLOOR)))


@pytest.mark.parametrize("name", ["adolescent#003", "adult#001", "child#010"])
def test_rhs_equals_simglucose_model_at_random_states(name):
    ref = make_patient(name, fast=False)
    params = ref._params
    f = bind(params)
    rng = np.random.default_rng(7)
    x0 = np.asarray(ref.init_state, float)
    branches = set()
    for _ in range(400):
        # States around the steady state, some driven negative (the model's clamps), and
        # meals in progress or not (Dbar > 0 or 0).
        x = x0 * rng.uniform(0.0, 3.0, 13) + rng.normal(0.0, 1.0, 13) * (rng.random(13) < 0.2)
        x[:3] = rng.uniform(0, 8e4, 3) * (rng.random() < 0.7)
        action = Action(CHO=float(rng.choice([0.0, 5.0, 2.5])),
                        insulin=float(rng.uniform(0.0, 0.5)))
        qsto = float(rng.choice([0.0, rng.uniform(0, 8e4)]))
        food = float(rng.choice([0.0, rng.uniform(0, 90)]))
        want = T1DPatient.model(0.0, x, action, params, qsto, food)
        got = f(0.0, x, action, params, qsto, food)
        assert close(got, want), (x, action, qsto, food)
        branches.add((qsto + food > 0, x[3] > params.ke2, bool(np.any(x < 0))))
    assert len(branches) >= 6  # the draws exercised the branches


def _day(patient, basal: float) -> np.ndarray:
    """One day at 1-min steps: three meals, two boluses, a 1 h suspension."""
    out = []
    for m in range(1440):
        cho = {420: 45.0, 720: 70.0, 1110: 55.0}.get(m, 0.0)
        ins = 0.0 if 180 <= m < 240 else basal
        ins += {421: 4.0, 721: 6.0}.get(m, 0.0)
        patient.step(Action(CHO=cho, insulin=ins))
        out.append(np.array(patient.state, float))
    return np.array(out)


@pytest.mark.parametrize("name", ["adolescent#001", "adult#007", "child#002"])
def test_fast_patient_trajectory_equals_simglucose(name):
    ref, fast = make_patient(name, fast=False), make_patient(name)
    assert type(ref) is T1DPatient and isinstance(fast, T1DPatient)
    assert type(fast) is not T1DPatient
    basal = ref._params.u2ss * ref._params.BW / 6000
    a, b = _day(ref, basal), _day(fast, basal)
    assert a[:, 12].max() > a[0, 12] * 1.1  # the meals moved glucose: not a flat day
    assert close(b, a)
    assert fast.observation.Gsub == pytest.approx(ref.observation.Gsub, rel=RTOL)


def test_every_patient_has_the_parameters_the_rhs_reads():
    for name in patient_names():
        bind(make_patient(name, fast=False)._params)  # raises AttributeError if one is missing
