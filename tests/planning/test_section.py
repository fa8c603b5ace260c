"""The centre of an object's section from one partial view (gxprob.planning.section), against the
geometry of ray-cast views of primitives standing on z = 0 about the z axis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.geometry.camera import DepthNoise
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.synthetic import Primitive, primitive_view
from gxprob.planning.section import axis_point, normal_lines_meet


def view(kind: str, size: tuple[float, ...], azimuth: float = 0.0):
    cloud = primitive_view(
        Primitive(kind, size), azimuth=azimuth, elevation=math.radians(30), noise=DepthNoise.off()
    ).estimate_normals()
    return cloud, ObjectFrame.from_cloud(cloud.points)


def test_a_cylinder_is_round_and_centred_on_its_axis() -> None:
    cloud, frame = view("cylinder", (0.07, 0.19))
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
