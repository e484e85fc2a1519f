"""Type checks shared by the constructors' argument validation."""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["is_finite_real", "is_real", "plant_steps_per_sample"]


def is_real(value: object) -> bool:
    """Whether `value` is a real number, Python's or numpy's, and not a bool (True is not a length)."""
    return isinstance(value, (numbers.Real, np.floating, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_finite_real(value: object) -> bool:
    """Whether `value` is a real number (see `is_real`) and finite."""
    return is_real(value) and math.isfinite(value)  # type: ignore[arg-type]


def plant_steps_per_sample(sample_period: float, plant_step: float) -> int | None:
    """m if `sample_period` (s) is m ≥ 1 whole steps of `plant_step` (s), to 1e-6 of m (the tolerance of
    `Scenario`'s rate check), else None (also for a period or step that is not a finite positive number)."""
    if not (is_finite_real(sample_period) and is_finite_real(plant_step) and sample_period > 0 and plant_step > 0):
        return None
    steps = sample_period / plant_step
    m = round(steps)
    return m if m >= 1 and abs(steps - m) <= 1e-6 * m else None
