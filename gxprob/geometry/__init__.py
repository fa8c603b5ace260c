"""Geometry of point clouds: SE(3) poses, clouds, segmentation, the PCA object frame."""

from gxprob.geometry import se3
from gxprob.geometry.pointcloud import PointCloud

__all__ = ["PointCloud", "se3"]
