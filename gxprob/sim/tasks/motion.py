"""Motion profiles and step counts shared by the trial's stages and the tasks' motions."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gxprob.sim.scene import TIME_STEP

__all__ = ["min_jerk", "steps"]


def min_jerk(n: int) -> NDArray[np.float64]:
    """(n,) smooth profile from 0 (exclusive) to 1 (inclusive)."""
    s = np.arange(1, n + 1, dtype=np.float64) / n
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def steps(seconds: float) -> int:
    """Physics steps in ``seconds`` (at least one)."""
    return max(1, round(seconds / TIME_STEP))
