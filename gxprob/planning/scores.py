"""The two factors of the planner's target (Hjelm et al. 2014, eq. 4 and 6-7).

* ``f1(x | theta, O) = t(g(x, O))``: the task constraint at the main-axis fraction of the grasp
  centre (eq. 4), :func:`log_f1`. Without a task, ``f1 = 1``.
* ``f2(x | i, O)`` (eq. 6-7): the SE(3) cross-correlation of prototype ``i``'s surface density with
  the object's (:func:`object_density`), a distribution computation that lives in
  :mod:`gxprob.distributions.cross_correlation` (``CrossCorrelation``, ``log_f2_exact``,
  ``log_f2_mc``, ``log_f2_is``; their old names here warn for one release).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob._compat import moved_names
from gxprob.distributions.cross_correlation import as_poses
from gxprob.distributions.surface_density import SurfaceDensity
from gxprob.errors import CloudError, ValidationError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.models.task_constraint import TaskConstraint

__all__ = ["DEFAULT_LOC_H", "DEFAULT_ORI_H", "log_f1", "object_density"]

FloatArray = NDArray[np.float64]

_MOVED = ("CrossCorrelation", "log_f2_exact", "log_f2_is", "log_f2_mc")
"""Names that moved to :mod:`gxprob.distributions.cross_correlation` (kept one release)."""


__getattr__ = moved_names(
    __name__, {n: f"gxprob.distributions.cross_correlation.{n}" for n in _MOVED}
)


DEFAULT_LOC_H = 0.004
"""Position bandwidth (m) of object and prototype densities."""
DEFAULT_ORI_H = 0.3
"""Orientation bandwidth (rad) of object and prototype densities."""


def object_density(
    cloud: PointCloud,
    loc_h: float = DEFAULT_LOC_H,
    ori_h: float = DEFAULT_ORI_H,
    *,
    spacing: float | None = None,
) -> SurfaceDensity:
    """The object's surface density ``q`` (unprepared), one kernel per voxel of ``spacing`` (m).

    Raises
    ------
    CloudError
        The cloud has no normals (estimate them first, towards the viewpoint) or no points.
    """
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"object_density needs a PointCloud, got {type(cloud).__name__}")
    if not cloud.has_normals:
        raise CloudError(
            "the object's cloud has no normals; estimate them (cloud.estimate_normals(), oriented "
            "towards the viewpoint) or observe it through a KnowledgeBase, which does"
        )
    if len(cloud) == 0:
        raise CloudError("the object's cloud is empty; capture a view that shows the object")
    if spacing is not None:
        cloud = cloud.voxel_down_sample(spacing)
    return SurfaceDensity.from_cloud(cloud, loc_h, ori_h)


def log_f1(frame: ObjectFrame, constraint: TaskConstraint | None, poses: ArrayLike) -> FloatArray:
    """``log f1(x | theta, O) = log t(g(x, O))`` for poses ``(M, 4, 4)`` -> ``(M,)``; 0 without a task."""
    T = as_poses(poses)
    if constraint is None:
        return np.zeros(T.shape[0])
    return np.asarray(constraint.log_prob(frame.fraction(T[:, :3, 3])), dtype=np.float64)
