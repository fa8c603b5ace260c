"""The centre of an object's section from one partial view (gxprob.planning.section), against the
geometry of ray-cast views of primitives standing on z = 0 about the z axis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.errors import ValidationError
from gxprob.geometry.camera import DepthNoise
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.synthetic import Primitive, primitive_view
from gxprob.planning.section import axis_point, normal_lines_meet, support_axis


def view(kind: str, size: tuple[float, ...], azimuth: float = 0.0):
    prim = Primitive.box(size) if kind == "box" else Primitive.cylinder(*size)
    cloud = primitive_view(
        prim, azimuth=azimuth, elevation=math.radians(30), noise=DepthNoise.off()
    ).estimate_normals()
    return cloud, ObjectFrame.from_cloud(cloud.points)


def test_a_cylinder_is_round_and_centred_on_its_axis() -> None:
    cloud, frame = view("cylinder", (0.035, 0.19))
    point, round_ = axis_point(cloud.points, cloud.normals, frame, cloud.viewpoint)
    assert round_  # the flank normals meet
    assert np.linalg.norm(point[:2]) < 0.002
    assert np.linalg.norm(frame.centroid[:2]) > 0.01  # the visible half's centroid is not it


@pytest.mark.parametrize("azimuth", [0.0, 0.4, 0.8])
def test_a_box_is_not_round_and_its_silhouette_gives_the_centre(azimuth) -> None:
    # face-on (azimuth 0: the cap gives the depth) and turned (two faces: the silhouette does)
    cloud, frame = view("box", (0.05, 0.06, 0.15), azimuth)
    assert normal_lines_meet(cloud.points, cloud.normals, frame.main_axis, frame.centroid) is None
    point, round_ = axis_point(cloud.points, cloud.normals, frame, cloud.viewpoint)
    assert not round_
    assert np.linalg.norm(point[:2]) < 0.002  # measured 0.1-0.9 mm


def test_without_a_viewpoint_the_centroid_stands_in() -> None:
    cloud, frame = view("box", (0.05, 0.06, 0.15))
    point, round_ = axis_point(cloud.points, cloud.normals, frame, None)
    np.testing.assert_allclose(point, frame.centroid)
    assert not round_


# -- support_axis -------------------------------------------------------------------------------
def _tilted(from_up: float, azimuth: float = 0.5) -> np.ndarray:
    """A unit axis ``from_up`` rad from +z, turned ``azimuth`` about it."""
    s = math.sin(from_up)
    return np.array([s * math.cos(azimuth), s * math.sin(azimuth), math.cos(from_up)])


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_support_axis_snaps_a_nearly_vertical_axis(sign) -> None:
    snap = math.radians(10.0)
    for tilt in (0.0, math.radians(3.0), math.radians(9.9)):
        np.testing.assert_array_equal(support_axis(sign * _tilted(tilt), snap=snap), [0, 0, sign])
    # a non-unit axis is normalised first, and the support's normal may point anywhere
    np.testing.assert_allclose(
        support_axis(sign * 3.0 * _tilted(math.radians(5.0)), up=(0.0, 0.0, 2.0)), [0, 0, sign]
    )
    up = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    axis = sign * (math.cos(0.05) * up + math.sin(0.05) * np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(support_axis(axis, up=up, snap=0.1), sign * up, atol=1e-15)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_support_axis_projects_a_nearly_horizontal_axis(sign) -> None:
    # 5 degrees above the table at azimuth 30 degrees: its projection (cos 30, sin 30, 0)
    a = math.radians(30.0)
    axis = sign * _tilted(math.radians(85.0), a)
    want = sign * np.array([math.cos(a), math.sin(a), 0.0])
    np.testing.assert_allclose(support_axis(axis), want, atol=1e-15)
    np.testing.assert_allclose(support_axis(-axis), -want, atol=1e-15)  # 5 degrees below
    assert abs(np.linalg.norm(support_axis(axis)) - 1.0) < 1e-15


@pytest.mark.parametrize("from_up", [math.radians(11.0), math.radians(45.0), math.radians(79.0)])
def test_support_axis_leaves_other_axes_alone(from_up) -> None:
    # outside the 10 degree snap of both the vertical and the plane: returned as given (unit)
    for sign in (1.0, -1.0):
        axis = sign * _tilted(from_up)
        np.testing.assert_allclose(support_axis(axis), axis, atol=1e-15)
        np.testing.assert_allclose(support_axis(2.5 * axis), axis, atol=1e-15)
    # a wider snap (50 degrees) catches it: up when within 50 degrees of it (the vertical is
    # tried first, so 45 degrees goes up), else flat; snap = 0 snaps nothing but the exact cases
    flat = _tilted(math.pi / 2)  # the projection on the plane: azimuth 0.5, z = 0
    want = [0.0, 0.0, 1.0] if from_up <= math.radians(50.0) else flat
    np.testing.assert_allclose(
        support_axis(_tilted(from_up), snap=math.radians(50.0)), want, atol=1e-15
    )
    np.testing.assert_allclose(support_axis(_tilted(0.01), snap=0.0), _tilted(0.01), atol=1e-15)


def test_support_axis_rejects_a_zero_axis() -> None:
    with pytest.raises(ValidationError):
        support_axis(np.zeros(3))


def test_axis_point_uses_the_axis_it_is_given() -> None:
    cloud, frame = view("box", (0.05, 0.06, 0.15), 0.4)
    default = axis_point(cloud.points, cloud.normals, frame, cloud.viewpoint)[0]
    given = axis_point(cloud.points, cloud.normals, frame, cloud.viewpoint, axis=frame.main_axis)
    np.testing.assert_array_equal(default, given[0])
    up = support_axis(frame.main_axis)
    np.testing.assert_array_equal(up, [0.0, 0.0, 1.0])  # the box stands: its axis snaps up
    snapped = axis_point(cloud.points, cloud.normals, frame, cloud.viewpoint, axis=up)[0]
    assert np.linalg.norm(snapped[:2]) < 0.002  # still on the box's axis
    # an axis tilted 30 degrees towards +y slants the section and moves the centre found
    # (measured 18 mm): the argument is not ignored
    tilted = _tilted(math.radians(30.0), math.pi / 2)
    moved = axis_point(cloud.points, cloud.normals, frame, cloud.viewpoint, axis=tilted)[0]
    assert np.linalg.norm(moved - snapped) > 0.005
