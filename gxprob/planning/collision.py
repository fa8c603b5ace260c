"""Vectorised hand collision check: the palm and finger boxes of a GripperSpec against a cloud and
the supporting plane (the planner's rejection of infeasible poses, paper 000 sec. V-C)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.constants import DEFAULT_GRIPPER, GripperSpec
from gxprob.errors import ShapeError

__all__ = ["collision_free", "hand_boxes"]

FloatArray = NDArray[np.float64]


def hand_boxes(gripper: GripperSpec = DEFAULT_GRIPPER, width: float | None = None) -> FloatArray:
    """``(3, 2, 3)`` boxes ``[lo, hi]`` of the palm and the two open fingers, in the grasp frame.

    The geometry of ``gxprob/sim/gripper.py``: fingertips half a pad ahead of the origin, fingers
    ``finger_length`` long with their inner faces ``width / 2`` from the centre, palm behind them.
    """
    g = gripper
    w = g.stroke if width is None else float(width)
    z_tip = 0.5 * g.pad_depth
    z_root = z_tip - g.finger_length
    hy_p, hy_f = 0.5 * g.palm_height, 0.5 * g.finger_width
    palm = [[-0.5 * g.palm_width, -hy_p, z_root - g.palm_depth], [0.5 * g.palm_width, hy_p, z_root]]
    right = [[0.5 * w, -hy_f, z_root], [0.5 * w + g.finger_thickness, hy_f, z_tip]]
    left = [[-0.5 * w - g.finger_thickness, -hy_f, z_root], [-0.5 * w, hy_f, z_tip]]
    return np.array([palm, right, left], dtype=np.float64)


def collision_free(
    poses: ArrayLike,
    points: ArrayLike,
    plane_z: float | None,
    gripper: GripperSpec = DEFAULT_GRIPPER,
    *,
    width: float | None = None,
    margin: float = 0.002,
    finger_clearance: float = 0.003,
    clearance: float = 0.003,
    min_hits: int = 2,
) -> NDArray[np.bool_]:
    """``(M,)`` True where the open hand at ``poses (M, 4, 4)`` clears the cloud and the plane.

    A pose collides when at least ``min_hits`` of ``points (P, 3)`` lie inside a hand box shrunk
    by ``margin`` (m; tolerates sensor noise on the palm), or inside a finger box grown by
    ``finger_clearance`` towards the grasp centre (a partial view misses the object's flanks at
    grazing angles, so the open fingers must clear the visible surface by that much), or when a box
    corner lies below ``plane_z + clearance`` (``plane_z=None``: no plane).
    """
    T = np.asarray(poses, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ShapeError(f"expected poses of shape (M, 4, 4), actual shape = {T.shape}")
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    boxes = hand_boxes(gripper, width)
    R, t = T[:, :3, :3], T[:, :3, 3]
    ok = np.ones(T.shape[0], dtype=bool)
    if plane_z is not None:
        corners = np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), axis=-1).reshape(
            -1, 3
        )
        c = np.where(corners[None, :, :] == 1, boxes[:, None, 1, :], boxes[:, None, 0, :])
        c = c.reshape(-1, 3)  # (24, 3)
        z = np.einsum("mj,cj->mc", R[:, 2, :], c) + t[:, 2, None]
        ok &= z.min(axis=1) > float(plane_z) + clearance
    if P.shape[0]:
        # points in each hand frame: R^T (p - t), (M, P, 3)
        local = np.einsum("mji,mpj->mpi", R, P[None, :, :] - t[:, None, :])
        lo, hi = boxes[:, 0] + margin, boxes[:, 1] - margin
        hi[2, 0] += margin + finger_clearance  # left finger (x < 0): its inner face moves inwards
        lo[1, 0] -= margin + finger_clearance  # right finger (x > 0)
        inside = np.all(
            (local[:, :, None, :] > lo[None, None]) & (local[:, :, None, :] < hi[None, None]),
            axis=-1,
        ).any(axis=-1)
        ok &= inside.sum(axis=1) < int(min_hits)
    return ok
