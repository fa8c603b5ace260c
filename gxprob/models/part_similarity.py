"""Similarity of grasped parts, batched over a dictionary's prototypes (Hjelm et al. 2014 sec. III-C: parts
by which objects are recurrently grasped are grouped into prototypes).

Two parts ``a`` and ``b`` (surface densities in the grasp frame, kernels ``(p_i, n_i, w_i)`` and
``(q_j, m_j, u_j)``, weights normalised) correlate by the integral of their product, which for
Gaussian-times-axial-vMF kernels is a sum over kernel pairs of the *convolved* kernel ``K'``
(position bandwidth ``sqrt(2) h``, orientation bandwidth ``sqrt(2) o``; see
:mod:`gxprob.planning.scores` for the closed form)::

    CC(a, b) = sum_i sum_j w_i u_j K'(p_i - q_j, n_i, m_j) = sum_j u_j a'(q_j, m_j),

the convolved density ``a'`` of ``a`` summed at ``b``'s kernels (at most :data:`MAX_POINTS` of
them, a seeded subset reweighted, as the planner's f2 does). The similarity is the normalised
correlation ``CC(a, b) / sqrt(CC(a, a) CC(b, b))`` in ``[0, 1]`` (Cauchy-Schwarz), the better of the
hand as it is and turned half a turn about its approach axis (the two fingers are alike).

:func:`similarities` evaluates ``a'`` once, prepared, at the kernels of every prototype and their
half turns in one batch; the prototypes' own terms ``CC(b, b)`` are computed once per prototype
(:func:`self_correlation`). A teach that assigns its part to a dictionary of K prototypes costs one
density preparation and one evaluation at ``2 (K + 1) MAX_POINTS`` points.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from gxprob.distributions.surface_density import SurfaceDensity
from gxprob.errors import ValidationError

__all__ = ["HALF_TURN", "MAX_POINTS", "log_correlations", "self_correlation", "similarities"]

FloatArray = NDArray[np.float64]

HALF_TURN = np.diag([-1.0, -1.0, 1.0])
"""Rotation by pi about the approach axis z: the hand's symmetry."""


def _convolved(part: SurfaceDensity) -> SurfaceDensity:
    """The density whose value at a kernel of another part of the same bandwidths is the
    kernel-pair integral: bandwidths grown by ``sqrt(2)`` (prepared)."""
    return SurfaceDensity(
        part.locations,
        part.normals,
        math.hypot(part.loc_h, part.loc_h),
        math.hypot(part.ori_h, part.ori_h),
        part.weights,
    ).prepare()


MAX_POINTS = 64
"""Kernels of each part at which another part's density is evaluated (a seeded subset when it has
more, reweighted so that the sum stays unbiased)."""


def _kernels(part: SurfaceDensity) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(L, 3)`` positions, ``(L, 3)`` normals and ``(L,)`` log weights of the kernels of ``part``
    that stand for it: all of them, or :data:`MAX_POINTS` drawn without replacement (seed 0),
    their normalised weights scaled by ``N / L``."""
    w = part.weights / part.weights.sum()
    n = len(part)
    pick = np.arange(n)
    if n > MAX_POINTS:
        pick = np.sort(np.random.default_rng(0).choice(n, MAX_POINTS, replace=False))
    with np.errstate(divide="ignore"):
        lw = np.log(w[pick] * (n / len(pick)))
    return part.locations[pick], part.normals[pick], lw


def log_correlations(part: SurfaceDensity, others: Sequence[SurfaceDensity]) -> FloatArray:
    """``(K, 2)`` ``log CC(part, others[k])`` with the other part as it is (column 0) and turned
    half a turn about the approach axis (column 1), in one batched evaluation."""
    if not isinstance(part, SurfaceDensity) or not all(
        isinstance(o, SurfaceDensity) for o in others
    ):
        raise ValidationError("parts are SurfaceDensity objects (models.prototypes.extract_part)")
    if not others:
        return np.zeros((0, 2))
    for o in others:
        if (o.loc_h, o.ori_h) != (part.loc_h, part.ori_h):
            raise ValidationError(
                "parts compared by similarity share their bandwidths; got "
                f"({o.loc_h}, {o.ori_h}) against ({part.loc_h}, {part.ori_h})"
            )
    density = _convolved(part)
    kernels = [_kernels(o) for o in others]
    sizes = np.array([len(k[2]) for k in kernels])
    q = np.concatenate([k[0] for k in kernels])
    m = np.concatenate([k[1] for k in kernels])
    lw = np.concatenate([k[2] for k in kernels])
    points = np.concatenate([q, q @ HALF_TURN.T])
    normals = np.concatenate([m, m @ HALF_TURN.T])
    values = density.log_prob(points, normals, validate=False).reshape(2, -1) + lw
    return _segment_logsumexp(values, np.r_[0, np.cumsum(sizes)[:-1]]).T


def _segment_logsumexp(values: FloatArray, starts: NDArray[np.int64]) -> FloatArray:
    """``(R, K)`` logsumexp of ``values (R, N)`` over the segments beginning at ``starts (K,)``."""
    top = np.maximum.reduceat(values, starts, axis=1)  # (R, K)
    safe = np.where(np.isfinite(top), top, 0.0)
    seg = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, values.shape[1]]))
    with np.errstate(divide="ignore"):
        return np.log(np.add.reduceat(np.exp(values - safe[:, seg]), starts, axis=1)) + safe


def self_correlation(part: SurfaceDensity) -> float:
    """``log CC(part, part)``."""
    return float(log_correlations(part, [part])[0, 0])


def similarities(
    part: SurfaceDensity,
    prototypes: Sequence[SurfaceDensity],
    prototype_self: FloatArray | None = None,
) -> FloatArray:
    """``(K,)`` normalised correlations in ``[0, 1]`` of ``part`` with each prototype.

    Parameters
    ----------
    part : SurfaceDensity
        The new part (grasp frame).
    prototypes : sequence of SurfaceDensity
        The prototypes' representative parts (same bandwidths).
    prototype_self : (K,) float64, optional
        Their ``log CC(b, b)`` (:func:`self_correlation`), computed when omitted.
    """
    if not prototypes:
        return np.zeros(0)
    both = log_correlations(part, [*prototypes, part])
    cross, own = both[:-1].max(axis=1), float(both[-1, 0])
    if prototype_self is None:
        prototype_self = np.array([self_correlation(p) for p in prototypes])
    log_s = cross - 0.5 * (own + np.asarray(prototype_self, dtype=np.float64))
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(log_s), np.exp(np.minimum(log_s, 0.0)), 0.0)
