"""Synthetic single views of primitive objects on a table, as a depth camera would give them.

An object (a box or an upright cylinder) stands on the plane z = 0 at the origin; a Kinect-like
camera on an orbit around it (distance, elevation, azimuth) looks at its centre. The view is
ray-cast (:mod:`gxprob.geometry.raycast`), so only the visible surface appears, with the depth noise
of :class:`~gxprob.geometry.camera.DepthNoise`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import ValidationError
from gxprob.geometry import se3
from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.raycast import Mesh, box_mesh, capture, cylinder_mesh, plane_mesh

__all__ = ["Primitive", "orbit_pose", "primitive_view"]


@dataclass(frozen=True)
class Primitive:
    """A box (``size`` = x, y, z extents) or an upright cylinder (``size`` = diameter, height), in m.

    ``yaw`` (rad) turns the object about the vertical axis.
    """

    kind: Literal["box", "cylinder"]
    size: tuple[float, ...]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        n = {"box": 3, "cylinder": 2}.get(self.kind)
        if n is None:
            raise ValidationError(f"a primitive is a 'box' or a 'cylinder', got {self.kind!r}")
        if len(self.size) != n or not all(math.isfinite(s) and s > 0 for s in self.size):
            raise ValidationError(
                f"a {self.kind} needs {n} positive sizes in metres, got {self.size}"
            )

    @property
    def height(self) -> float:
        return float(self.size[-1])

    def mesh(self) -> Mesh:
        """Triangle mesh standing on z = 0."""
        pose = se3.matrix_from_rotation_translation(
            se3.rotation_about_axis([0.0, 0.0, 1.0], self.yaw), np.zeros(3), check=False
        )
        if self.kind == "box":
            return box_mesh(self.size, pose)
        return cylinder_mesh(self.size[0] / 2.0, self.size[1], pose, resolution=96)

    def to_dict(self) -> dict[str, object]:
        return {"kind": self.kind, "size": list(self.size), "yaw": self.yaw}


def orbit_pose(
    target: NDArray[np.float64] | tuple[float, float, float],
    distance: float,
    elevation: float,
    azimuth: float,
) -> NDArray[np.float64]:
    """Camera-to-world pose on a sphere around ``target`` looking at it (OpenCV convention).

    Parameters
    ----------
    target : (3,) point looked at (m)
    distance : float
        Distance from the target (m).
    elevation : float
        Angle above the horizontal plane of the target (rad).
    azimuth : float
        Angle about +z from the +x axis (rad): 0 puts the camera on the +x side.
    """
    t = np.asarray(target, dtype=np.float64)
    eye = t + distance * np.array(
        [
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            math.sin(elevation),
        ]
    )
    return se3.look_at(eye, t, up=(0.0, 0.0, 1.0))


def primitive_view(
    primitive: Primitive,
    *,
    distance: float = 0.8,
    elevation: float = math.radians(20.0),
    azimuth: float = 0.0,
    intrinsics: Intrinsics | None = None,
    noise: DepthNoise | None = None,
    seed: int | None = 0,
) -> PointCloud:
    """The object's points seen from one camera on its orbit, table excluded.

    Parameters
    ----------
    primitive : Primitive
    distance, elevation, azimuth : float
        Camera orbit (m, rad, rad) around the object's centre; see :func:`orbit_pose`.
    intrinsics : Intrinsics, optional
        Default: a Kinect v1 (640 x 480).
    noise : DepthNoise, optional
        Default: the Kinect-like model; ``DepthNoise.off()`` for exact depth.
    seed : int, optional
        Seed of the noise.

    Returns
    -------
    PointCloud
        World-frame points of the object only, viewpoint set, no normals.
    """
    intrinsics = intrinsics or Intrinsics.kinect()
    noise = DepthNoise() if noise is None else noise
    pose = orbit_pose((0.0, 0.0, primitive.height / 2.0), distance, elevation, azimuth)
    meshes = [primitive.mesh(), plane_mesh((3.0, 3.0))]
    return capture(meshes, intrinsics, pose, noise, seed, target=0)
