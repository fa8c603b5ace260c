"""Depth rendering of triangle meshes by ray casting (open3d RaycastingScene), without PyBullet.

A pinhole camera (:class:`~gxprob.geometry.camera.Intrinsics`, pose camera-to-world in the OpenCV
convention) casts one ray through each pixel centre; the first hit gives the z depth, the world
normal of the hit triangle and the index of the mesh. Only the visible surface appears, as with a
real depth camera; :func:`capture` adds the sensor noise and back-projects to a
:class:`~gxprob.geometry.pointcloud.PointCloud`. Primitive builders make boxes, cylinders and a
ground plane standing on z = 0.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob import _lazy
from gxprob.errors import CloudError, ShapeError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.geometry.pointcloud import PointCloud

__all__ = [
    "DepthRender",
    "Mesh",
    "box_mesh",
    "capture",
    "cylinder_mesh",
    "plane_mesh",
    "render_depth",
]

FloatArray = NDArray[np.float64]
Mesh = tuple[NDArray[np.float64], NDArray[np.int64]]
"""A triangle mesh: ``(vertices (V, 3) float, triangles (F, 3) int)``, wound outwards."""

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class DepthRender:
    """What the ray caster sees.

    Attributes
    ----------
    depth : (H, W) float64
        z depth in the camera frame (m), 0 where no mesh was hit.
    normals : (H, W, 3) float64
        World-frame unit normals of the hit triangles, turned towards the camera; 0 where no hit.
    ids : (H, W) int64
        Index of the hit mesh in the list given to :func:`render_depth`, -1 where no hit.
    intrinsics : Intrinsics
    camera_pose : (4, 4) float64
        Camera-to-world pose.
    """

    depth: FloatArray
    normals: FloatArray
    ids: NDArray[np.int64]
    intrinsics: Intrinsics
    camera_pose: FloatArray

    def cos_incidence(self) -> FloatArray:
        """(H, W) cosine between each pixel's ray and the surface normal (1 head-on, NaN no hit)."""
        rays = se3.rotate(self.camera_pose, self.intrinsics.rays(), check=False)
        cos = -np.einsum("hwk,hwk->hw", self.normals, rays)
        return np.where(self.ids >= 0, np.clip(cos, 0.0, 1.0), np.nan)


def _as_mesh(mesh: object, index: int) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    """Vertices float32 and triangles uint32 of a (V, T) tuple or an open3d triangle mesh."""
    o3d = _lazy.open3d()
    if isinstance(mesh, o3d.geometry.TriangleMesh):
        V, F = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    elif isinstance(mesh, o3d.t.geometry.TriangleMesh):
        V, F = mesh.vertex.positions.numpy(), mesh.triangle.indices.numpy()
    elif isinstance(mesh, tuple | list) and len(mesh) == 2:
        V, F = np.asarray(mesh[0]), np.asarray(mesh[1])
    else:
        raise ValidationError(
            f"mesh {index} must be a (vertices (V, 3), triangles (F, 3)) pair or an open3d "
            f"TriangleMesh, got {type(mesh).__name__}"
        )
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise ShapeError(
            f"mesh {index}: expected vertices (V, 3) and triangles (F, 3), actual shapes = "
            f"{V.shape}, {F.shape}"
        )
    if not np.issubdtype(F.dtype, np.integer) or not np.issubdtype(V.dtype, np.number):
        raise ShapeError(f"mesh {index}: vertices must be numbers and triangles integer indices")
    if not np.all(np.isfinite(V)):
        raise ValidationError(f"mesh {index}: vertices contain NaN or inf")
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise ValidationError(
            f"mesh {index}: triangle indices must lie in [0, {len(V)}), got [{F.min()}, {F.max()}]"
        )
    return np.ascontiguousarray(V, dtype=np.float32), np.ascontiguousarray(F, dtype=np.uint32)


def render_depth(
    meshes: Sequence[object], intrinsics: Intrinsics, camera_pose: ArrayLike
) -> DepthRender:
    """Ray-cast a depth image, world normals and mesh ids of ``meshes``.

    Parameters
    ----------
    meshes : sequence of Mesh or open3d TriangleMesh
        ``(vertices (V, 3), triangles (F, 3))`` pairs in the world frame, or open3d meshes (legacy
        or tensor). Winding does not matter: normals are turned towards the camera.
    intrinsics : Intrinsics
    camera_pose : (4, 4) array_like
        Camera-to-world pose, OpenCV convention (+z forward, +x right, +y down); see
        :func:`gxprob.geometry.se3.look_at`.

    Returns
    -------
    DepthRender
    """
    if not isinstance(intrinsics, Intrinsics):
        raise ValidationError(f"intrinsics must be an Intrinsics, got {type(intrinsics).__name__}")
    T = se3.validate_pose(camera_pose)
    if T.shape != (4, 4):
        raise ShapeError(f"camera_pose must be one (4, 4) pose, actual shape = {T.shape}")
    if isinstance(meshes, tuple) and len(meshes) == 2 and isinstance(meshes[0], np.ndarray):
        raise ValidationError("meshes is a list of meshes: wrap a single (V, F) pair as [(V, F)]")
    o3d = _lazy.open3d()
    scene = o3d.t.geometry.RaycastingScene()
    geometry_ids = []
    for i, mesh in enumerate(meshes):  # a handful of meshes, not a hot loop
        V, F = _as_mesh(mesh, i)
        geometry_ids.append(scene.add_triangles(o3d.core.Tensor(V), o3d.core.Tensor(F)))
    rays_cam = intrinsics.rays()
    dirs = se3.rotate(T, rays_cam, check=False)
    rays = np.concatenate([np.broadcast_to(T[:3, 3], dirs.shape), dirs], axis=-1)
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    t_hit = hit["t_hit"].numpy().astype(np.float64)
    gid = hit["geometry_ids"].numpy().astype(np.int64)
    seen = np.isfinite(t_hit)
    lookup = np.full(max(geometry_ids, default=0) + 1, -1, dtype=np.int64)
    lookup[np.asarray(geometry_ids, dtype=np.int64)] = np.arange(len(geometry_ids))
    ids = np.where(seen, lookup[np.where(seen, gid, 0)], -1)
    depth = np.where(seen, t_hit * rays_cam[..., 2], 0.0)
    n = hit["primitive_normals"].numpy().astype(np.float64)
    n = np.where(np.einsum("hwk,hwk->hw", n, dirs)[..., None] > 0.0, -n, n)
    normals = np.where(seen[..., None], n, 0.0)
    return DepthRender(depth, normals, ids, intrinsics, T)


def capture(
    meshes: Sequence[object],
    intrinsics: Intrinsics,
    camera_pose: ArrayLike,
    noise: DepthNoise | None = None,
    seed: int | np.random.Generator | None = None,
    *,
    target: int | None = None,
    max_depth: float | None = None,
    with_normals: bool = False,
) -> PointCloud:
    """Render a view and turn it into the world-frame cloud a depth camera would give.

    Parameters
    ----------
    meshes, intrinsics, camera_pose
        As for :func:`render_depth`.
    noise : DepthNoise, optional
        Sensor model, applied with the incidence angle of the rendered normals; noiseless if None.
    seed : int or numpy Generator, optional
        Seed of the noise.
    target : int, optional
        Keep only the pixels of ``meshes[target]`` (its visible, un-occluded surface).
    max_depth : float, optional
        Drop readings farther than this (m).
    with_normals : bool
        Attach the exact rendered normals (ground truth for tests; a real camera gives none).

    Returns
    -------
    PointCloud
        ``viewpoint`` = camera origin.

    Raises
    ------
    CloudError
        Nothing (or nothing of ``target``) is visible.
    """
    if target is not None and not (
        isinstance(target, int | np.integer) and 0 <= target < len(meshes)
    ):
        raise ValidationError(f"target must index one of the {len(meshes)} meshes, got {target!r}")
    render = render_depth(meshes, intrinsics, camera_pose)
    depth = render.depth
    if noise is not None:
        depth = noise.apply(depth, render.cos_incidence(), seed=seed)
    mask = (depth > 0.0) & (render.ids >= 0)
    if target is not None:
        mask &= render.ids == target
    if max_depth is not None:
        mask &= depth <= max_depth
    if not mask.any():
        what = "the scene" if target is None else f"mesh {target}"
        raise CloudError(
            f"{what} is not visible from this camera (nothing in view, occluded, or outside the "
            "sensor range of the noise model); aim the camera with se3.look_at or move it"
        )
    cloud = PointCloud.from_depth(depth, intrinsics, render.camera_pose, mask=mask)
    if with_normals:
        cloud = PointCloud(cloud.points, render.normals[mask], cloud.viewpoint)
    logger.debug("captured %d points (target=%s)", len(cloud), target)
    return cloud


def _orient_outward(V: FloatArray, F: NDArray[np.int64], centre: FloatArray) -> NDArray[np.int64]:
    """Flip triangles of a convex mesh whose normal points towards ``centre``."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(b - a, c - a)
    inward = np.einsum("ij,ij->i", n, (a + b + c) / 3.0 - centre) < 0.0
    F = F.copy()
    F[inward] = F[inward][:, ::-1]
    return F


def _place(V: FloatArray, pose: ArrayLike | None) -> FloatArray:
    if pose is None:
        return V
    T = se3.validate_pose(pose)
    if T.shape != (4, 4):
        raise ShapeError(f"pose must be one (4, 4) matrix, actual shape = {T.shape}")
    return se3.apply(T, V, check=False)


def _positive(values: ArrayLike, n: int, name: str) -> FloatArray:
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.shape != (n,) or not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise ValidationError(f"{name} must be {n} positive lengths (m), got {values!r}")
    return v


def box_mesh(extents: ArrayLike, pose: ArrayLike | None = None) -> Mesh:
    """A box of ``extents`` (3,) (m), centred on the z axis with its bottom face on z = 0.

    ``pose`` (4, 4) moves it from there. Returns ``(vertices (8, 3), triangles (12, 3))``.
    """
    e = _positive(extents, 3, "extents")
    corners = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
    V = (corners - [0.5, 0.5, 0.0]) * e  # vertex i = 4 x + 2 y + z
    quads = np.array(
        [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    )
    F = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return _place(V, pose), _orient_outward(V, F, np.array([0.0, 0.0, e[2] / 2.0]))


def cylinder_mesh(
    radius: float, height: float, pose: ArrayLike | None = None, resolution: int = 64
) -> Mesh:
    """A closed cylinder about the z axis with its bottom cap on z = 0.

    Parameters
    ----------
    radius, height : float
        Size (m).
    pose : (4, 4) array_like, optional
        Moves the cylinder from its default placement.
    resolution : int
        Number of segments around the axis (at least 3).

    Returns
    -------
    Mesh
        ``(vertices (2 k + 2, 3), triangles (4 k, 3))`` with k = ``resolution``.
    """
    r, h = _positive([radius, height], 2, "radius and height")
    if (
        isinstance(resolution, bool)
        or not isinstance(resolution, int | np.integer)
        or resolution < 3
    ):
        raise ValidationError(f"resolution must be an integer >= 3, got {resolution!r}")
    k = int(resolution)
    phi = 2.0 * np.pi * np.arange(k) / k
    ring = np.stack([r * np.cos(phi), r * np.sin(phi), np.zeros(k)], axis=1)
    top = ring + np.array([0.0, 0.0, h])
    V = np.concatenate([ring, top, [[0.0, 0.0, 0.0], [0.0, 0.0, h]]])
    i = np.arange(k)
    j = (i + 1) % k
    bc, tc = 2 * k, 2 * k + 1
    F = np.concatenate(
        [
            np.stack([i, j, k + j], axis=1),
            np.stack([i, k + j, k + i], axis=1),
            np.stack([np.full(k, bc), j, i], axis=1),
            np.stack([np.full(k, tc), k + i, k + j], axis=1),
        ]
    )
    return _place(V, pose), _orient_outward(V, F, np.array([0.0, 0.0, h / 2.0]))


def plane_mesh(size: ArrayLike = (2.0, 2.0), pose: ArrayLike | None = None) -> Mesh:
    """A rectangle of ``size`` (2,) (m) on z = 0, centred on the origin, facing +z."""
    sx, sy = _positive(size, 2, "size") / 2.0
    V = np.array([[-sx, -sy, 0.0], [sx, -sy, 0.0], [sx, sy, 0.0], [-sx, sy, 0.0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    return _place(V, pose), F
