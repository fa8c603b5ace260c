"""Fixtures for the knowledge-base tests: real ray-cast Kinect views of primitives (cached)."""

from __future__ import annotations

import math
from functools import cache

import pytest

from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.synthetic import Primitive, primitive_view
from tests.knowledge._support import BACKENDS, new_location


@cache
def _view(kind: str, size: tuple[float, ...], elevation_deg: float, seed: int) -> PointCloud:
    prim = Primitive.box(size) if kind == "box" else Primitive.cylinder(*size)
    return primitive_view(prim, elevation=math.radians(elevation_deg), seed=seed)


@pytest.fixture(scope="session")
def views():
    """``views(kind, size, elevation_deg=20, seed=0)`` -> a cached PointCloud of that primitive;
    ``size`` is a box's extents or a cylinder's (radius, height)."""

    def get(
        kind: str, size: tuple[float, ...], elevation_deg: float = 20.0, seed: int = 0
    ) -> PointCloud:
        return _view(kind, tuple(size), float(elevation_deg), int(seed))

    return get


@pytest.fixture(scope="session")
def can(views):
    return views("cylinder", (0.033, 0.12), 10.0)


@pytest.fixture(scope="session")
def carton(views):
    return views("box", (0.06, 0.15, 0.2), 25.0)


@pytest.fixture(params=BACKENDS)
def location(request, tmp_path):
    """``(backend, location)`` for each backend: a SQLite file, or a fresh PostgreSQL schema
    (skipped without ``GXPROB_TEST_POSTGRES_URL``)."""
    return request.param, new_location(request.param, tmp_path, request)
