"""The bridge's CDR reads of the scene's inputs agree with rclpy's deserialization."""

from __future__ import annotations

import pytest
from aps_common.stamp import step_time
from aps_msgs.msg import CgmMeasurement, CgmSample, PlantState, StateEstimate
from aps_viz.cdr import leading_state, leading_step
from rclpy.serialization import serialize_message


@pytest.mark.parametrize("state", [[], [1.5], [0.25, -3.0, 7.125], [1.0, 2.0, 3.0, 4.0, 5.0]])
def test_state_and_step_as_deserialized(state: list[float]) -> None:
    for msg in (PlantState(stamp=step_time(7), step=123456789012, state=state,
                           disturbance=[2.0], input=[0.5], glucose_mg_dl=110.0,
                           cgm_mg_dl=111.0),
                StateEstimate(stamp=step_time(7), step=-4, state=state, estimator="exact")):
        data = serialize_message(msg)
        assert leading_state(data) == (msg.step, list(msg.state)[:3])
        assert leading_step(data) == msg.step


def test_measurement_step() -> None:
    msg = CgmMeasurement(stamp=step_time(3), step=42,
                         samples=[CgmSample(step=42, glucose_mg_dl=120.0, quality=0)])
    assert leading_step(serialize_message(msg)) == 42


def test_short_or_foreign_bytes_are_refused() -> None:
    data = serialize_message(PlantState(step=5, state=[1.0, 2.0, 3.0]))
    assert leading_state(data[:30]) is None  # the sequence announces more than is there
    assert leading_step(data[:10]) is None
    assert leading_step(b"\x01\x00" + data[2:]) is None  # not a CDR encapsulation
