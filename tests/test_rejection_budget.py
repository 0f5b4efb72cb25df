"""The rejection budget (aps_common.events.RejectionBudget): per step, a few refusals of each
(topic, code) reported one by one, the rest counted into one aggregate; nothing lost."""

from __future__ import annotations

import random

import pytest
from aps_common.events import RejectionBudget, aggregate_event, event_weight


def test_first_refusals_reported_the_rest_counted_then_a_fresh_budget():
    b = RejectionBudget(per_step=3)
    offers = [b.offer("/cgm/measurement", 1) for _ in range(10)]
    assert offers == [True] * 3 + [False] * 7
    assert b.offer("/pump/schedule", 1)  # another topic has its own budget
    assert b.offer("/cgm/measurement", 8)  # and another refusal code
    assert b.flush() == [("/cgm/measurement", 1, 7)]
    assert b.flush() == []  # reported once
    assert b.offer("/cgm/measurement", 1)  # the next step starts afresh


def test_every_refusal_counted_exactly_once_under_a_random_flood():
    rng = random.Random(7)
    topics = ["/cgm/measurement", "/pump/schedule", "/meal/announcement"]
    b = RejectionBudget(per_step=4)
    sent = reported = 0
    for _step in range(50):
        for _ in range(rng.randrange(0, 200)):
            sent += 1
            reported += b.offer(rng.choice(topics), rng.choice([1, 8, 14]))
        reported += sum(n for _t, _c, n in b.flush())
    assert reported == sent


def test_aggregate_event_weight_and_old_bags():
    e = aggregate_event(12, 5.0, "pump", "/pump/schedule", 1, 37)
    assert event_weight(e) == 37 and e.step == 12 and e.topic == "/pump/schedule"

    class OldBagEvent:  # decoded with a schema from before the field existed
        kind = 2

    assert event_weight(OldBagEvent()) == 1


def test_budget_must_report_something():
    with pytest.raises(ValueError):
        RejectionBudget(per_step=0)
