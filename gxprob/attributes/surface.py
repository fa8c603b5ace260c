"""An optional surface attribute: how much of a view is developable (flat or curved one way only).

The paper's three attributes (elongation, roundness, size) describe the object's gross shape; they
do not tell a can from a pear of the same size, nor a box from a tool of the same extents. What
stocked goods (boxes, cans, bottles) share is their *surface*: faces and sides that are flat or
curved about one direction only (zero Gaussian curvature, a developable surface), where fruit and
balls are curved both ways and tools break into small parts, edges and holes.

:func:`developability` measures the fraction of a view's surface whose normals, over a
neighbourhood of about 2 cm, spread in at most one direction. It is **optional**: registered, but
measured only by a knowledge base that names it (``KnowledgeBase.open(..., attributes=[...,
"developability"])``), so the paper's figures (Fig. 3-4) keep their three attributes. The
active-learning test and notebook 07 use it to learn everyday labels (pour, store) that the
paper's attributes cannot express.

The ``noise`` and ``population`` figures are measured on simulated Kinect views at 0.7 m:
``tests/attributes/test_surface.py`` re-measures the noise and fails if it drifts.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gxprob.attributes.registry import Attribute, register
from gxprob.constants import tol
from gxprob.errors import CloudError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.hand import GripperSpec

__all__ = [
    "DEVELOPABILITY",
    "NEIGHBOURHOOD_RADIUS",
    "NEIGHBOURS",
    "NORMAL_RADIUS",
    "SPREAD",
    "VOXEL",
    "developability",
    "normal_spread",
]

FloatArray = NDArray[np.float64]

VOXEL = 0.004
"""Grid (m) the view is thinned to first, so that a neighbourhood covers the same area on a dense
near view and a sparse far one."""

NORMAL_RADIUS = 0.012
"""Radius (m) of the normals' own estimate (open3d, at most 60 neighbours), on the thinned view."""

NEIGHBOURHOOD_RADIUS = 0.025
"""Radius (m) within which a point's neighbours' normals are compared."""

NEIGHBOURS = 64
"""At most this many neighbours (the nearest): about 1.8 cm of radius on a 4 mm grid."""

SPREAD = 0.010
"""A neighbourhood is developable when the second eigenvalue of its normals' covariance is below
this (a unit-vector variance: 0.01 is a spread of about 0.1 rad, 6 degrees). Kinect noise at 0.7 m
gives flat faces 0.001 or less; a 3.3 cm tennis ball about 0.03; a cylinder's side keeps its
second eigenvalue near the noise, since its normals turn about one axis only."""


def normal_spread(points: FloatArray, normals: FloatArray) -> FloatArray:
    """Second eigenvalue of each neighbourhood's normal covariance, (N,) from (N, 3) and (N, 3).

    The neighbourhood of point ``i`` is its ``NEIGHBOURS`` nearest points within
    ``NEIGHBOURHOOD_RADIUS`` (itself included); their normals are turned to agree with ``i``'s (the
    estimate's signs are arbitrary) and their 3 x 3 covariance is taken. Its eigenvalues
    ``l0 <= l1 <= l2``: a plane has all three near zero, a cylinder's side one large (``l2``), a
    doubly curved patch two (``l1`` and ``l2``). ``l1`` is returned.
    """
    from scipy.spatial import cKDTree

    k = min(NEIGHBOURS, len(points))
    dist, idx = cKDTree(points).query(points, k=k, distance_upper_bound=NEIGHBOURHOOD_RADIUS)
    valid = np.isfinite(dist)  # (N, k): the query pads missing neighbours with inf
    idx = np.where(valid, idx, 0)
    n = normals[idx]  # (N, k, 3)
    n = n * np.where(np.einsum("nkc,nc->nk", n, normals) < 0.0, -1.0, 1.0)[..., None]
    w = valid / valid.sum(axis=1, keepdims=True)  # (N, k), rows sum to 1
    mean = np.einsum("nk,nkc->nc", w, n)
    centred = n - mean[:, None, :]
    cov = np.einsum("nk,nki,nkj->nij", w, centred, centred)
    return np.linalg.eigvalsh(cov)[:, 1]


def developability(cloud: PointCloud, frame: ObjectFrame, gripper: GripperSpec) -> FloatArray:
    """Fraction (1,) in [0, 1] of the view's surface that is flat or singly curved.

    The view is thinned to a ``VOXEL`` grid (so that the fraction is of area, not of points),
    normals are estimated on it (``NORMAL_RADIUS``), and a point counts as developable when the
    :func:`normal_spread` of its neighbourhood is below ``SPREAD``. Boxes read 0.9-1.0 (their edges
    are the rest), cans and bottles 0.8-0.9, fruit and balls 0-0.4, tools 0.3-0.75.

    Raises
    ------
    CloudError
        Fewer than ``tol.min_frame_points`` points are left on the grid.
    """
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(cloud.points)))
    pc = pc.voxel_down_sample(VOXEL)
    if len(pc.points) < tol.min_frame_points:
        raise CloudError(
            f"developability needs at least {tol.min_frame_points} points on a {VOXEL * 1e3:.0f} "
            f"mm grid, the view has {len(pc.points)}; capture a closer or larger view"
        )
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=NORMAL_RADIUS, max_nn=60))
    spread = normal_spread(np.asarray(pc.points), np.asarray(pc.normals))
    return np.array([float(np.mean(spread < SPREAD))])


DEVELOPABILITY = register(
    Attribute(
        name="developability",
        dim=1,
        fn=developability,
        low=(0.0,),
        high=(1.0,),
        noise=(0.07,),
        scale=(0.08,),
        epsilon=0.05,
        population_mean=(0.70,),
        population_std=(0.25,),
        negative_scale=(0.25,),
        optional=True,
        doc=(
            "Fraction of the view's surface that is developable (flat, or curved about one "
            "direction only), from the spread of the normals over 2 cm neighbourhoods of a 4 mm "
            "grid. Boxes 0.9-1.0, cans and bottles 0.8-0.9, fruit and balls 0-0.4, tools "
            "0.3-0.75. noise 0.07: per-view std over six views (0 to 45 degrees of elevation) of a "
            "cylinder and two cuboids, 0.04-0.08: a view that shows the top rim reads lower. scale 0.08: spread of a class. negative_scale 0.25: one-sided, the "
            "not-afforded objects of a task it decides (a tool, a fruit, a toy box) spread like "
            "household objects in general. epsilon 0.05: about one view's noise. "
            "Optional: measured only by a knowledge base that names it."
        ),
    )
)
