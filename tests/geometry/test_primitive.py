"""``geometry.synthetic.Primitive``: a cylinder by its radius (issue 19), a box by its extents;
the old (diameter, height) call refused with the radius to write."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from gxprob.errors import ValidationError
from gxprob.geometry.camera import DepthNoise
from gxprob.geometry.synthetic import SHAPE_FORMS, Primitive, primitive_view


def test_a_cylinder_is_built_by_its_radius_and_height():
    can = Primitive.cylinder(0.033, 0.12)
    assert can == Primitive("cylinder", radius=0.033, height=0.12)
    assert (can.radius, can.height, can.size) == (0.033, 0.12, ())
    assert can.to_shape() == {"kind": "cylinder", "radius": 0.033, "height": 0.12}
    assert Primitive.from_shape(can.to_shape()) == can
    vertices, _ = can.mesh()  # (V, 3), (T, 3)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    assert np.allclose(hi - lo, [0.066, 0.066, 0.12], atol=1e-9)  # 2 r across, the height up


def test_a_box_keeps_its_extents_and_its_height_is_the_third():
    box = Primitive.box((0.05, 0.07, 0.12), yaw=0.3)
    assert box == Primitive("box", (0.05, 0.07, 0.12), 0.3)
    assert (box.size, box.height, box.radius) == ((0.05, 0.07, 0.12), 0.12, None)
    assert Primitive.from_shape(box.to_shape(), yaw=0.3) == box
    assert box.to_dict() == {"kind": "box", "size": [0.05, 0.07, 0.12], "yaw": 0.3}


def test_the_old_diameter_call_is_refused_with_the_radius_to_write():
    with pytest.raises(ValidationError, match=re.escape("write radius=0.033, height=0.12")):
        Primitive("cylinder", (0.066, 0.12))
    with pytest.raises(ValidationError, match="never by a size or a diameter"):
        Primitive.from_shape({"kind": "cylinder", "diameter": 0.066, "height": 0.12})


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Primitive.cylinder(0.0, 0.1), "radius must be a positive number"),
        (lambda: Primitive.cylinder(-0.03, 0.1), "radius must be a positive number"),
        (lambda: Primitive.cylinder(math.inf, 0.1), "radius must be a positive number"),
        (lambda: Primitive.cylinder("0.03", 0.1), "radius must be a positive number"),  # type: ignore[arg-type]
        (lambda: Primitive.cylinder(0.03, True), "height must be a positive number"),
        (lambda: Primitive("cylinder"), "radius must be a positive number"),
        (lambda: Primitive.box((0.05, 0.07)), "a box needs 3 sizes"),
        (lambda: Primitive.box((0.05, 0.07, -1.0)), "a box's size must be a positive"),
        (lambda: Primitive("box", (0.05, 0.07, 0.1), radius=0.02), "a box has no radius"),
        (lambda: Primitive("box", (0.05, 0.07, 0.1), height=0.2), "height is its size"),
        (lambda: Primitive("cone", (0.1,)), "'box' or a 'cylinder'"),  # type: ignore[arg-type]
        (lambda: Primitive.from_shape({"kind": "sphere", "radius": 0.03}), re.escape(SHAPE_FORMS)),
        (lambda: Primitive.from_shape(["cylinder", 0.03, 0.1]), "a shape is"),  # type: ignore[arg-type]
        (lambda: Primitive.from_shape({"kind": "box", "size": "5x7x12"}), "size is"),
    ],
)
def test_bad_dimensions_are_validation_errors(make, message):
    with pytest.raises(ValidationError, match=message):
        make()


def test_a_view_of_a_cylinder_spans_its_diameter():
    cloud = primitive_view(Primitive.cylinder(0.04, 0.15), noise=DepthNoise.off(), seed=0)
    width = np.ptp(cloud.points[:, 1])  # the camera looks along -x: y spans the visible width
    assert 0.075 < width <= 0.08 + 1e-9


def test_arrays_are_read_as_their_items():
    box = Primitive.box(np.array([0.05, 0.07, 0.12]))
    assert box.size == (0.05, 0.07, 0.12) and all(type(s) is float for s in box.size)
    with pytest.raises(ValidationError, match=re.escape("write radius=0.033, height=0.12")):
        Primitive("cylinder", np.array([0.066, 0.12]))  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="a box needs 3 sizes"):
        Primitive.box(None)  # type: ignore[arg-type]
