"""Synthetic surfaces with exact normals and side grasps on them, shared by the planning tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.geometry.pointcloud import PointCloud


def cylinder_view(radius: float = 0.03, height: float = 0.16, spacing: float = 0.003) -> PointCloud:
    """The half of an upright cylinder's side facing +x (a camera's view), base on z = 0."""
    n_a = int(math.pi * radius / spacing)
    n_z = int(height / spacing)
    a = np.linspace(-math.pi / 2, math.pi / 2, n_a)
    z = np.linspace(0.0, height, n_z)
    A, Z = np.meshgrid(a, z, indexing="ij")
    n = np.stack([np.cos(A), np.sin(A), np.zeros_like(A)], axis=-1).reshape(-1, 3)
    p = np.concatenate([radius * n[:, :2], Z.reshape(-1, 1)], axis=1)
    return PointCloud(p, normals=n, viewpoint=(1.0, 0.0, height / 2))


def box_view(size=(0.05, 0.09, 0.15), spacing: float = 0.003) -> PointCloud:
    """The +x face and the two +-y faces of an upright box centred on the z axis, base on z = 0."""
    sx, sy, sz = size
    faces = []
    zz = np.arange(0.0, sz + 1e-9, spacing)
    yy = np.arange(-sy / 2, sy / 2 + 1e-9, spacing)
    xx = np.arange(-sx / 2, sx / 2 + 1e-9, spacing)
    Y, Z = np.meshgrid(yy, zz, indexing="ij")
    faces.append((np.stack([np.full(Y.size, sx / 2), Y.ravel(), Z.ravel()], 1), (1.0, 0.0, 0.0)))
    X, Z = np.meshgrid(xx, zz, indexing="ij")
    for s in (1.0, -1.0):
        faces.append((np.stack([X.ravel(), np.full(X.size, s * sy / 2), Z.ravel()], 1), (0, s, 0)))
    p = np.concatenate([f for f, _ in faces])
    n = np.concatenate([np.tile(np.asarray(v, float), (len(f), 1)) for f, v in faces])
    return PointCloud(p, normals=n, viewpoint=(1.0, 0.0, sz / 2))


def side_grasp(height: float, x: float = 0.0) -> np.ndarray:
    """Approach along -x (towards the object from +x), closing along y, y_grasp = up."""
    T = np.eye(4)
    T[:3, 0] = (0.0, 1.0, 0.0)
    T[:3, 2] = (-1.0, 0.0, 0.0)
    T[:3, 1] = np.cross(T[:3, 2], T[:3, 0])
    T[:3, 3] = (x, 0.0, height)
    return T


@pytest.fixture(scope="session")
def cylinder() -> PointCloud:
    return cylinder_view()


@pytest.fixture(scope="session")
def box() -> PointCloud:
    return box_view()
