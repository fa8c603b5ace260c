"""Helpers of the simulation tests: side grasps built from an object's bounds."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.geometry import se3


def grasp_pose(centre: ArrayLike, closing: ArrayLike, approach: ArrayLike) -> NDArray[np.float64]:
    """(4, 4) grasp frame at ``centre`` with +x = ``closing``, +z = ``approach``, +y = z x x."""
    x = np.asarray(closing, dtype=np.float64)
    z = np.asarray(approach, dtype=np.float64)
    x, z = x / np.linalg.norm(x), z / np.linalg.norm(z)
    return se3.matrix_from_rotation_translation(np.stack([x, np.cross(z, x), z], axis=-1), centre)


def side_grasp(scene, body: int, reach: float = 0.03) -> NDArray[np.float64]:
    """A horizontal side grasp centred on the object's bounds: closing across its thinner horizontal
    extent, approaching along the other, the pads ``reach`` (m) inside the near face (or at the centre
    when the object is shallower), so the palm stays clear of it. Measured in the saved world."""
    scene.reset()
    lo, hi = scene.aabb(body)
    centre, ext = (lo + hi) / 2.0, hi - lo
    if ext[0] <= ext[1]:
        closing, approach = np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0])
    else:
        closing, approach = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    depth = float(ext @ np.abs(approach))
    near = centre - approach * depth / 2.0
    return grasp_pose(near + approach * min(depth / 2.0, reach), closing, approach)
