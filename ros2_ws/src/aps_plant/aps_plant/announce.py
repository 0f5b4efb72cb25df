"""Meal announcements (hybrid closed loop): what the patient tells the controller at a meal.

Each meal (minute, grams) is announced at its own step with the carbohydrate the patient
counted: ``announced = grams · (1 + e)``, ``e ~ uniform(-error, +error)`` (default ±20 %),
drawn per meal from ``numpy.random.default_rng(seed)`` in meal order, so every patient and
policy with the same seed get the same counting errors. Unannounced runs get none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_CARB_ERROR = 0.2
#: Added to the scenario seed so that the counting errors do not reuse the meal generator's
#: stream.
SEED_OFFSET = 7919


@dataclass(frozen=True)
class Announcement:
    """One announced meal: the step it is announced in, true and announced grams."""

    step: int
    minute: int
    carbs_g: float
    announced_g: float


def announcements(meals: list[tuple[int, float]], error: float, seed: int,
                  minutes_per_step: int = 5) -> list[Announcement]:
    """The announcement of every meal (see the module docstring)."""
    if not 0.0 <= error < 1.0:
        raise ValueError(f"carb-counting error must be in [0, 1), got {error}")
    rng = np.random.default_rng(int(seed) + SEED_OFFSET)
    out = []
    for minute, grams in meals:
        e = float(rng.uniform(-error, error)) if error > 0 else 0.0
        out.append(Announcement(int(minute) // minutes_per_step, int(minute), float(grams),
                                float(grams) * (1.0 + e)))
    return out
