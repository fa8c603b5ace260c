"""Grasp robustness of an ellipse from per-step successes (paper 001, sec. 3, eq. 1-5).

A grasp is moved along six directions ``m_i`` (outwards and inwards along the ellipse's two
principal axes and the axis normal to them), ``S`` steps ``s_j`` each. A step succeeds when the
ellipse fitted at the moved grasp differs from the original by less than the sensitivity ``t``
(eq. 5), and the probability of a grasp along a direction marginalises the steps (eq. 1-4). The
threshold ``t`` is, as the paper defines it, the largest area difference seen in a successful
trial (:func:`learn_threshold`).

Directions are labelled in the grasp frame of :mod:`gxprob.decomposition.pose`: ``x`` the
closing axis (the ellipse's ``u``), ``y`` the plane normal (the ellipse's ``w``), ``z`` the approach
(minus the ellipse's ``v``); the same order as the simulation's robustness sweep
(:data:`gxprob.sim.robustness.DIRECTIONS`), so its ``p_step`` arrays plug in unchanged.

The per-cluster, per-direction Beta-Bernoulli posterior that trials update lives with the models
(``gxprob.models``); these are the closed-form equations it is checked against.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ShapeError, ValidationError

__all__ = [
    "DIRECTIONS",
    "area_difference",
    "direction_probability",
    "learn_threshold",
    "step_success",
]

FloatArray = NDArray[np.float64]

DIRECTIONS = ("+x", "-x", "+y", "-y", "+z", "-z")
"""The movement directions ``m_i``: + and - along the grasp frame's x, y and z, in this order."""


def area_difference(area: ArrayLike, shifted_area: ArrayLike) -> FloatArray:
    """The ellipse difference ``||e_{s_j, m_i} - e||`` of eq. (5): the absolute area difference.

    Parameters
    ----------
    area : (...,) array_like
        Area of each original ellipse (m^2).
    shifted_area : (..., 6, S) array_like
        Area of the ellipse fitted after each step along each direction (m^2).

    Returns
    -------
    (..., 6, S) float64
    """
    a = np.asarray(area, dtype=np.float64)
    s = _steps(shifted_area, "shifted_area")
    if not np.all(np.isfinite(a)) or np.any(a < 0.0) or np.any(s < 0.0):
        raise ValidationError("ellipse areas must be finite and non-negative (m^2)")
    try:
        return np.abs(s - a[..., None, None])
    except ValueError as exc:
        raise ShapeError(
            f"area {a.shape} must match the leading dimensions of shifted_area {s.shape}"
        ) from exc


def step_success(difference: ArrayLike, t: float) -> FloatArray:
    """Eq. (5): ``p(g | s_j, m_i, e) = 1`` if ``||e_{s_j, m_i} - e|| < t``, else 0.

    Parameters
    ----------
    difference : (...,) array_like
        Ellipse differences (:func:`area_difference`, m^2).
    t : float
        Sensitivity threshold (m^2), learned from trials by :func:`learn_threshold`.

    Returns
    -------
    (...,) float64 of 0 and 1
    """
    d = np.asarray(difference, dtype=np.float64)
    if not np.all(np.isfinite(d)) or np.any(d < 0.0):
        raise ValidationError("ellipse differences must be finite and non-negative")
    if isinstance(t, bool) or not isinstance(t, int | float | np.floating) or not t >= 0.0:
        raise ValidationError(f"the threshold t must be a non-negative number (m^2), got {t!r}")
    return (d < float(t)).astype(np.float64)


def direction_probability(p_step: ArrayLike, step_weights: ArrayLike | None = None) -> FloatArray:
    """Eq. (1)-(4): ``p(g | m_i, e) = sum_j p(g | s_j, m_i, e) p(s_j | m_i, e)``.

    Eq. (1) marginalises the steps out of the joint ``p(g, s_j | m_i, e)``; eq. (2)-(3) expand it
    as ``p(g | s_j, m_i, e) p(s_j | m_i, e) p(m_i, e) / p(m_i, e)``, which eq. (4) cancels.

    Parameters
    ----------
    p_step : (..., 6, S) array_like
        ``p(g | s_j, m_i, e)``: eq. (5) indicators, or success rates of repeated trials.
    step_weights : (S,) array_like, optional
        ``p(s_j | m_i, e)``; uniform ``1 / S`` (the paper) by default.

    Returns
    -------
    (..., 6) float64
        In [0, 1].
    """
    p = _steps(p_step, "p_step")
    if np.any((p < 0.0) | (p > 1.0)):
        raise ValidationError("p_step holds probabilities: every entry must be in [0, 1]")
    n_steps = p.shape[-1]
    if step_weights is None:
        w = np.full(n_steps, 1.0 / n_steps)
    else:
        w = np.asarray(step_weights, dtype=np.float64)
        if w.shape != (n_steps,):
            raise ShapeError(
                f"expected step_weights of shape ({n_steps},), actual shape = {w.shape}"
            )
        if not np.all(np.isfinite(w)) or np.any(w < 0.0) or not math.isclose(w.sum(), 1.0):
            raise ValidationError("step_weights is p(s_j | m_i, e): non-negative, summing to 1")
    return p @ w


def learn_threshold(difference: ArrayLike, success: ArrayLike) -> float:
    """The sensitivity ``t`` of eq. (5) from trials: the largest difference of a successful grasp.

    Eq. (5) compares with a strict ``<``, so the returned value is the next float above that
    maximum: every successful training trial then counts as a success.

    Parameters
    ----------
    difference : (T,) array_like
        Ellipse difference of each trial's moved grasp (m^2).
    success : (T,) array_like of bool
        Whether each trial succeeded.

    Returns
    -------
    float
        0.0 when no trial succeeded (then no step passes eq. 5).
    """
    d = np.asarray(difference, dtype=np.float64).reshape(-1)
    ok = np.asarray(success)
    if ok.dtype != bool or ok.shape != d.shape:
        raise ShapeError(
            f"success must be a boolean array shaped like difference {d.shape}, got "
            f"{ok.dtype} {ok.shape}"
        )
    if not np.all(np.isfinite(d)) or np.any(d < 0.0):
        raise ValidationError("ellipse differences must be finite and non-negative")
    if not np.any(ok):
        return 0.0
    return float(np.nextafter(d[ok].max(), np.inf))


def _steps(x: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim < 2 or a.shape[-2] != len(DIRECTIONS) or a.shape[-1] == 0:
        raise ShapeError(
            f"expected {name} of shape (..., {len(DIRECTIONS)}, S) with S >= 1 steps, "
            f"actual shape = {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ValidationError(f"{name} must be finite")
    return a
