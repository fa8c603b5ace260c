"""The object frame (Hjelm et al. 2014, IV-B): hand-computed boxes, partial views, outliers, invariances."""

from __future__ import annotations

import json
import math
from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gxprob.constants import tol
from gxprob.errors import (
    CloudError,
    DegenerateGeometryError,
    PoseError,
    ShapeError,
    ValidationError,
)
from gxprob.geometry import se3
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.synthetic import Primitive, primitive_view

UP = np.array([0.0, 0.0, 1.0])


def box_surface(size, n: int, seed: int = 0, faces=range(6)) -> np.ndarray:
    """``n`` points uniform by area on the chosen faces of an axis-aligned box centred at 0.

    Faces 0-5 are -x, +x, -y, +y, -z, +z.
    """
    rng = np.random.default_rng(seed)
    half = np.asarray(size, dtype=float) / 2.0
    faces = list(faces)
    axis = np.array([f // 2 for f in faces])
    sign = np.array([1.0 if f % 2 else -1.0 for f in faces])
    area = np.array([np.prod(np.delete(2 * half, k)) for k in axis])
    pick = rng.choice(len(faces), size=n, p=area / area.sum())
    pts = rng.uniform(-1.0, 1.0, size=(n, 3)) * half
    pts[np.arange(n), axis[pick]] = sign[pick] * half[axis[pick]]
    return pts


def random_pose(rng: np.random.Generator) -> np.ndarray:
    R = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
    return se3.matrix_from_rotation_translation(R, rng.normal(size=3))


@cache
def view(kind: str, azimuth_deg: float, elevation_deg: float) -> PointCloud:
    """A Kinect-like ray-cast view at 0.7 m: salt cuboid or salt cylinder of the paper's size."""
    prim = (
        Primitive("box", (0.035, 0.073, 0.135))
        if kind == "box"
        else Primitive.cylinder(0.0325, 0.14)
    )
    return primitive_view(
        prim,
        distance=0.7,
        elevation=math.radians(elevation_deg),
        azimuth=math.radians(azimuth_deg),
        seed=1,
    )


VIEWS = [
    ("box", 30.0, 20.0),
    ("box", 60.0, 40.0),
    ("cylinder", 0.0, 10.0),
    ("cylinder", 45.0, 35.0),
]


# -- hand-computed frames -------------------------------------------------------------------------
def test_full_box_surface_gives_the_hand_computed_frame():
    # upright box 0.1 (x) x 0.05 (y) x 0.2 (z) standing on z = 0 at (0.3, -0.1)
    centre = np.array([0.3, -0.1, 0.1])
    pts = box_surface((0.1, 0.05, 0.2), 20000) + centre
    f = ObjectFrame.from_cloud(pts)
    # end faces hold 7 % of the area, more than the 0.5 % quantile: extents are exact up to the
    # refinement's angular step (0.05 deg) times the other sides, well under 0.5 mm
    assert f.extents == pytest.approx([0.2, 0.1, 0.05], abs=5e-4)
    assert f.upright
    assert f.axes[:, 0] @ UP == pytest.approx(1.0, abs=1e-5)
    assert abs(f.axes[:, 1] @ [1.0, 0.0, 0.0]) == pytest.approx(1.0, abs=1e-5)
    assert abs(f.axes[:, 2] @ [0.0, 1.0, 0.0]) == pytest.approx(1.0, abs=1e-5)
    assert np.linalg.det(f.axes) == pytest.approx(1.0, abs=1e-12)
    # symmetric sampling: centroid at the centre within sampling error (~0.3 mm here)
    assert f.centroid == pytest.approx(centre, abs=1e-3)
    assert f.lower == pytest.approx(-0.1, abs=1e-3) and f.upper == pytest.approx(0.1, abs=1e-3)
    assert f.upper - f.lower == f.extents[0]
    top, bottom = [0.3, -0.1, 0.2], [0.3, -0.1, 0.0]
    # eq. (4): g is 0 at the bottom, 1 at the top, 1/2 at the centre, clipped outside
    assert f.fraction([bottom, top, centre]) == pytest.approx([0.0, 1.0, 0.5], abs=5e-3)
    assert f.fraction([[0.3, -0.1, 0.5], [0.3, -0.1, -1.0]]).tolist() == [1.0, 0.0]
    # a grasp 5 cm beside the axis at 3/4 height still projects to 3/4
    assert f.fraction([0.35, -0.1, 0.15]) == pytest.approx(0.75, abs=5e-3)
    assert f.position_at(0.25) == pytest.approx([0.3, -0.1, 0.05], abs=1e-3)
    assert f.position_at([0.0, 1.0]) == pytest.approx(np.array([bottom, top]), abs=1e-3)


def test_fraction_inverts_position_at_and_pose_is_the_frame():
    f = ObjectFrame.from_cloud(box_surface((0.1, 0.05, 0.2), 5000))
    y = np.linspace(0.0, 1.0, 11)
    assert f.fraction(f.position_at(y)) == pytest.approx(y, abs=1e-12)
    T = f.pose
    assert T[:3, :3] == pytest.approx(f.axes) and T[:3, 3] == pytest.approx(f.centroid)
    se3.validate_pose(T)


def test_tilted_box_stays_upright_and_a_lying_box_does_not():
    pts = box_surface((0.1, 0.05, 0.2), 8000)
    tilt = se3.matrix_from_rotation_translation(
        se3.rotation_about_axis([1.0, 0.0, 0.0], np.deg2rad(40.0)), [0.0, 0.0, 0.2]
    )
    f = ObjectFrame.from_cloud(se3.apply(tilt, pts))
    assert f.upright  # cos 40 deg = 0.77 > tol.upright_cos
    # the refinement resolves 0.05 deg: cos within sin(40 deg) x 0.05 deg = 5.6e-4
    assert f.axes[:, 0] @ UP == pytest.approx(np.cos(np.deg2rad(40.0)), abs=6e-4)
    lying = se3.matrix_from_rotation_translation(
        se3.rotation_about_axis([1.0, 0.0, 0.0], np.pi / 2), [0.0, 0.0, 0.025]
    )
    g = ObjectFrame.from_cloud(se3.apply(lying, pts))
    assert not g.upright
    assert abs(g.axes[:, 0] @ UP) < 6e-4


def test_non_upright_main_axis_points_to_the_positive_skew_and_moves_with_the_cloud():
    # a lying "hammer": a long thin handle along +x and a heavy head at x < 0; most points sit in the
    # head, so the projections on the main axis have their long tail towards +x (positive skew)
    handle = box_surface((0.25, 0.02, 0.02), 3000, seed=1) + np.array([0.125, 0.0, 0.0])
    head = box_surface((0.04, 0.08, 0.04), 6000, seed=2) + np.array([-0.02, 0.0, 0.0])
    pts = np.concatenate([handle, head])
    f = ObjectFrame.from_cloud(pts)
    assert not f.upright
    assert f.axes[:, 0] @ [1.0, 0.0, 0.0] > 0.999
    rng = np.random.default_rng(3)
    T = random_pose(rng)
    g = ObjectFrame.from_cloud(se3.apply(T, pts), up=T[:3, :3] @ UP)
    assert g.axes[:, 0] == pytest.approx(T[:3, :3] @ f.axes[:, 0], abs=1e-6)


def test_refinement_follows_the_faces_where_pca_tilts():
    # a 14.7 x 5.4 x 19.3 cm box seen at 30 deg azimuth from 40 deg above: the top face and the two
    # side faces pull PCA's axes off the box's
    size = (0.054, 0.147, 0.193)
    cloud = primitive_view(
        Primitive("box", size),
        distance=0.7,
        elevation=math.radians(40.0),
        azimuth=math.radians(30.0),
    )
    pca = ObjectFrame.from_cloud(cloud, refine=False)
    box = ObjectFrame.from_cloud(cloud)
    tilt = np.degrees(np.arccos(np.clip([pca.axes[2, 0], box.axes[2, 0]], -1.0, 1.0)))
    assert tilt[0] > 4.0  # measured 5.7 deg
    assert tilt[1] < 1.5  # measured 0.4 deg
    truth = sorted(size, reverse=True)
    # the refined box recovers the faces within the Kinect noise (measured errors 1-3 mm); PCA's
    # box is 5-11 mm too large on every side
    assert box.extents == pytest.approx(truth, abs=5e-3)
    assert np.all(pca.extents - truth > 4e-3)


# -- robustness -----------------------------------------------------------------------------------
def test_far_and_near_outliers_barely_move_the_frame():
    pts = box_surface((0.1, 0.05, 0.2), 5000, seed=4)
    clean = ObjectFrame.from_cloud(pts)
    rng = np.random.default_rng(5)
    far = rng.normal(size=(5, 3))
    far = far / np.linalg.norm(far, axis=1, keepdims=True) * 1.0  # 1 m away
    near = rng.uniform(-0.15, 0.15, size=(10, 3))  # stragglers around the box
    dirty = ObjectFrame.from_cloud(np.concatenate([pts, far, near]))
    # 15 outliers among 5000: extents within 2 mm, axes within 1 deg, centroid within 2 mm
    assert dirty.extents == pytest.approx(clean.extents, abs=2e-3)
    cosines = np.abs(np.sum(dirty.axes * clean.axes, axis=0))
    assert np.all(cosines > np.cos(np.deg2rad(1.0)))
    assert dirty.centroid == pytest.approx(clean.centroid, abs=2e-3)
    # not vacuous: plain PCA with quantile extents on the same cloud turns its second axis by
    # 13 deg and grows the third extent by 2 cm
    naive = np.concatenate([pts, far, near])
    _, _, vt = np.linalg.svd(naive - naive.mean(0), full_matrices=False)
    x = (naive - naive.mean(0)) @ vt.T
    naive_extents = np.quantile(x, 1 - tol.extent_quantile, 0) - np.quantile(
        x, tol.extent_quantile, 0
    )
    assert naive_extents[2] - clean.extents[2] > 0.01
    assert abs(vt[1] @ clean.axes[:, 1]) < np.cos(np.deg2rad(5.0))


# -- invariances (hypothesis) ---------------------------------------------------------------------
@settings(max_examples=15, deadline=None)
@given(which=st.sampled_from(VIEWS), seed=st.integers(0, 2**31 - 1))
def test_frame_and_fractions_move_with_the_cloud(which, seed):
    cloud = view(*which)
    f = ObjectFrame.from_cloud(cloud)
    rng = np.random.default_rng(seed)
    T = random_pose(rng)
    g = ObjectFrame.from_cloud(cloud.transformed(T), up=T[:3, :3] @ UP)
    expected = f.transformed(T)
    # the pipeline is equivariant; only float rounding differs (measured < 1e-13)
    assert g.extents == pytest.approx(f.extents, abs=1e-7)
    assert g.upright == f.upright
    assert g.axes[:, 0] == pytest.approx(expected.axes[:, 0], abs=1e-6)
    assert g.centroid == pytest.approx(expected.centroid, abs=1e-7)
    probes = f.position_at(np.linspace(0.0, 1.0, 7)) + rng.normal(scale=0.02, size=(7, 3))
    assert g.fraction(se3.apply(T, probes)) == pytest.approx(f.fraction(probes), abs=1e-6)


@settings(max_examples=12, deadline=None)
@given(
    which=st.sampled_from(VIEWS),
    keep=st.sampled_from([0.5, 0.25]),
    seed=st.integers(0, 2**31 - 1),
)
def test_frame_and_fractions_do_not_depend_on_point_density(which, keep, seed):
    cloud = view(*which)
    f = ObjectFrame.from_cloud(cloud)
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(cloud), int(keep * len(cloud)), replace=False)
    g = ObjectFrame.from_cloud(cloud.select(idx))
    # stated tolerances; worst cases measured over 60 sub-samples of each view: 3.2 mm, 0.012,
    # 2.6 deg (the cylinder seen from 35 deg above, whose tilt the perimeter barely constrains)
    assert g.extents == pytest.approx(f.extents, abs=5e-3)
    probes = f.position_at(np.linspace(0.0, 1.0, 7))
    assert g.fraction(probes) == pytest.approx(f.fraction(probes), abs=0.02)
    assert g.axes[:, 0] @ f.axes[:, 0] > np.cos(np.deg2rad(4.0))


# -- serialisation, moves, validation -------------------------------------------------------------
def test_json_round_trip_is_exact():
    f = ObjectFrame.from_cloud(view("cylinder", 45.0, 35.0))
    g = ObjectFrame.from_dict(json.loads(json.dumps(f.to_dict())))
    assert g == f
    assert np.array_equal(g.axes, f.axes) and g.lower == f.lower and g.upright is f.upright
    with pytest.raises(ValidationError, match="missing keys"):
        ObjectFrame.from_dict({k: v for k, v in f.to_dict().items() if k != "lower"})
    with pytest.raises(ValidationError, match="unknown keys"):
        ObjectFrame.from_dict({**f.to_dict(), "colour": "red"})


def test_transformed_frame_matches_the_moved_pose_and_rejects_non_rigid_input():
    f = ObjectFrame.from_cloud(box_surface((0.1, 0.05, 0.2), 3000))
    T = random_pose(np.random.default_rng(6))
    g = f.transformed(T)
    assert g.pose == pytest.approx(T @ f.pose)
    assert g.extents is not f.extents and np.array_equal(g.extents, f.extents)
    with pytest.raises(PoseError):
        f.transformed(np.diag([2.0, 1.0, 1.0, 1.0]))


def test_frame_is_immutable_and_validated():
    f = ObjectFrame.from_cloud(box_surface((0.1, 0.05, 0.2), 3000))
    with pytest.raises(ValueError, match="read-only"):
        f.extents[0] = 1.0
    good = f.to_dict()
    with pytest.raises(ValidationError, match="rotation"):
        ObjectFrame.from_dict({**good, "axes": (2.0 * np.eye(3)).tolist()})
    with pytest.raises(ValidationError, match="a >= b >= c"):
        ObjectFrame.from_dict({**good, "extents": [0.1, 0.2, 0.05]})
    with pytest.raises(ValidationError, match="lower < upper"):
        ObjectFrame.from_dict({**good, "lower": 0.1, "upper": -0.1})
    with pytest.raises(ShapeError):
        ObjectFrame.from_dict({**good, "centroid": [0.0, 0.0]})


def test_fraction_and_position_at_reject_bad_input():
    f = ObjectFrame.from_cloud(box_surface((0.1, 0.05, 0.2), 3000))
    with pytest.raises(ValidationError, match=r"\[0, 1\]"):
        f.position_at(1.2)
    with pytest.raises(ValidationError, match=r"\[0, 1\]"):
        f.position_at([0.5, float("nan")])
    with pytest.raises(ShapeError, match=r"\(M, 3\)"):
        f.fraction(np.zeros((4, 2)))
    with pytest.raises(ValidationError, match="NaN"):
        f.fraction([0.0, np.inf, 0.0])


# -- degenerate clouds ----------------------------------------------------------------------------
def test_too_few_points_is_a_cloud_error():
    pts = box_surface((0.1, 0.05, 0.2), tol.min_frame_points - 1)
    with pytest.raises(CloudError, match="at least 10 points") as info:
        ObjectFrame.from_cloud(pts)
    assert not isinstance(info.value, DegenerateGeometryError)


def test_collinear_and_planar_clouds_are_degenerate():
    t = np.linspace(0.0, 1.0, 200)[:, None]
    line = t * [0.1, 0.2, 0.3] + [1.0, 0.0, 0.0]
    with pytest.raises(DegenerateGeometryError, match=r"collinear.*segmentation"):
        ObjectFrame.from_cloud(line)
    rng = np.random.default_rng(7)
    plane = rng.uniform(-0.1, 0.1, size=(500, 2)) @ np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    with pytest.raises(DegenerateGeometryError, match=r"planar.*depth"):
        ObjectFrame.from_cloud(plane)
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        ObjectFrame.from_cloud(np.ones((50, 3)))


def test_bad_up_and_bad_points_are_rejected():
    pts = box_surface((0.1, 0.05, 0.2), 500)
    with pytest.raises(ValidationError, match="non-zero"):
        ObjectFrame.from_cloud(pts, up=(0.0, 0.0, 0.0))
    with pytest.raises(ShapeError):
        ObjectFrame.from_cloud(pts, up=(0.0, 1.0))
    bad = pts.copy()
    bad[3, 1] = np.nan
    with pytest.raises(CloudError, match="NaN"):
        ObjectFrame.from_cloud(bad)
    with pytest.raises(ShapeError):
        ObjectFrame.from_cloud(pts[:, :2])
