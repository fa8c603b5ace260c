"""Grasp robustness of an ellipse from per-step successes (the graspability paper, sec. 3, eq. 1-5).

A grasp is moved along six directions ``m_i`` (outwards and inwards along the ellipse's two
principal axes and the axis normal to them), ``S`` steps ``s_j`` each. A step succeeds when the
ellipse fitted at the moved grasp differs from the original by less than the sensitivity ``t``
(eq. 5), and the probability of a grasp along a direction marginalises the steps (eq. 1-4). The
threshold ``t`` is, as the paper defines it, the largest area difference seen in a successful
trial (:func:`learn_threshold`).

Directions are labelled in the grasp frame of :mod:`gxprob.decomposition.pose`: ``x`` the
closing axis (the ellipse's ``u``), ``y`` the plane normal (the ellipse's ``w``), ``z`` the approach
(minus the ellipse's ``v``); the same order as the simulation's robustness sweep
(:data:`gxprob.sim.perturbation.DIRECTIONS`), so its ``p_step`` arrays plug in unchanged.

The area of an ellipse after each step is that of the ellipse refitted on the moved section
between the fingers (:func:`shifted_areas`).

The per-cluster, per-direction Beta-Bernoulli posterior that trials update lives with the models
(``gxprob.models``); these are the closed-form equations it is checked against.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from gxprob.decomposition.ellipses import Ellipses
from gxprob.decomposition.enclosing import minimal_ellipse
from gxprob.decomposition.pose import GRAVITY, ellipse_grasp_poses
from gxprob.errors import ShapeError, ValidationError

__all__ = [
    "DIRECTIONS",
    "area_difference",
    "direction_probability",
    "learn_threshold",
    "shifted_areas",
    "step_success",
]

FloatArray = NDArray[np.float64]

DIRECTIONS = ("+x", "-x", "+y", "-y", "+z", "-z")
"""The movement directions ``m_i``: + and - along the grasp frame's x, y and z, in this order."""
_MIN_SECTION_POINTS = 5  # as fit_ellipses: fewer section points is no section (area 0)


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


def shifted_areas(
    points: ArrayLike,
    ellipses: Ellipses,
    *,
    step: float,
    steps: int,
    thickness: float | None = None,
    reach: float,
    gravity: ArrayLike = GRAVITY,
) -> tuple[FloatArray, FloatArray]:
    """Areas of the ellipses fitted at the grasp and after each step along each direction.

    Every ellipse is refitted (the minimal enclosing ellipse of :func:`.enclosing.minimal_ellipse`)
    with its own axes, centred at the grasp moved by ``(j + 1) step`` along ``+-`` the grasp
    frame's x, y, z (:data:`DIRECTIONS`), on the cross-section between the fingers:
    points within ``thickness`` of the plane, within the opening along ``u`` and within ``reach``
    along ``v``. A section of fewer than 5 points has area 0 (the fingers close on nothing).

    Returns
    -------
    area : (M,) float64
        At the grasp itself (m^2).
    shifted : (M, 6, S) float64
        After each step (m^2).
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    m, n_shift = len(ellipses), 1 + 6 * int(steps)
    if m == 0:
        return np.zeros(0), np.zeros((0, 6, int(steps)))
    tree = cKDTree(pts)
    if thickness is None:
        d, _ = tree.query(pts, k=2)
        h = float(np.median(d[:, 1]))
    else:
        h = float(thickness)
    frame = ellipse_grasp_poses(ellipses, gravity)[:, :3, :3]  # columns x, y, z
    dirs = np.stack([frame[:, :, k // 2] * (1.0 if k % 2 == 0 else -1.0) for k in range(6)], 1)
    dist = step * np.arange(1, steps + 1)
    shift = np.concatenate(
        [np.zeros((m, 1, 3)), (dirs[:, :, None] * dist[None, None, :, None]).reshape(m, -1, 3)], 1
    )  # (M, 1 + 6S, 3)
    half = 0.5 * np.linalg.norm(ellipses.contacts[:, 0] - ellipses.contacts[:, 1], axis=1)
    # bounding sphere of each section box (|u| <= half + h, |v| <= reach, |w| <= h), swept
    radius = np.sqrt((half + h) ** 2 + reach**2 + h**2) + step * steps
    near = cKDTree(ellipses.centre).sparse_distance_matrix(
        tree, float(radius.max()), output_type="ndarray"
    )
    near = near[near["v"] <= radius[near["i"]]]
    e, q = near["i"].astype(np.int64), near["j"].astype(np.int64)
    rel = pts[q][:, None, :] - (ellipses.centre[e][:, None, :] + shift[e])  # (L, K, 3)
    loc = np.matmul(rel, np.swapaxes(ellipses.axes[e], 1, 2))  # u, v, w coordinates
    ok = (
        (np.abs(loc[..., 2]) <= h)
        & (np.abs(loc[..., 1]) <= reach)
        & (np.abs(loc[..., 0]) <= (half[e] + h)[:, None])
    )
    li, ki = np.nonzero(ok)
    group = e[li] * n_shift + ki
    count = np.bincount(group, minlength=m * n_shift)
    a, b = minimal_ellipse(loc[li, ki, 0], loc[li, ki, 1], group, np.repeat(half, n_shift), floor=h)
    area = np.where(count >= _MIN_SECTION_POINTS, math.pi * a * b, 0.0).reshape(m, n_shift)
    return area[:, 0], area[:, 1:].reshape(m, 6, int(steps))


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
