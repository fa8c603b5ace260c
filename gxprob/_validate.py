"""Small argument checks shared by the library's public boundaries (typed errors, no coercion)."""

from __future__ import annotations

import math

import numpy as np

from gxprob.errors import ValidationError

__all__ = ["positive_number"]


def positive_number(value: object, name: str) -> float:
    """``value`` as a float when it is a real number (not a bool, not text), finite and > 0.

    Raises
    ------
    ValidationError
        Naming ``name`` and the value it got.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValidationError(f"{name} must be a positive number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and x > 0.0):
        raise ValidationError(f"{name} must be a positive number, got {value!r}")
    return x
