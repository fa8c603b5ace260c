"""The gripper pose of a grasp ellipse (the graspability paper, sec. 4, eq. 17-21).

The paper's axes: ``e_x = c1 - c2`` (eq. 17, the contact axis), ``e_z = -n`` (eq. 18, ``n`` the
ellipse's second principal axis, pointing to the gripper's side, so ``e_z`` is the approach),
``e_y = e_x x e_z`` (eq. 19), and ``e_y`` turned to go with gravity ``g_v`` (eq. 20-21).

Conversion to gxprob's grasp frame (``../shared/DESIGN.md``: origin midway between the finger pads,
+z the approach, +x the closing axis, +y = z x x):

- origin: the ellipse centre, the midpoint of the contacts;
- z = e_z (unit; ``n`` is first made orthogonal to ``e_x``, as the ellipse makes it);
- y = e_y after eq. (20)-(21), so the grasp's y goes with gravity;
- x = y x z, which is ``+- e_x / |e_x|``. The triple ``(e_x, e_x x e_z, e_z)`` of eq. (17)-(19) is
  left-handed, and eq. (21) flips ``e_y`` alone, so the closing axis is taken from the other two
  to make a rotation. A parallel-jaw gripper is symmetric under exchanging its fingers, so
  ``-e_x`` and ``e_x`` are the same closing axis.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.decomposition.ellipses import Ellipses
from gxprob.errors import DegenerateGeometryError, ShapeError, ValidationError
from gxprob.grasp import Grasp
from gxprob.hand import GripperSpec

__all__ = [
    "GRAVITY",
    "ellipse_grasp_poses",
    "grasp_from_ellipse",
    "grasp_poses",
    "grasp_width",
    "paper_axes",
]

FloatArray = NDArray[np.float64]

GRAVITY = np.array([0.0, 0.0, -1.0])
"""The gravity axis ``g_v`` of eq. (20): world -z."""


def _vectors(x: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape[-1:] != (3,):
        raise ShapeError(f"expected {name} of shape (..., 3), actual shape = {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValidationError(f"{name} must be finite")
    return a


def paper_axes(
    c1: ArrayLike, c2: ArrayLike, n: ArrayLike, gravity: ArrayLike = GRAVITY
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Eq. (17)-(21): the unit axes ``e_x, e_y, e_z`` of the paper, batched over ``(...)``.

    Parameters
    ----------
    c1, c2 : (..., 3) array_like
        Contact points (m).
    n : (..., 3) array_like
        Second principal axis of the ellipse, pointing to the gripper's side; its component along
        ``e_x`` is removed.
    gravity : (3,) array_like
        ``g_v``.

    Returns
    -------
    e_x : (..., 3)
        Eq. (17), ``(c1 - c2) / |c1 - c2|``.
    e_y : (..., 3)
        Eq. (19) with the sign of eq. (20)-(21): ``e_y . g_v >= 0``.
    e_z : (..., 3)
        Eq. (18), ``-n`` (unit, orthogonal to ``e_x``).

    Raises
    ------
    DegenerateGeometryError
        Coincident contacts, or ``n`` along the contact axis.
    """
    p1, p2 = _vectors(c1, "c1"), _vectors(c2, "c2")
    nv = _vectors(n, "n")
    g = _vectors(gravity, "gravity").reshape(3)
    ex = p1 - p2  # eq. (17)
    dist = np.linalg.norm(ex, axis=-1, keepdims=True)
    if np.any(dist < 1e-9):
        raise DegenerateGeometryError("the two contacts coincide: no closing axis (eq. 17)")
    ex = ex / dist
    nv = nv - np.sum(nv * ex, axis=-1, keepdims=True) * ex
    norm = np.linalg.norm(nv, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise DegenerateGeometryError(
            "the ellipse axis n is parallel to the contact axis: no approach direction (eq. 18)"
        )
    ez = -nv / norm  # eq. (18)
    ey = np.cross(ex, ez)  # eq. (19)
    sign = np.where(np.einsum("...k,k->...", ey, g) < 0.0, -1.0, 1.0)  # eq. (20)
    return ex, sign[..., None] * ey, ez  # eq. (21)


def grasp_poses(
    c1: ArrayLike, c2: ArrayLike, n: ArrayLike, gravity: ArrayLike = GRAVITY
) -> FloatArray:
    """Grasp-frame poses ``(..., 4, 4)`` in the world from eq. (17)-(21) (see the module docstring)."""
    _, ey, ez = paper_axes(c1, c2, n, gravity)
    x = np.cross(ey, ez)
    centre = 0.5 * (np.asarray(c1, dtype=np.float64) + np.asarray(c2, dtype=np.float64))
    T = np.zeros((*ez.shape[:-1], 4, 4))
    T[..., :3, 0], T[..., :3, 1], T[..., :3, 2], T[..., :3, 3] = x, ey, ez, centre
    T[..., 3, 3] = 1.0
    return T


def ellipse_grasp_poses(ellipses: Ellipses, gravity: ArrayLike = GRAVITY) -> FloatArray:
    """(M, 4, 4) grasp poses of all ellipses, eq. (17)-(21) (:func:`grasp_poses`)."""
    if len(ellipses) == 0:
        return np.zeros((0, 4, 4))
    c = ellipses.contacts
    return grasp_poses(c[:, 0], c[:, 1], ellipses.axes[:, 1], gravity)


def grasp_width(ellipses: Ellipses, gripper: GripperSpec, clearance: float = 0.01) -> FloatArray:
    """Opening before closing ``(M,)``: the section's extent along the closing axis plus
    ``clearance`` (m) on each side, at most the stroke."""
    if not (isinstance(clearance, int | float) and np.isfinite(clearance) and clearance >= 0.0):
        raise ValidationError(f"clearance must be a non-negative distance (m), got {clearance!r}")
    return np.minimum(gripper.stroke, 2.0 * ellipses.half_span + 2.0 * clearance)


def grasp_from_ellipse(
    ellipses: Ellipses,
    index: int,
    *,
    gravity: ArrayLike = GRAVITY,
    gripper: GripperSpec,
    clearance: float = 0.01,
    score: float = float("nan"),
) -> Grasp:
    """The :class:`Grasp` of ellipse ``index``, eq. (17)-(21).

    Parameters
    ----------
    ellipses : Ellipses
    index : int
        Row of ``ellipses`` (the middle ellipse of the most probable region, for the planner).
    gravity : (3,) array_like
        ``g_v``.
    gripper : GripperSpec
        Gives the stroke that bounds the opening.
    clearance : float
        Free space left on each side of the section when opening (m).
    score : float
        Stored as the grasp's score (for example the region's ``p(g | c)``).
    """
    if not isinstance(ellipses, Ellipses):
        raise ValidationError(f"grasp_from_ellipse takes Ellipses, got {type(ellipses).__name__}")
    if isinstance(index, bool) or not isinstance(index, int | np.integer):
        raise ValidationError(f"index must be an integer, got {index!r}")
    if not -len(ellipses) <= int(index) < len(ellipses):
        raise ValidationError(f"index {index} is out of range for {len(ellipses)} ellipses")
    i = int(index)
    c = ellipses.contacts[i]
    pose = grasp_poses(c[0], c[1], ellipses.axes[i, 1], gravity)
    width = float(grasp_width(ellipses.select([i]), gripper, clearance)[0])
    info = {
        "planner": "decomposition",
        "ellipse": i,
        "pair": int(ellipses.pair[i]),
        "fit": float(ellipses.fit[i]),
        "a": float(ellipses.a[i]),
        "b": float(ellipses.b[i]),
        "elevation": float(ellipses.elevation[i]),
    }
    return Grasp(pose=pose, width=width, score=float(score), info=info)
