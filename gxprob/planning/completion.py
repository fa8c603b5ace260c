"""Visibility check of a guessed far side: a completed point the camera saw through is not surface.

The planner guesses the unseen side of an object by a half turn of the view about the object's axis
(:func:`~gxprob.planning.collision.symmetric_completion`). On an object without that symmetry (a
banana's curved body, a drill's handle) or with a section centre a little off, parts of the guess
land where the camera looked past the object, onto the table or the background: space it saw empty.
Bohg et al. ("Mind the gap", ICRA 2011) score a mirrored completion by exactly this visibility
constraint. :func:`occluded` keeps the guessed points that lie behind the visible surface, as seen
from the camera, and drops the others.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from gxprob.errors import ShapeError, ValidationError

__all__ = ["occluded"]


def occluded(
    points: ArrayLike,
    view: ArrayLike,
    viewpoint: ArrayLike,
    *,
    margin: float = 0.005,
    reach: float = 0.008,
    neighbours: int = 8,
) -> NDArray[np.bool_]:
    """``(M,)`` True where ``points`` lie behind the visible surface ``view`` seen from
    ``viewpoint``: hidden from the camera, so they may be surface.

    A point ``h`` at range ``r`` from the camera is hidden when some view point lies on (near) its
    line of sight at a range below ``r + margin``. When no view point lies near that line, the
    camera saw past ``h`` onto the background (the view is segmented to the object), so ``h`` lies
    in free space and is dropped; so is a point whose line of sight meets the object only beyond
    it. "Near" is an angle of ``reach`` (m) at the view's median range, which bridges the few pixels a
    depth camera drops at grazing angles on an object's flanks.

    Parameters
    ----------
    points : (M, 3) array_like
        Guessed surface points (world frame, m).
    view : (P, 3) array_like
        The visible surface: the camera's points of the object.
    viewpoint : (3,) array_like
        The camera centre.
    margin : float
        Tolerance (m) on the range: depth noise and the thickness of a surface.
    reach : float
        Lateral tolerance (m) at the view's range.
    neighbours : int
        Lines of sight of the view compared with each point's.

    Returns
    -------
    (M,) bool array
        False for every point when ``view`` is empty.

    Raises
    ------
    ShapeError
        ``points`` or ``view`` is not a set of 3-D points, or ``viewpoint`` not a finite (3,)
        point.
    ValidationError
        ``neighbours`` is below 1, or the view's median range is not positive and finite (no
        range to scale ``reach``).

    The neighbour queries run on as many threads as torch uses (``torch.get_num_threads()``).
    """
    H, V = _points(points, "points"), _points(view, "view")
    c = np.asarray(viewpoint, dtype=np.float64).reshape(-1)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ShapeError(f"the viewpoint must be a finite (3,) point, got {viewpoint!r}")
    if int(neighbours) < 1:
        raise ValidationError(f"occluded needs neighbours >= 1, got {neighbours!r}")
    if V.shape[0] == 0 or H.shape[0] == 0:
        return np.zeros(H.shape[0], dtype=bool)
    dv, dh = V - c, H - c
    rv, rh = np.linalg.norm(dv, axis=1), np.linalg.norm(dh, axis=1)
    median = float(np.median(rv))
    if not 0.0 < median < np.inf:
        raise ValidationError(
            f"occluded needs a finite view at some range from the viewpoint, got a median range "
            f"of {median} m (pass the camera's centre as the viewpoint)"
        )
    tree = cKDTree(dv / np.maximum(rv, 1e-12)[:, None])
    angle = reach / median
    k = min(int(neighbours), V.shape[0])
    import torch  # its thread count is the process's CPU budget

    _, idx = tree.query(
        dh / np.maximum(rh, 1e-12)[:, None],
        k=k,
        distance_upper_bound=angle,
        workers=max(1, torch.get_num_threads()),
    )
    idx = idx.reshape(H.shape[0], k)
    ranges = np.append(rv, np.inf)[idx]  # missing neighbours (index P) at infinite range
    return ranges.min(axis=1) < rh + margin


def _points(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """``x`` as a float64 ``(N, 3)`` array: a (3,) point, an (N, 3) array or an empty one; else a
    ShapeError."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape == (3,) or a.size == 0:
        return a.reshape(-1, 3)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ShapeError(f"occluded expects {name} of shape (N, 3), actual shape = {a.shape}")
    return a
