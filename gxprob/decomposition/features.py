"""The ellipse feature vector: one row per ellipse, the input of clustering and the SVM.

Layout (:data:`FEATURE_NAMES`)::

    0 a          semi-axis along the closing axis (m)
    1 b          semi-axis along the approach axis (m)
    2 elevation  phi of the ellipse plane (rad)
    3..8         p(g | m_i, e) by eq. (1)-(4), i over DIRECTIONS = +x, -x, +y, -y, +z, -z of the
                 grasp frame

:func:`robustness_features` computes them from a cloud: the section areas after each step
(:func:`~.robustness.shifted_areas`), eq. (5) with the learned ``t`` and eq. (1)-(4).

Cluster means ``mu_C`` (eq. 11) share the layout; their robustness columns are the ``p(g | m_i, c)``
of eq. (12)-(16).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.decomposition.ellipses import Ellipses
from gxprob.decomposition.pose import GRAVITY
from gxprob.decomposition.robustness import (
    DIRECTIONS,
    area_difference,
    direction_probability,
    shifted_areas,
    step_success,
)
from gxprob.errors import ShapeError, ValidationError

__all__ = [
    "FEATURE_NAMES",
    "GEOMETRY_COLUMNS",
    "ROBUSTNESS_COLUMNS",
    "ellipse_features",
    "robustness_features",
]

FloatArray = NDArray[np.float64]

FEATURE_NAMES = ("a", "b", "elevation", *(f"p_{d}" for d in DIRECTIONS))
"""Columns of an ellipse feature vector (see the module docstring)."""
GEOMETRY_COLUMNS = slice(0, 3)
"""The ellipse's own parameters: ``a, b, elevation``."""
ROBUSTNESS_COLUMNS = slice(3, 3 + len(DIRECTIONS))
"""``p(g | m_i, e)`` for the six directions, in :data:`DIRECTIONS` order."""


def ellipse_features(ellipses: Ellipses, p_direction: ArrayLike) -> FloatArray:
    """Feature vectors ``(M, 9)`` in the layout of :data:`FEATURE_NAMES`.

    Parameters
    ----------
    ellipses : Ellipses
    p_direction : (M, 6) array_like
        ``p(g | m_i, e)`` of each ellipse by eq. (1)-(4), directions as :data:`DIRECTIONS`.
    """
    p = np.asarray(p_direction, dtype=np.float64)
    if p.shape != (len(ellipses), len(DIRECTIONS)):
        raise ShapeError(
            f"expected p_direction of shape ({len(ellipses)}, {len(DIRECTIONS)}), "
            f"actual shape = {p.shape}"
        )
    if not np.all((p >= 0.0) & (p <= 1.0)):
        raise ValidationError("p_direction holds probabilities: every entry must be in [0, 1]")
    return np.column_stack([ellipses.a, ellipses.b, ellipses.elevation, p])


def robustness_features(
    points: ArrayLike,
    ellipses: Ellipses,
    t: float,
    *,
    step: float,
    steps: int,
    reach: float,
    gravity: ArrayLike = GRAVITY,
) -> tuple[FloatArray, FloatArray]:
    """Feature vectors (M, 9) and area differences (M, 6, S): eq. (5) with threshold ``t`` on the
    differences of :func:`~.robustness.shifted_areas`, eq. (1)-(4) over the steps, then
    :func:`ellipse_features`."""
    area, shifted = shifted_areas(
        points, ellipses, step=step, steps=steps, reach=reach, gravity=gravity
    )
    diff = area_difference(area, shifted)
    p_dir = direction_probability(step_success(diff, t))
    return ellipse_features(ellipses, p_dir), diff
