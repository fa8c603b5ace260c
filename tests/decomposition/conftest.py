"""Shared clouds of the decomposition tests: ray-cast Kinect-like views of primitives.

The graspability paper captures each object with two calibrated Kinects facing each other, because one view
rarely shows both contact faces; ``two_kinect_view`` does the same with two seeded, noisy ray-cast
views (normals estimated per view, oriented to its camera, then merged).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.synthetic import Primitive, primitive_view


def two_kinect_view(primitive: Primitive, distance: float = 0.6, seed: int = 0) -> PointCloud:
    """Two opposite views (azimuth 0 and pi) of ``primitive``, voxelised at 2 mm, with normals."""
    views = [
        primitive_view(primitive, distance=distance, azimuth=az, seed=seed + k)
        .voxel_down_sample(0.002)
        .estimate_normals()
        for k, az in enumerate((0.0, math.pi))
    ]
    return PointCloud(
        np.concatenate([v.points for v in views]), np.concatenate([v.normals for v in views])
    )


CYLINDER = Primitive.cylinder(0.03, 0.2)
BOX = Primitive("box", (0.05, 0.1, 0.2))


@pytest.fixture(scope="session")
def cylinder_pair_view() -> PointCloud:
    return two_kinect_view(CYLINDER)


@pytest.fixture(scope="session")
def box_pair_view() -> PointCloud:
    return two_kinect_view(BOX)


@pytest.fixture(scope="session")
def box_single_view() -> PointCloud:
    return primitive_view(Primitive("box", (0.05, 0.1, 0.2), yaw=0.5), distance=0.6, seed=3)
