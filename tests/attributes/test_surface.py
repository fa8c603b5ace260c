"""The optional developability attribute (gxprob.attributes.surface): the normals' spread against a
loop, flat / singly / doubly curved surfaces, its per-view noise, and its being optional."""

from __future__ import annotations

import math

import numpy as np
import pytest

import gxprob as gx
from gxprob.attributes import defaults, get, names
from gxprob.attributes.shape import measure
from gxprob.attributes.surface import (
    NEIGHBOURHOOD_RADIUS,
    NEIGHBOURS,
    SPREAD,
    developability,
    normal_spread,
)
from gxprob.errors import CloudError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.synthetic import Primitive, primitive_view
from gxprob.hand import DEFAULT_GRIPPER

VIEWPOINTS = [(20, 0), (45, 15), (110, 30), (20, 45), (135, 0), (70, 30)]  # (azimuth, elevation)
SHAPES = {
    "cylinder": Primitive.cylinder(0.0325, 0.14),
    "salt cuboid": Primitive("box", (0.035, 0.073, 0.135)),
    "square cuboid": Primitive("box", (0.065, 0.065, 0.14)),
}


def _view(shape: str, azimuth: float, elevation: float) -> PointCloud:
    return primitive_view(
        SHAPES[shape],
        distance=0.7,
        elevation=math.radians(elevation),
        azimuth=math.radians(azimuth),
        seed=int(azimuth + 7 * elevation),
    )


def _sphere_cap(radius: float, seed: int = 0) -> PointCloud:
    """The half of a sphere that faces a camera on +x, 1 mm of depth noise along x."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(6000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u = u[u[:, 0] > 0.1]
    p = radius * u + np.array([0.0, 0.0, radius])
    p[:, 0] += rng.normal(0.0, 0.001, len(p))
    return PointCloud(p, viewpoint=np.array([0.7, 0.0, radius]))


def _measure(cloud: PointCloud) -> float:
    return float(developability(cloud, ObjectFrame.from_cloud(cloud), DEFAULT_GRIPPER)[0])


# -- the maths ------------------------------------------------------------------------------------
def test_normal_spread_equals_a_loop_over_neighbourhoods():
    rng = np.random.default_rng(1)
    points = rng.uniform(-0.03, 0.03, (300, 3))
    normals = rng.normal(size=(300, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    got = normal_spread(points, normals)
    for i in rng.choice(300, 12, replace=False):
        d = np.linalg.norm(points - points[i], axis=1)
        near = np.argsort(d)[:NEIGHBOURS]
        near = near[d[near] <= NEIGHBOURHOOD_RADIUS]
        n = normals[near] * np.sign(normals[near] @ normals[i])[:, None]
        cov = np.cov(n.T, bias=True)
        assert got[i] == pytest.approx(np.linalg.eigvalsh(cov)[1], abs=1e-12)


def test_normal_spread_of_a_plane_a_cylinder_and_a_sphere_by_hand():
    """A plane's normals do not spread; a cylinder's turn about its axis only (the second
    eigenvalue is the variance of cos t along the mean normal, O(t^4): below 1e-4 for the
    neighbourhoods of a 3 cm radius, where t < 0.6 rad); a sphere's turn both ways: for a cap of half-angle a about the normal, each tangent
    direction carries E[sin^2 t cos^2 p] = (1 - cos a)(2 + cos a) / 6 (uniform on the cap)."""
    g = np.linspace(-0.01, 0.01, 21)
    X, Y = np.meshgrid(g, g)
    plane = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    up = np.tile([0.0, 0.0, 1.0], (len(plane), 1))
    assert np.all(normal_spread(plane, up) < 1e-20)
    r, t = 0.03, np.linspace(-0.6, 0.6, 41)
    T, Z = np.meshgrid(t, np.linspace(-0.02, 0.02, 41))
    n = np.stack([np.cos(T.ravel()), np.sin(T.ravel()), np.zeros(T.size)], axis=1)
    side = normal_spread(r * n + np.c_[np.zeros((T.size, 2)), Z.ravel()], n)
    assert np.all(side < 1e-4) and np.all(side < SPREAD / 50)
    # one neighbourhood: the centre and a dense ring cap of the unit sphere (radius << 25 mm)
    a = 0.3
    rng = np.random.default_rng(2)
    cos_t = rng.uniform(math.cos(a), 1.0, NEIGHBOURS - 1)
    phi = rng.uniform(0.0, 2 * math.pi, NEIGHBOURS - 1)
    sin_t = np.sqrt(1 - cos_t**2)
    cap = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=1)
    normals = np.vstack([[0.0, 0.0, 1.0], cap])
    points = 0.01 * normals  # a 1 cm sphere: all within the neighbourhood
    spread = normal_spread(points, normals)[0]
    want = (1 - math.cos(a)) * (2 + math.cos(a)) / 6
    assert spread == pytest.approx(want, rel=0.35)  # 63 random normals: a 35 % sampling margin
    assert spread > SPREAD  # not developable


# -- on views -------------------------------------------------------------------------------------
def test_boxes_and_cylinders_are_developable_and_a_ball_is_not():
    for shape in SHAPES:
        values = [_measure(_view(shape, *v)) for v in VIEWPOINTS]
        assert min(values) > 0.7, (shape, values)  # measured: 0.75-1.0
    balls = [_measure(_sphere_cap(r, seed=s)) for s, r in enumerate((0.033, 0.04, 0.05))]
    assert max(balls) < 0.4, balls  # measured: 0.0-0.1


def test_the_per_view_noise_is_within_its_figure():
    """The registered noise (0.07) against the spread over the six viewpoints of each shape."""
    noise = get("developability").noise[0]
    for shape in SHAPES:
        spread = float(np.std([_measure(_view(shape, *v)) for v in VIEWPOINTS]))
        assert spread <= 1.25 * noise, (shape, spread)


def test_too_few_points_is_a_cloud_error():
    cloud = PointCloud(np.random.default_rng(0).uniform(0, 0.004, (50, 3)))
    with pytest.raises(CloudError, match="closer or larger view"):
        _measure(cloud)


# -- optional -------------------------------------------------------------------------------------
def test_it_is_registered_but_not_a_default():
    assert "developability" in names() and "developability" not in defaults()
    assert defaults() == ["elongation", "roundness", "size"]
    cloud = _view("cylinder", 45, 15)
    assert "developability" not in measure(cloud, gripper=DEFAULT_GRIPPER)
    with gx.KnowledgeBase.open(":memory:", prototypes="empty") as kb:
        assert "developability" not in kb.observe(cloud, name="can").attributes
    wanted = ["elongation", "roundness", "size", "developability"]
    with gx.KnowledgeBase.open(":memory:", prototypes="empty", attributes=wanted) as kb:
        record = kb.observe(cloud, name="can")
        assert record.attributes["developability"][0] > 0.75
        kb.teach(gx.Demonstration(task="store", object="can", afforded=True))
        assert kb.verify() == []
