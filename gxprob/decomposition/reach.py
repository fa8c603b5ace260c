"""Reachability of grasp ellipses by the hand (the graspability paper, sec. 4; the hand of :mod:`gxprob.hand`).

The hand, opened to the grasp width, swept from its pre-grasp (``approach`` back along the
approach) to the grasp, must not go below the support (the object rests on a horizontal support,
at the lowest point of its cloud unless told) nor hold cloud points in its palm or fingers
(:func:`collision_free`); a grasp that fails by less than half a pad's depth is first slid back
along its approach (:func:`retreat_grasps`). The boxes of the palm and fingers are
:func:`gxprob.hand.hand_boxes`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ValidationError
from gxprob.hand import GripperSpec, hand_boxes

__all__ = ["ROTATION_ERROR", "collision_free", "retreat_grasps"]

FloatArray = NDArray[np.float64]

ROTATION_ERROR = math.radians(5.0)
"""Rotation error of an executed grasp about its centre (rad), as an arm adds (the trials'
default :class:`~gxprob.sim.config.GraspNoise`): the hand must clear the support under it."""


def _lowest_corner(
    T: FloatArray, widths: FloatArray, gripper: GripperSpec, approach: float, tilt: float = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Lowest world height of the swept hand's corners, each lowered by ``tilt`` (rad) times its
    distance from the grasp centre (the most a rotation error of ``tilt`` about the centre lowers
    it, to first order), and the lower and upper corners ``(M, 3, 3)`` of the hand's boxes."""
    boxes = hand_boxes(gripper, widths, sweep=approach)  # (M, 3 boxes, [lo, hi], 3)
    lo, hi = boxes[:, :, 0], boxes[:, :, 1]
    bits = np.array([[(k >> j) & 1 for j in range(3)] for k in range(8)], dtype=bool)  # (8, 3)
    corners = np.where(bits[None, None], hi[:, :, None], lo[:, :, None])  # (M, 3, 8, 3)
    world_z = np.einsum("mj,mbcj->mbc", T[:, 2, :3], corners) + T[:, 2, 3, None, None]
    world_z = world_z - float(tilt) * np.linalg.norm(corners, axis=-1)
    return world_z.reshape(len(T), -1).min(axis=1), lo, hi


def _blocks(m: int, n: int, budget: int = 1_000_000) -> list[slice]:
    """Slices of ``m`` poses whose ``(block, n)`` point tests stay within ``budget`` entries."""
    size = max(1, budget // max(n, 1))
    return [slice(i, min(i + size, m)) for i in range(0, m, size)]


def retreat_grasps(
    poses: ArrayLike,
    widths: ArrayLike,
    support_height: float,
    points: ArrayLike | None = None,
    *,
    gripper: GripperSpec,
    approach: float = 0.05,
    clearance: float = 0.002,
    margin: float = 0.003,
    max_points: int = 2,
    max_retreat: float | None = None,
    rotation_error: float = ROTATION_ERROR,
) -> FloatArray:
    """Grasps moved back along their approach until the hand clears the support and the object.

    The ellipse centre puts the pads' middle on the contacts. A low section from above puts the
    fingertips into the support; contacts near the hand's side of a deep object put the palm into
    it. Sliding the hand back along its approach, by at most ``max_retreat`` (half the pad depth
    by default, so the pads still cover the contacts), clears both when it can: the least retreat
    that lifts the lowest corner ``clearance`` above the support and leaves at most
    ``max_points`` cloud points (sensor noise) within ``margin`` in front of the palm face and its
    footprint (as :func:`collision_free` grows the hand).
    Grasps that need no retreat, or more than ``max_retreat``, are unchanged (and
    :func:`collision_free` then rejects the latter).

    Parameters
    ----------
    poses : (M, 4, 4) array_like
    widths : (M,) array_like
    support_height : float
    points : (N, 3) array_like, optional
        The object's cloud; without it only the support is cleared.

    Returns
    -------
    (M, 4, 4) float64
    """
    T = np.array(poses, dtype=np.float64).reshape(-1, 4, 4)
    w = np.asarray(widths, dtype=np.float64).reshape(-1)
    limit = gripper.pad_depth / 2.0 if max_retreat is None else float(max_retreat)
    if len(T) == 0:
        return T
    low, _, _ = _lowest_corner(T, w, gripper, approach, rotation_error)
    deficit = support_height + clearance - low
    descent = -T[:, 2, 2]  # how much the approach points down
    need = np.where(
        deficit <= 0.0, 0.0, np.where(descent > 0.2, deficit / np.maximum(descent, 0.2), np.inf)
    )
    if points is not None and len(np.asarray(points)):
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        face = gripper.pad_depth / 2.0 - gripper.finger_length + float(margin)  # palm face, z
        k = min(max_points, len(pts) - 1)
        for block in _blocks(len(T), len(pts)):  # bounded (block, N, 3) temporaries
            Tb = T[block]
            local = np.matmul(pts[None] - Tb[:, None, :3, 3], Tb[:, :3, :3])  # R^T (p - t)
            foot = (np.abs(local[..., 0]) <= gripper.palm_width / 2.0 + margin) & (
                np.abs(local[..., 1]) <= gripper.palm_height / 2.0 + margin
            )
            behind = foot & (local[..., 2] <= face) & (local[..., 2] >= face - gripper.palm_depth)
            gap = np.where(behind, face - local[..., 2] + 1e-4, 0.0)  # retreat clearing a point
            need[block] = np.maximum(need[block], -np.partition(-gap, k, axis=1)[:, k])
    move = (need > 0.0) & (need <= limit)
    T[move, :3, 3] -= need[move, None] * T[move, :3, 2]
    return T


def collision_free(
    poses: ArrayLike,
    widths: ArrayLike,
    points: ArrayLike,
    *,
    gripper: GripperSpec,
    approach: float = 0.05,
    support_height: float | None = None,
    clearance: float = 0.002,
    margin: float = 0.003,
    max_points: int = 2,
    rotation_error: float = ROTATION_ERROR,
) -> NDArray[np.bool_]:
    """Which grasps the hand reaches without hitting the support or the object.

    The hand (palm and fingers, opened to ``widths``) is swept from the pre-grasp, ``approach``
    back along its approach axis, to the grasp. A grasp is free when every corner of that volume
    lies at least ``clearance`` above ``support_height`` and at most ``max_points`` cloud points
    (sensor noise) lie inside it grown by ``margin`` on every side (the execution error of an arm,
    3 mm by default, and surfaces the views do not show).

    Parameters
    ----------
    poses : (M, 4, 4) array_like
        Grasp frames in the world.
    widths : (M,) array_like
        Openings (m).
    points : (N, 3) array_like
        The object's cloud (m).
    support_height : float, optional
        Height of the support (m); the lowest cloud point by default.

    Returns
    -------
    (M,) bool
    """
    T = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    w = np.asarray(widths, dtype=np.float64).reshape(-1)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(w) != len(T):
        raise ValidationError(f"one width per pose: got {len(w)} widths for {len(T)} poses")
    if len(T) == 0:
        return np.zeros(0, dtype=bool)
    floor = float(pts[:, 2].min()) if support_height is None else float(support_height)
    low, lo, hi = _lowest_corner(T, w, gripper, float(approach), float(rotation_error))
    lo, hi = lo - float(margin), hi + float(margin)
    above = low >= floor + clearance - 1e-9
    count = np.zeros(len(T), dtype=np.int64)
    for b in _blocks(len(T), len(pts)):  # bounded (block, N, 3) temporaries
        local = np.matmul(pts[None] - T[b, None, :3, 3], T[b, :3, :3])  # R^T (p - t)
        inside = np.all(
            (local[:, None] >= lo[b, :, None]) & (local[:, None] <= hi[b, :, None]), axis=-1
        ).any(axis=1)  # (block, N)
        count[b] = inside.sum(axis=1)
    return above & (count <= max_points)
