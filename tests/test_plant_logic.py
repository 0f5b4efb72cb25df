"""Plain-Python tests of the plant (no ROS): disturbance scenarios (deterministic, inside
W, validated) and the linear model's step.

Expected values are computed independently of the code under test (:mod:`paper_model`: the model
read straight from ``offline/configs/paper.yaml``, trajectories simulated with numpy).
"""

from __future__ import annotations

import numpy as np
import pytest
from aps_offline.system import ConfigError
from aps_plant.plant import Plant
from aps_plant.scenario import disturbance_sequence, load_scenario
from conftest import SCENARIOS
from paper_model import (
    CY,
    SYSTEM,
    U_HI,
    U_LO,
    W_HI,
    W_LO,
    X_HI,
    X_LO,
    A,
    B,
    E,
    N,
    P,
)

# ----- scenarios ---------------------------------------------------------------------------

W = SYSTEM.W


def test_random_disturbance_is_deterministic_and_inside_W():
    spec = {"type": "random"}
    a = disturbance_sequence(spec, W, 500, seed=11)
    b = disturbance_sequence(spec, W, 500, seed=11)
    c = disturbance_sequence(spec, W, 500, seed=12)
    assert a.shape == (500, P)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    for w in (a, c):
        assert np.all(w >= W_LO) and np.all(w <= W_HI)
    # Uniform in W: both halves of the interval are visited.
    mid = (W_LO + W_HI) / 2
    assert np.any(a < mid) and np.any(a > mid)


def expected_meals(meals, period, steps) -> np.ndarray:
    w = np.zeros((steps, P))
    for t in range(steps):
        for m in meals:
            k = t - m["step"]
            if k >= 0 and (k % period if period else k) < m.get("duration", 1):
                w[t] += m["value"]
    return w


def test_meals_at_their_steps_and_repeat_with_period():
    meals = [{"step": 5, "duration": 3, "value": 4.0}, {"step": 12, "value": 2.5}]
    got = disturbance_sequence({"type": "meals", "meals": meals, "period": 20}, W, 70, seed=0)
    exp = expected_meals(meals, 20, 70)
    np.testing.assert_array_equal(got, exp)
    assert set(np.flatnonzero(got[:, 0] == 4.0)) == {5, 6, 7, 25, 26, 27, 45, 46, 47, 65, 66, 67}
    # Without a period a meal happens once.
    once = disturbance_sequence({"type": "meals", "meals": meals}, W, 70, seed=0)
    np.testing.assert_array_equal(once, expected_meals(meals, None, 70))


def test_meals_are_clipped_into_W_unless_allowed_outside():
    meals = [{"step": 2, "duration": 2, "value": 15.0}, {"step": 3, "value": 4.0}]
    spec = {"type": "meals", "meals": meals}
    clipped = disturbance_sequence(spec, W, 6, seed=0)
    np.testing.assert_array_equal(clipped[:, 0], [0, 0, W_HI[0], W_HI[0], 0, 0])
    raw = disturbance_sequence(spec | {"allow_outside_W": True}, W, 6, seed=0)
    np.testing.assert_array_equal(raw[:, 0], [0, 0, 15.0, 19.0, 0, 0])


def test_meals_noise_is_seeded_and_inside_W():
    spec = {"type": "meals", "meals": [{"step": 10, "duration": 4, "value": 9.5}],
            "noise": {"low": 0.0, "high": 2.0}}
    a = disturbance_sequence(spec, W, 40, seed=3)
    np.testing.assert_array_equal(a, disturbance_sequence(spec, W, 40, seed=3))
    assert not np.array_equal(a, disturbance_sequence(spec, W, 40, seed=4))
    assert np.all(a >= W_LO) and np.all(a <= W_HI)
    assert np.all(a[10:14] >= 9.5)
    others = np.r_[a[:10, 0], a[14:, 0]]
    assert np.all(others <= 2.0) and np.all(others >= 0.0)


def test_worst_case_upper_and_lower():
    up = disturbance_sequence({"type": "worst_case", "value": "upper"}, W, 5, seed=0)
    lo = disturbance_sequence({"type": "worst_case", "value": "lower"}, W, 5, seed=0)
    np.testing.assert_array_equal(up, np.tile(W_HI, (5, 1)))
    np.testing.assert_array_equal(lo, np.tile(W_LO, (5, 1)))


def test_worst_case_list_value_stays_inside_W():
    w = disturbance_sequence({"type": "worst_case", "value": [50.0]}, W, 5, seed=0)
    assert np.all(w >= W_LO) and np.all(w <= W_HI)


def test_repository_scenarios_load():
    day = load_scenario(SCENARIOS / "paper_day.yaml")
    assert (day.name, day.seed, day.disturbance["type"]) == ("paper_day", 42, "meals")
    np.testing.assert_array_equal(day.initial_state, np.zeros(N))
    w = disturbance_sequence(day.disturbance, W, 2 * 288, day.seed)
    assert np.all(w >= W_LO) and np.all(w <= W_HI)
    meal_steps = {s + k + day_ * 288 for s in (84, 144, 228) for k in range(6) for day_ in (0, 1)}
    for t in range(2 * 288):
        if t in meal_steps:
            assert w[t, 0] == W_HI[0]          # 10 + noise, clipped to 10
        else:
            assert 0.0 <= w[t, 0] <= 2.0       # the background noise only
    rnd = load_scenario(SCENARIOS / "random.yaml")
    assert (rnd.seed, rnd.disturbance["type"], rnd.initial_state) == (7, "random", None)
    worst = load_scenario(SCENARIOS / "worst_case.yaml")
    assert worst.disturbance["type"] == "worst_case"
    np.testing.assert_array_equal(disturbance_sequence(worst.disturbance, W, 10, worst.seed),
                                  np.tile(W_HI, (10, 1)))


BAD_SCENARIOS = {
    "not yaml": ("disturbance: [1, 2", "<yaml>"),
    "a list": ("- 1\n- 2\n", "<top>"),
    "a scalar": ("42\n", "<top>"),
    "seed string": ("seed: abc\ndisturbance: {type: random}\n", "seed"),
    "seed bool": ("seed: true\ndisturbance: {type: random}\n", "seed"),
    "seed float": ("seed: 1.5\ndisturbance: {type: random}\n", "seed"),
    "initial_state string": ("initial_state: zero\ndisturbance: {type: random}\n",
                             "initial_state"),
    "initial_state entry": ("initial_state: [0, a, 0]\ndisturbance: {type: random}\n",
                            "initial_state"),
    "initial_state nan": ("initial_state: [0, .nan, 0]\ndisturbance: {type: random}\n",
                          "initial_state"),
    "initial_state bool": ("initial_state: [0, true, 0]\ndisturbance: {type: random}\n",
                           "initial_state"),
    "no disturbance": ("name: x\nseed: 1\n", "disturbance"),
    "disturbance list": ("disturbance: [random]\n", "disturbance"),
    "unknown type": ("disturbance: {type: sometimes}\n", "disturbance.type"),
    "no type": ("disturbance: {meals: []}\n", "disturbance.type"),
    "no meals": ("disturbance: {type: meals}\n", "disturbance.meals"),
    "empty meals": ("disturbance: {type: meals, meals: []}\n", "disturbance.meals"),
    "meal without step": ("disturbance: {type: meals, meals: [{value: 3}]}\n",
                          "disturbance.meals[0]"),
    "meal not a mapping": ("disturbance: {type: meals, meals: [{step: 1, value: 1}, 5]}\n",
                           "disturbance.meals[1]"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_bad_scenario_raises_config_error(tmp_path, case):
    text, field = BAD_SCENARIOS[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert exc.value.field == field
    assert "\n" not in str(exc.value)


def test_missing_scenario_file_raises_config_error(tmp_path):
    with pytest.raises(ConfigError):
        load_scenario(tmp_path / "nope.yaml")


@pytest.mark.parametrize("text", [
    "disturbance: {type: worst_case, value: uper}\n",
    "disturbance: {type: meals, period: -288, meals: [{step: 5, value: 3}]}\n",
    "disturbance: {type: meals, meals: [{step: -2, duration: 2, value: 3}]}\n",
    "disturbance: {type: meals, meals: [{step: lunch, value: 3}]}\n",
])
def test_unvalidated_scenario_fields_raise_config_error(tmp_path, text):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError):
        load_scenario(path)


# ----- Plant -------------------------------------------------------------------------------

def test_plant_advance_is_the_linear_model():
    rng = np.random.default_rng(5)
    steps = 25
    w = rng.uniform(W_LO, W_HI, size=(steps, P))
    x0 = rng.uniform(X_LO, X_HI)
    x0_before = x0.copy()
    plant = Plant(SYSTEM, w, x0)
    x = x0.copy()
    for t in range(steps):
        u = rng.uniform(U_LO, U_HI)
        x_expected = A @ x + B @ u + E @ w[t]
        got = plant.advance(u)
        np.testing.assert_allclose(got, x_expected, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(plant.x, x_expected, rtol=1e-12, atol=1e-9)
        assert plant.t == t + 1
        np.testing.assert_array_equal(plant.last_u, u)
        assert plant.glucose() == pytest.approx(110.0 + CY[0] @ x_expected)
        x = x_expected
    np.testing.assert_array_equal(x0, x0_before)  # x0 was not modified in place


def test_plant_starts_at_zero_and_does_not_alias_x0():
    w = np.zeros((3, P))
    assert np.array_equal(Plant(SYSTEM, w).x, np.zeros(N))
    x0 = np.array([1.0, 2.0, 3.0])
    plant = Plant(SYSTEM, w, x0)
    plant.advance(np.array([1.0]))
    np.testing.assert_array_equal(x0, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(plant.x, A @ x0 + B @ [1.0])
