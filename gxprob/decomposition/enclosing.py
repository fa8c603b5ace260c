"""The minimal enclosing ellipse of a cross-section (the graspability paper, sec. 3: the ellipse that does not
penetrate the region), batched over many sections by a vectorised golden-section search.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ShapeError, ValidationError

__all__ = ["minimal_ellipse"]

FloatArray = NDArray[np.float64]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_GOLDEN_STEPS = 40  # interval 0.618^40 ~ 4e-9 of the search range


def minimal_ellipse(
    u: ArrayLike, v: ArrayLike, group: ArrayLike, half_span: ArrayLike, floor: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """Smallest-area ellipses ``u^2/a^2 + v^2/b^2 <= 1`` enclosing groups of 2-D points.

    With ``A = 1/a^2``, ``B = 1/b^2`` the problem is ``max log A + log B`` subject to
    ``A u_k^2 + B v_k^2 <= 1``: for a given ``A`` the largest feasible ``B`` is
    ``min_k (1 - A u_k^2) / v_k^2``, and ``A B(A)`` is concave, so a golden-section search finds it.
    Each group also holds its contacts ``(+- half_span, 0)``, so ``a >= half_span``.

    Parameters
    ----------
    u, v : (L,) array_like
        Point coordinates along the two axes (m).
    group : (L,) array_like of int
        Group (ellipse) of each point, in ``0 .. G - 1``.
    half_span : (G,) array_like
        Half the distance between each group's contacts (m), positive.
    floor : float
        Least ``b`` (m), returned when the section is flat (all ``v`` below it).

    Returns
    -------
    a, b : (G,) float64
    """
    u = np.abs(np.asarray(u, dtype=np.float64)).reshape(-1)
    v = np.abs(np.asarray(v, dtype=np.float64)).reshape(-1)
    g = np.asarray(group, dtype=np.int64).reshape(-1)
    h = np.asarray(half_span, dtype=np.float64).reshape(-1)
    n_groups = len(h)
    if not (len(u) == len(v) == len(g)):
        raise ShapeError(
            f"u, v and group must have one entry per point, got {len(u)}, {len(v)}, {len(g)}"
        )
    if len(g) and (g.min() < 0 or g.max() >= n_groups):
        raise ValidationError(f"group indices must lie in 0 .. {n_groups - 1} (one half_span each)")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v)) and np.all(h > 0.0)):
        raise ValidationError("u, v must be finite and every half_span positive (m)")
    x_max = np.maximum(h, 0.0) ** 2
    if len(g):
        np.maximum.at(x_max, g, u**2)
    a_hi = (1.0 - 1e-12) / x_max
    live = v > max(floor, 1e-12)
    u, v, g = u[live], v[live], g[live]
    order = np.argsort(g, kind="stable")
    u, v, g = u[order] ** 2, v[order] ** 2, g[order]
    has = np.zeros(n_groups, dtype=bool)
    has[g] = True
    starts = np.searchsorted(g, np.arange(n_groups))

    def best_b(A: FloatArray) -> FloatArray:
        out = np.full(n_groups, np.inf)
        if len(g):
            val = (1.0 - A[g] * u) / v
            out[has] = np.minimum.reduceat(val, starts[has])
        return out

    lo, hi = np.zeros(n_groups), a_hi.copy()
    c = hi - _GOLDEN * (hi - lo)
    d = lo + _GOLDEN * (hi - lo)
    fc, fd = c * best_b(c), d * best_b(d)
    for _ in range(_GOLDEN_STEPS):  # iterations of a search, each vectorised over all ellipses
        left = fc > fd  # the maximum lies in [lo, d]
        hi = np.where(left, d, hi)
        lo = np.where(left, lo, c)
        new = np.where(left, hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo))
        fnew = new * best_b(new)
        c, d = np.where(left, new, d), np.where(left, c, new)
        fc, fd = np.where(left, fnew, fd), np.where(left, fc, fnew)
    A = np.where(has, 0.5 * (lo + hi), a_hi)
    B = best_b(A)
    a = 1.0 / np.sqrt(A)
    b = np.where(has & np.isfinite(B) & (B > 0.0), 1.0 / np.sqrt(np.maximum(B, 1e-300)), floor)
    return a, np.maximum(b, floor)
