"""Budgets and bounded bookkeeping of the harness (no ROS graph needed)."""

from __future__ import annotations

import numpy as np
import pytest
from aps_bringup.config import run_budget
from aps_bringup.monitor import StepTable


@pytest.mark.parametrize("steps, rate", [(288, 600.0), (2880, 600.0), (2880, 60.0),
                                         (8640, 6000.0), (1, 1.0)])
def test_realtime_budget_covers_the_run_it_times(steps, rate):
    """A realtime run lasts steps x 300/rate s by construction (5-min steps): the budget must
    exceed that (the fixed 600 s did not for 2880 steps at the default rate), and one step's
    wait must exceed one step."""
    step_s = 5 * 60 / rate
    budget, stall = run_budget(steps, "realtime", rate, 5)
    assert budget > steps * step_s
    assert stall > step_s


def test_lockstep_budget_grows_with_steps():
    b1, s1 = run_budget(288, "lockstep", 600.0, 5)
    b2, s2 = run_budget(8640, "lockstep", 600.0, 5)
    assert b2 > b1 and b2 >= 8640 * 0.1  # at least 0.1 s per step on a loaded machine
    assert s1 == s2  # the stall timeout bounds one step, whatever the length


def test_step_table_behaves_like_a_dict_of_rows():
    rng = np.random.default_rng(0)
    table, ref = StepTable(3), {}
    for step in rng.integers(0, 500, size=300).tolist() + [1000, 0]:
        row = rng.normal(size=3)
        table.set(step, row)
        ref[step] = row
    table.set(-1, [1, 2, 3])  # ignored
    assert table.steps() == sorted(ref)
    assert len(table) == len(ref)
    for step, row in ref.items():
        assert step in table
        np.testing.assert_array_equal(table.rows[step], row)
    assert 999 not in table and -1 not in table and 10**6 not in table
