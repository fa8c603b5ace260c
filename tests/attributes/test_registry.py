"""The attribute registry (Hjelm et al. 2014, eq. 1): built-ins, validation, and checks run on every entry."""

from __future__ import annotations

import math

import numpy as np
import pytest

import gxprob.attributes.shape  # noqa: F401  (the built-ins, registered before any test runs)
from gxprob.attributes import Attribute, euclidean, get, names, register, registered
from gxprob.attributes import registry as registry_module
from gxprob.errors import ValidationError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.synthetic import Primitive, primitive_view
from gxprob.hand import DEFAULT_GRIPPER

BUILTINS = ["elongation", "roundness", "size"]


@pytest.fixture
def scratch_registry():
    """Let a test register attributes; the registry is restored afterwards."""
    saved = dict(registry_module._REGISTRY)
    yield
    registry_module._REGISTRY.clear()
    registry_module._REGISTRY.update(saved)


@pytest.fixture(scope="module")
def reference_view():
    cloud = primitive_view(
        Primitive.cylinder(0.0325, 0.14), distance=0.7, elevation=math.radians(20.0), seed=3
    ).estimate_normals()
    return cloud, ObjectFrame.from_cloud(cloud)


def constant(value):
    return lambda cloud, frame, gripper: np.asarray(value, dtype=float)


def test_builtins_are_registered_in_order_and_unknown_names_are_listed():
    assert names()[:3] == BUILTINS
    assert [a.name for a in registered(["size", "elongation"])] == ["size", "elongation"]
    assert get("elongation").dim == 2
    with pytest.raises(ValidationError, match=r"unknown attribute 'handle'.*'roundness'"):
        get("handle")


def test_attribute_definitions_are_validated():
    ok = dict(name="t", dim=2, fn=constant([0, 0]), low=(0, 0), high=(1, 1), noise=(0.1, 0.1))
    Attribute(**ok, scale=(1, 1), epsilon=0.0)
    with pytest.raises(ValidationError, match="noise must have 2 entries"):
        Attribute(**{**ok, "noise": (0.1,)}, scale=(1, 1), epsilon=0.1)
    with pytest.raises(ValidationError, match=r"noise, scale.* must be > 0"):
        Attribute(**{**ok, "noise": (0.1, 0.0)}, scale=(1, 1), epsilon=0.1)
    with pytest.raises(ValidationError, match="epsilon"):
        Attribute(**ok, scale=(1, 1), epsilon=-0.1)


def test_register_refuses_duplicates_unless_replacing(scratch_registry):
    attr = Attribute("t", 1, constant([0.5]), (0,), (1,), (0.1,), (0.2,), 0.1)
    assert register(attr) is attr and get("t") is attr
    with pytest.raises(ValidationError, match="already registered"):
        register(attr)
    other = Attribute("t", 1, constant([0.7]), (0,), (1,), (0.1,), (0.2,), 0.1)
    register(other, replace=True)
    assert get("t") is other
    with pytest.raises(ValidationError, match="already registered"):
        register(Attribute("elongation", 1, constant([0.5]), (0,), (1,), (0.1,), (0.2,), 0.1))


def test_calling_an_attribute_clips_to_its_range_and_checks_its_shape(reference_view):
    cloud, frame = reference_view
    high = Attribute("t", 2, constant([-1.0, 3.0]), (0, 0), (1, 2), (0.1, 0.1), (1, 1), 0.1)
    assert high(cloud, frame, DEFAULT_GRIPPER).tolist() == [0.0, 2.0]
    wrong = Attribute("t", 2, constant([0.5]), (0, 0), (1, 1), (0.1, 0.1), (1, 1), 0.1)
    with pytest.raises(ValidationError, match=r"returned shape \(1,\), not \(2,\)"):
        wrong(cloud, frame, DEFAULT_GRIPPER)


def test_euclidean_distance_by_hand_and_broadcasting():
    assert euclidean([0.0, 0.0], [3.0, 4.0]) == pytest.approx(5.0)
    d = euclidean(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([1.0, 1.0]))
    assert d == pytest.approx([math.sqrt(2.0), 0.0])


# -- generic checks over every registered attribute (as Pyro's distribution fixtures) --------------
@pytest.mark.parametrize("name", BUILTINS)
def test_every_attribute_is_documented_and_consistent(name):
    attr = get(name)
    assert len(attr.doc) > 80  # says what it measures, its range and why its figures
    assert np.all(np.array(attr.low) < np.array(attr.high))
    # one view's noise is below the spread of a class: otherwise no class could be learned
    assert np.all(np.array(attr.noise) < np.array(attr.scale))
    # epsilon is a distance in the attribute space: below its diameter
    assert 0.0 < attr.epsilon < float(euclidean(attr.low, attr.high))


@pytest.mark.parametrize("name", BUILTINS)
def test_every_attribute_measures_a_view_in_range_with_a_metric_distance(name, reference_view):
    cloud, frame = reference_view
    attr = get(name)
    value = attr(cloud, frame, DEFAULT_GRIPPER)
    assert value.shape == (attr.dim,) and value.dtype == np.float64
    assert np.all(value >= attr.low) and np.all(value <= attr.high)
    other = np.asarray(attr.high, dtype=float)
    assert attr.distance(value, value) == pytest.approx(0.0)
    assert attr.distance(value, other) == pytest.approx(attr.distance(other, value))
    assert attr.distance(value, other) >= 0.0


def test_a_custom_attribute_registered_first_keeps_the_builtins():
    # a fresh interpreter: the registry is empty until the first registration or lookup
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from gxprob.attributes import registry\n"
        "registry.register(registry.Attribute('custom', 1, lambda c, f, g: np.zeros(1), (0.0,), (1.0,),"
        " (0.1,), (0.1,), 0.1))\n"
        "print(registry.names())\n"
        "print(registry.defaults())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == [
        "['elongation', 'roundness', 'size', 'developability', 'custom']",
        "['elongation', 'roundness', 'size', 'custom']",  # the optional one is no default
    ]


def test_a_negative_scale_is_validated_and_defaults_to_the_scale():
    import numpy as np

    from gxprob.attributes.registry import Attribute
    from gxprob.errors import ValidationError
    from gxprob.models.base import AttributeSpec

    args = ("t", 1, lambda c, f, g: np.zeros(1), (0.0,), (1.0,), (0.1,), (0.2,), 0.1)
    plain = Attribute(*args)
    assert plain.negative_scale == (0.2,)
    assert "negative_scale" not in AttributeSpec.from_attribute(plain).to_dict()  # as before
    wide = Attribute(*args, negative_scale=(0.3,))
    assert AttributeSpec.from_attribute(wide).to_dict()["negative_scale"] == [0.3]
    with pytest.raises(ValidationError, match="negative_scale must have 1 entries"):
        Attribute(*args, negative_scale=(0.3, 0.3))
    with pytest.raises(ValidationError, match="negative_scale and population_std must be > 0"):
        Attribute(*args, negative_scale=(0.0,))


def test_a_length_mismatch_is_a_typed_error():
    import numpy as np

    from gxprob.attributes.registry import Attribute
    from gxprob.errors import ValidationError

    with pytest.raises(ValidationError, match="low must have 2 entries"):
        Attribute(
            "bad", 2, lambda c, f, g: np.zeros(2), (0.0,), (1.0, 1.0), (0.1, 0.1), (0.1, 0.1), 0.1
        )
