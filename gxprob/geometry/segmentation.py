"""Scene segmentation: remove the supporting plane (RANSAC), then cluster the objects (DBSCAN).

Both steps run on a voxel grid (3 mm by default) and carry the result back to every point of the
full cloud, which keeps them fast on 20k-100k point views.

Failure policy. Passing *nothing* is an error: an empty cloud raises :class:`CloudError`, and so
does a cloud in which no plane with ``min_inliers`` points exists (``remove_plane`` was asked for a
plane that is not there). Finding *nothing* is a result: a plane with no object on it gives an empty
objects cloud, and a cloud with no cluster of ``min_points`` gives an empty list; both log a
warning.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from gxprob import _lazy
from gxprob._validate import positive_number
from gxprob.errors import CloudError, ValidationError
from gxprob.geometry.pointcloud import PointCloud

__all__ = ["SUPPORT_EXTENT", "SUPPORT_SHARE", "cluster", "remove_plane", "segment_objects",
           "support_warning"]  # fmt: skip

SUPPORT_EXTENT = 0.3
"""A plane holding most of a cloud is a support (a table top) when it is wider than this (m)."""
SUPPORT_SHARE = 0.5
"""... and holds at least this share of the cloud's points."""

FloatArray = NDArray[np.float64]
Seed = int | np.random.Generator | None
logger = logging.getLogger(__name__)

_UP = np.array([0.0, 0.0, 1.0])


def _count(value: int, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValidationError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _check_cloud(cloud: PointCloud, what: str) -> None:
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"{what} takes a PointCloud, got {type(cloud).__name__}")
    if len(cloud) == 0:
        raise CloudError(f"{what} got an empty cloud; check the capture or the previous step")


#: Largest voxel-grid extent along one axis: keeps the flattened voxel key inside int64.
MAX_VOXELS_PER_AXIS = 1 << 20


def _voxel_index(points: FloatArray, voxel: float) -> tuple[FloatArray, NDArray[np.int64]]:
    """Voxel-grid centroids and the voxel of every point.

    Parameters
    ----------
    points : (N, 3) float
    voxel : float
        Voxel edge (m).

    Returns
    -------
    centroids : (M, 3) float64
        Mean of the points in each occupied voxel.
    inverse : (N,) int64
        Row of ``centroids`` that each point belongs to.
    """
    span = np.ptp(points, axis=0) / voxel
    if not np.all(span < MAX_VOXELS_PER_AXIS):
        raise CloudError(
            f"the cloud spans {np.ptp(points, axis=0).max():.3g} m, more than {MAX_VOXELS_PER_AXIS} "
            f"voxels of {voxel} m along an axis; give coordinates in metres, or crop the cloud to the "
            "workspace first"
        )
    keys = np.floor((points - points.min(axis=0)) / voxel).astype(np.int64)
    dims = keys.max(axis=0) + 1
    flat = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    _, inverse = np.unique(flat, return_inverse=True)
    counts = np.bincount(inverse)
    centroids = np.stack([np.bincount(inverse, points[:, k]) for k in range(3)], axis=1)
    return centroids / counts[:, None], inverse


def _o3d_seed(seed: Seed) -> None:
    """Seed open3d's global generator (RANSAC) from ``seed``."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    _lazy.open3d().utility.random.seed(int(rng.integers(0, 2**31 - 1)))


def remove_plane(
    cloud: PointCloud,
    distance: float = 0.005,
    voxel: float | None = 0.003,
    ransac_n: int = 3,
    iterations: int = 1000,
    seed: Seed = None,
    *,
    min_inliers: int = 100,
    drop_below: bool = True,
) -> tuple[PointCloud, FloatArray]:
    """Find the dominant plane by RANSAC and remove it (and, by default, what lies beneath it).

    The plane is fitted with open3d's ``segment_plane`` on the voxelised cloud; the points of the
    full cloud within ``distance`` of it are then removed.

    Parameters
    ----------
    cloud : PointCloud
    distance : float
        Inlier distance to the plane (m).
    voxel : float or None
        Voxel edge (m) of the grid the plane is fitted on; None fits on all points.
    ransac_n, iterations : int
        Points per RANSAC hypothesis and number of hypotheses.
    seed : int or numpy Generator, optional
        Seeds open3d's global random generator before the fit.
    min_inliers : int
        Fewest points of the full cloud that the plane must hold.
    drop_below : bool
        Also drop the points on the far side of the plane from the camera (the floor under a table).

    Returns
    -------
    objects : PointCloud
        The points off the plane (may be empty), with their normals and the viewpoint.
    plane : (4,) float64
        ``(a, b, c, d)`` with ``a x + b y + c z + d = 0`` and a unit normal ``(a, b, c)`` that
        points towards the viewpoint (towards +z when the viewpoint is unknown).

    Raises
    ------
    CloudError
        Empty cloud, fewer than ``ransac_n`` points, or no plane with ``min_inliers`` points.
    """
    _check_cloud(cloud, "remove_plane")
    distance = positive_number(distance, "distance")
    ransac_n = _count(ransac_n, "ransac_n", 3)
    iterations = _count(iterations, "iterations", 1)
    min_inliers = _count(min_inliers, "min_inliers", 1)
    pts = cloud.points
    fit = pts if voxel is None else _voxel_index(pts, positive_number(voxel, "voxel"))[0]
    if len(fit) < ransac_n:
        raise CloudError(
            f"remove_plane needs at least {ransac_n} points (after the {voxel} m voxel grid), "
            f"the cloud has {len(fit)}; pass a denser cloud or a smaller voxel"
        )
    o3d = _lazy.open3d()
    _o3d_seed(seed)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(fit)))
    model, _ = pcd.segment_plane(float(distance), ransac_n, iterations)
    plane = np.asarray(model, dtype=np.float64).reshape(4)
    norm = float(np.linalg.norm(plane[:3]))
    if not np.isfinite(norm) or norm < 1e-12:
        raise CloudError(
            "no supporting plane could be fitted (the points are collinear or coincide); pass a "
            "view that shows the table, or segment=False for a cloud of the object alone"
        )
    plane /= norm
    if cloud.viewpoint is not None:  # the camera's side of the plane is "above"
        side = float(plane @ np.append(cloud.viewpoint, 1.0))
    else:
        side = float(plane[:3] @ _UP)
    if side < 0.0:
        plane = -plane
    signed = pts @ plane[:3] + plane[3]
    on_plane = np.abs(signed) <= distance
    n_plane = int(on_plane.sum())
    if n_plane < min_inliers:
        raise CloudError(
            f"no supporting plane found: the best plane holds {n_plane} points, fewer than "
            f"min_inliers={min_inliers}; cluster the cloud directly, or lower min_inliers"
        )
    keep = signed > distance if drop_below else ~on_plane
    objects = cloud.select(keep)
    logger.debug("plane %s: %d inliers, %d points left", np.round(plane, 4), n_plane, len(objects))
    if len(objects) == 0:
        logger.warning("remove_plane: nothing left once the plane is removed (an empty surface?)")
    return objects, plane


def cluster(
    cloud: PointCloud, eps: float = 0.01, min_points: int = 10, voxel: float | None = 0.003
) -> list[PointCloud]:
    """Split a cloud into objects by DBSCAN (open3d) on its voxel grid.

    Every point takes the label of its voxel; points in noise voxels are dropped.

    Parameters
    ----------
    cloud : PointCloud
        Usually the objects left by :func:`remove_plane`.
    eps : float
        DBSCAN neighbourhood radius (m); must exceed ``voxel`` so adjacent voxels connect.
    min_points : int
        DBSCAN core-point threshold, counted in voxels (in points when ``voxel`` is None).
    voxel : float or None
        Voxel edge (m); None clusters all points.

    Returns
    -------
    list of PointCloud
        One cloud per cluster, largest first (by number of points of the full cloud); an empty list
        (with a warning logged) when no cluster forms.

    Raises
    ------
    CloudError
        Empty cloud.
    """
    _check_cloud(cloud, "cluster")
    eps = positive_number(eps, "eps")
    min_points = _count(min_points, "min_points", 1)
    pts = cloud.points
    if voxel is None:
        centres, inverse = pts, np.arange(len(pts))
    else:
        voxel = positive_number(voxel, "voxel")
        if eps <= voxel:
            raise ValidationError(f"eps ({eps}) must exceed voxel ({voxel}); neighbours never meet")
        centres, inverse = _voxel_index(pts, voxel)
    o3d = _lazy.open3d()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(centres)))
    labels = np.asarray(pcd.cluster_dbscan(eps, min_points), dtype=np.int64)[inverse]
    if labels.max(initial=-1) < 0:
        logger.warning(
            "cluster: no cluster of %d voxels within eps=%.4g m in %d points",
            min_points,
            eps,
            len(pts),
        )
        return []
    sizes = np.bincount(labels[labels >= 0])
    order = np.argsort(-sizes, kind="stable")
    rank = np.full(len(sizes), -1)
    rank[order] = np.arange(len(sizes))
    point_rank = np.where(labels >= 0, rank[np.maximum(labels, 0)], len(sizes))
    by_rank = np.argsort(point_rank, kind="stable")
    bounds = np.cumsum(sizes[order])
    return [cloud.select(idx) for idx in np.split(by_rank[: bounds[-1]], bounds[:-1])]


def segment_objects(
    cloud: PointCloud,
    *,
    distance: float = 0.005,
    voxel: float | None = 0.003,
    eps: float = 0.01,
    min_points: int = 10,
    iterations: int = 1000,
    min_inliers: int = 100,
    seed: Seed = None,
) -> list[PointCloud]:
    """Objects on a supporting surface: :func:`remove_plane`, then :func:`cluster`.

    Returns
    -------
    list of PointCloud
        Largest first; empty (with a warning logged) when nothing stands on the plane.
    """
    objects, _ = remove_plane(
        cloud, distance, voxel, iterations=iterations, seed=seed, min_inliers=min_inliers
    )
    if len(objects) == 0:
        return []
    return cluster(objects, eps=eps, min_points=min_points, voxel=voxel)


def support_warning(cloud: PointCloud, seed: Seed = 0) -> str | None:
    """A sentence when ``cloud`` looks like it holds its support: a plane (1 cm) with at least
    :data:`SUPPORT_SHARE` of the points that is wider than :data:`SUPPORT_EXTENT`; None
    otherwise (and for clouds too small to tell). The measured object would then be the table
    with the object on it."""
    if len(cloud) < 100:
        return None
    fit = _voxel_index(cloud.points, 0.005)[0]
    if len(fit) < 3:
        return None
    o3d = _lazy.open3d()
    _o3d_seed(seed)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(fit)))
    _, inliers = pcd.segment_plane(0.01, 3, 200)
    on = fit[np.asarray(inliers, dtype=np.int64)]
    share = len(on) / len(fit)
    extent = float(np.max(on.max(axis=0) - on.min(axis=0))) if len(on) else 0.0
    if share < SUPPORT_SHARE or extent < SUPPORT_EXTENT:
        return None
    return (
        f"{100 * share:.0f} % of the view lies on one plane {100 * extent:.0f} cm wide: it looks "
        "like the table the object stands on, which would be measured as the object"
    )
