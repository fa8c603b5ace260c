"""Built-in shape attributes (Hjelm et al. 2014, III-A, IV-A): elongation, roundness, size, measure()."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gxprob.attributes import get
from gxprob.attributes.shape import measure, roundness
from gxprob.errors import CloudError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.raycast import capture, plane_mesh
from gxprob.geometry.synthetic import Primitive, orbit_pose, primitive_view
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec

UP = np.array([0.0, 0.0, 1.0])
# the paper's salt cylinder and salt cuboid (Fig. 2), and a square cuboid of the cylinder's size
SHAPES = {
    "cylinder": Primitive.cylinder(0.0325, 0.14),
    "salt cuboid": Primitive("box", (0.035, 0.073, 0.135)),
    "square cuboid": Primitive("box", (0.065, 0.065, 0.14)),
}
# viewpoints (azimuth, elevation in deg) that show two faces of the boxes (azimuth 0 or 90 would
# show one face, a different shape: its hidden depth is not there to measure)
VIEWPOINTS = [(20, 0), (45, 15), (110, 30), (20, 45), (135, 0), (70, 30)]


@cache
def kinect_view(shape: str, azimuth: float, elevation: float) -> PointCloud:
    """Ray-cast Kinect view at 0.7 m (sigma 1.4 mm at 0.7 m), normals estimated as observe does."""
    cloud = primitive_view(
        SHAPES[shape],
        distance=0.7,
        elevation=math.radians(elevation),
        azimuth=math.radians(azimuth),
        seed=int(azimuth * 100 + elevation),
    )
    return cloud.estimate_normals()


def box_faces(size, n: int, faces, seed: int = 0):
    """Points and exact outward normals on chosen faces (0-5: -x, +x, -y, +y, -z, +z) of a box."""
    rng = np.random.default_rng(seed)
    half = np.asarray(size, dtype=float) / 2.0
    axis = np.array([f // 2 for f in faces])
    sign = np.array([1.0 if f % 2 else -1.0 for f in faces])
    area = np.array([np.prod(np.delete(2 * half, k)) for k in axis])
    pick = rng.choice(len(faces), size=n, p=area / area.sum())
    pts = rng.uniform(-1.0, 1.0, size=(n, 3)) * half
    pts[np.arange(n), axis[pick]] = sign[pick] * half[axis[pick]]
    normals = np.zeros((n, 3))
    normals[np.arange(n), axis[pick]] = sign[pick]
    return pts, normals


def cylinder_side(radius, height, n, arc=(0.0, 2 * np.pi), seed=0):
    rng = np.random.default_rng(seed)
    phi = rng.uniform(*arc, size=n)
    z = rng.uniform(0.0, height, size=n)
    normals = np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=1)
    return normals * radius + np.stack([np.zeros(n), np.zeros(n), z], axis=1), normals


def random_pose(rng):
    R = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
    return se3.matrix_from_rotation_translation(R, rng.normal(size=3))


# -- elongation and size: hand-computed -----------------------------------------------------------
def test_elongation_of_a_box_is_eq_2_by_hand():
    pts, _ = box_faces((0.1, 0.05, 0.2), 20000, range(6))
    m = measure(PointCloud(pts), names=["elongation"], gripper=DEFAULT_GRIPPER)
    # a = 0.2, b = 0.1, c = 0.05: (b/a, c/a) = (0.5, 0.25); extents exact within 0.5 mm
    assert m["elongation"] == pytest.approx([0.5, 0.25], abs=4e-3)


def test_size_is_main_axis_over_palm_height_by_hand():
    pts, _ = box_faces((0.1, 0.05, 0.14), 20000, range(6))
    cloud = PointCloud(pts)
    # l_o = 0.14 m; the default palm is 0.07 m high: 2.0; a 0.1 m palm: 1.4
    assert measure(cloud, names=["size"], gripper=DEFAULT_GRIPPER)["size"] == pytest.approx(
        [2.0], abs=0.01
    )
    big = GripperSpec(palm_height=0.1)
    assert measure(cloud, gripper=big, names=["size"])["size"] == pytest.approx([1.4], abs=0.007)


# -- roundness: analytic cases --------------------------------------------------------------------
def test_roundness_of_exact_cylinder_arc_flat_face_and_box_corner():
    # half of a cylinder's side with exact normals: every normal line meets the axis -> 1
    pts, n = cylinder_side(0.03, 0.14, 4000, arc=(-np.pi / 2, np.pi / 2))
    assert roundness(PointCloud(pts, n), ObjectFrame.from_cloud(pts), DEFAULT_GRIPPER) == (
        pytest.approx([1.0], abs=1e-9)
    )
    # two perpendicular faces of equal width w (a box corner): the best centre leaves each face's
    # spread along itself, sum d^2 = N w^2 / 12, out of sum |q|^2 = N (5 w^2 / 48) x 2, so
    # roundness = 1 - sqrt(0.4) = 0.3675 (sampling error ~0.01 at 6000 points)
    pts, n = box_faces((0.06, 0.06, 0.15), 6000, faces=[1, 3])
    r = roundness(PointCloud(pts, n), ObjectFrame.from_cloud(pts), DEFAULT_GRIPPER)
    assert r == pytest.approx([1.0 - np.sqrt(0.4)], abs=0.015)
    # a flat face of a thin slab: parallel normal lines have no common centre at all -> 0
    pts, n = box_faces((0.06, 0.01, 0.15), 6000, faces=[3])
    pts[:, 1] += np.random.default_rng(1).normal(scale=0.001, size=len(pts))  # give it depth
    r = roundness(PointCloud(pts, n), ObjectFrame.from_cloud(pts), DEFAULT_GRIPPER)
    assert r[0] < 0.02
    # the same face with a sliver of its top (6 % of the points): a lopsided corner, still low
    pts, n = box_faces((0.06, 0.01, 0.15), 6000, faces=[3, 5])
    r = roundness(PointCloud(pts, n), ObjectFrame.from_cloud(pts), DEFAULT_GRIPPER)
    assert r[0] < 0.15  # measured 0.08


def test_roundness_ignores_the_signs_of_the_normals():
    cloud = kinect_view("cylinder", 45, 15)
    frame = ObjectFrame.from_cloud(cloud)
    flip = np.where(np.random.default_rng(0).random(len(cloud)) < 0.5, -1.0, 1.0)[:, None]
    flipped = PointCloud(cloud.points, cloud.normals * flip)
    a = roundness(cloud, frame, DEFAULT_GRIPPER)
    assert roundness(flipped, frame, DEFAULT_GRIPPER) == pytest.approx(a, abs=1e-9)


def test_roundness_estimates_missing_normals():
    cloud = kinect_view("cylinder", 20, 0)
    bare = PointCloud(cloud.points, viewpoint=cloud.viewpoint)
    frame = ObjectFrame.from_cloud(bare)
    # the same open3d estimate as the fixture's: identical score
    assert roundness(bare, frame, DEFAULT_GRIPPER) == pytest.approx(
        roundness(cloud, frame, DEFAULT_GRIPPER), abs=1e-9
    )
    no_viewpoint = PointCloud(cloud.points)  # normals estimated "outward": signs do not matter
    assert roundness(no_viewpoint, frame, DEFAULT_GRIPPER)[0] > 0.7


def test_roundness_without_lateral_surface_is_a_cloud_error():
    # every normal at 55 deg to every frame axis: nothing is lateral to any axis
    pts, _ = box_faces((0.1, 0.05, 0.2), 2000, range(6))
    normals = np.ones_like(pts) / np.sqrt(3.0)
    with pytest.raises(CloudError, match="side"):
        roundness(PointCloud(pts, normals), ObjectFrame.from_cloud(pts), DEFAULT_GRIPPER)


# -- roundness: the paper's salt cylinder versus cuboids, Kinect views ----------------------------
def test_roundness_tells_the_cylinder_from_cuboids_from_every_viewpoint():
    scores = {
        shape: np.array(
            [
                measure(kinect_view(shape, *v), gripper=DEFAULT_GRIPPER)["roundness"][0]
                for v in VIEWPOINTS
            ]
        )
        for shape in SHAPES
    }
    cuboids = np.concatenate([scores["salt cuboid"], scores["square cuboid"]])
    # measured: cylinder 0.77-0.84, cuboids 0.03-0.41; a margin of 0.25 between them
    assert scores["cylinder"].min() - cuboids.max() > 0.25
    assert scores["cylinder"].min() > 0.7
    assert cuboids.max() < 0.45


def test_registered_noise_figures_bound_the_view_to_view_spread():
    # the module docstring's claim: per-view std over these viewpoints within the registered noise
    # (25 % slack: six views estimate a std to about +-30 %)
    for shape in SHAPES:
        values = [measure(kinect_view(shape, *v), gripper=DEFAULT_GRIPPER) for v in VIEWPOINTS]
        for name in ("elongation", "roundness", "size"):
            spread = np.std([m[name] for m in values], axis=0)
            assert np.all(spread <= 1.25 * np.array(get(name).noise)), (shape, name, spread)


# -- invariances (hypothesis) ---------------------------------------------------------------------
CASES = [("cylinder", 45, 15), ("salt cuboid", 20, 0), ("square cuboid", 110, 30)]


@settings(max_examples=15, deadline=None)
@given(case=st.sampled_from(CASES), seed=st.integers(0, 2**31 - 1))
def test_attributes_are_invariant_under_rigid_motions(case, seed):
    cloud = kinect_view(*case)
    T = random_pose(np.random.default_rng(seed))
    moved = cloud.transformed(T)  # normals rotate with the points
    a = measure(cloud, gripper=DEFAULT_GRIPPER)
    b = measure(
        moved, frame=ObjectFrame.from_cloud(moved, up=T[:3, :3] @ UP), gripper=DEFAULT_GRIPPER
    )
    for name in a:  # equivariant computation: only float rounding differs (measured < 1e-14)
        assert b[name] == pytest.approx(a[name], abs=1e-7), name


def test_attributes_are_invariant_when_normals_are_re_estimated_after_a_motion():
    cloud = kinect_view("cylinder", 45, 15)
    T = random_pose(np.random.default_rng(11))
    moved = PointCloud(cloud.points, viewpoint=cloud.viewpoint).transformed(T).estimate_normals()
    b = measure(
        moved, frame=ObjectFrame.from_cloud(moved, up=T[:3, :3] @ UP), gripper=DEFAULT_GRIPPER
    )
    a = measure(cloud, gripper=DEFAULT_GRIPPER)
    # open3d's neighbourhoods are the same; its PCA normals agree to float precision
    assert b["roundness"] == pytest.approx(a["roundness"], abs=1e-6)


@settings(max_examples=12, deadline=None)
@given(
    case=st.sampled_from(CASES),
    keep=st.sampled_from([0.5, 0.25]),
    seed=st.integers(0, 2**31 - 1),
)
def test_attributes_are_invariant_under_point_density(case, keep, seed):
    cloud = kinect_view(*case)
    idx = np.random.default_rng(seed).choice(len(cloud), int(keep * len(cloud)), replace=False)
    a, b = (
        measure(cloud, gripper=DEFAULT_GRIPPER),
        measure(cloud.select(idx), gripper=DEFAULT_GRIPPER),
    )  # normals kept from the full view
    # stated tolerances; worst cases measured over 60 sub-samples of each view: elongation 0.05
    # (c/a of the salt cuboid seen level, whose narrow side shows at 70 deg incidence with few
    # pixels), roundness 0.03, size 0.014
    assert b["elongation"] == pytest.approx(a["elongation"], abs=0.07)
    assert b["roundness"] == pytest.approx(a["roundness"], abs=0.05)
    assert b["size"] == pytest.approx(a["size"], abs=0.03)


# -- measure() ------------------------------------------------------------------------------------
def test_measure_returns_each_attribute_in_range_and_in_order():
    cloud = kinect_view("salt cuboid", 45, 15)
    m = measure(cloud, gripper=DEFAULT_GRIPPER)
    assert list(m) == ["elongation", "roundness", "size"]
    assert [m[k].shape for k in m] == [(2,), (1,), (1,)]
    for name, value in m.items():
        attr = get(name)
        assert np.all(value >= attr.low) and np.all(value <= attr.high)
    assert list(measure(cloud, names=["size", "elongation"], gripper=DEFAULT_GRIPPER)) == [
        "size",
        "elongation",
    ]
    # a given frame is used as is: a frame of another object changes the answer
    other = ObjectFrame.from_cloud(kinect_view("cylinder", 45, 15))
    assert measure(cloud, frame=other, names=["size"], gripper=DEFAULT_GRIPPER)[
        "size"
    ] != pytest.approx(m["size"])


def test_measure_rejects_bad_arguments():
    cloud = kinect_view("salt cuboid", 45, 15)
    with pytest.raises(ValidationError, match="unknown attribute 'colour'"):
        measure(cloud, names=["colour"], gripper=DEFAULT_GRIPPER)
    with pytest.raises(ValidationError, match="PointCloud"):
        measure(cloud.points, gripper=DEFAULT_GRIPPER)
    with pytest.raises(ValidationError, match="GripperSpec"):
        measure(cloud, gripper=0.07)
    with pytest.raises(ValidationError, match="ObjectFrame"):
        measure(cloud, frame=np.eye(4), gripper=DEFAULT_GRIPPER)


# -- real household objects (YCB scans, ../shared) ------------------------------------------------
@cache
def ycb_view(ycb_dir, name: str, azimuth: float, elevation: float) -> PointCloud:
    o3d = pytest.importorskip("open3d")
    mesh = o3d.io.read_triangle_mesh(str(ycb_dir / name / "textured_simple_reoriented.obj"))
    V, F = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    V = V - [0.0, 0.0, V[:, 2].min()]  # stand it on the table
    pose = orbit_pose(
        (0.0, 0.0, V[:, 2].max() / 2), 0.7, math.radians(elevation), math.radians(azimuth)
    )
    cloud = capture(
        [(V, F), plane_mesh((3.0, 3.0))], Intrinsics.kinect(), pose, DepthNoise(), 0, target=0
    )
    return cloud.estimate_normals()


@pytest.mark.shared
def test_ycb_cans_read_round_and_ycb_boxes_do_not(ycb_dir):
    views = [(20.0, 15.0), (150.0, 40.0), (230.0, 15.0)]
    score = {
        name: [
            measure(ycb_view(ycb_dir, name, *v), names=["roundness"], gripper=DEFAULT_GRIPPER)[
                "roundness"
            ][0]
            for v in views
        ]
        for name in ("YcbMasterChefCan", "YcbTomatoSoupCan", "YcbCrackerBox", "YcbGelatinBox")
    }
    # scanned meshes, never used to choose a threshold: measured cans 0.77-0.86, boxes 0.09-0.43
    cans = score["YcbMasterChefCan"] + score["YcbTomatoSoupCan"]
    boxes = score["YcbCrackerBox"] + score["YcbGelatinBox"]
    assert min(cans) > 0.7 and max(boxes) < 0.5, score
