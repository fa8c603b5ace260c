"""Ray-cast depth rendering: hand-computed depths, visible faces only, normals, primitives."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from gxprob.errors import CloudError, ShapeError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.geometry.raycast import (
    box_mesh,
    capture,
    cylinder_mesh,
    plane_mesh,
    render_depth,
)

# odd image sizes put the principal point on the centre pixel: its ray is the optical axis
K = Intrinsics.from_fov(161, 121, 45.0)
FLOAT32 = 2e-6  # open3d casts rays in float32: about 1e-7 relative on metre-scale distances


def translation(x: float, y: float, z: float = 0.0) -> np.ndarray:
    return se3.matrix_from_rotation_translation(np.eye(3), [x, y, z])


def signed_volume(mesh) -> float:
    V, F = mesh
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_box_seen_from_the_front_has_the_hand_computed_depth():
    box = box_mesh([0.2, 0.2, 0.2])  # x in [-0.1, 0.1], bottom on z = 0
    camera = se3.look_at([1.0, 0.0, 0.1], [0.0, 0.0, 0.1])
    r = render_depth([box], K, camera)
    # centre pixel: camera at x = 1, front face at x = 0.1, so depth = 0.9
    assert r.depth[60, 80] == pytest.approx(0.9, abs=FLOAT32)
    hit = r.ids == 0
    # a fronto-parallel face has one z depth over its whole image
    np.testing.assert_allclose(r.depth[hit], 0.9, atol=FLOAT32)
    # the face spans 0.2 m at 0.9 m: 0.2 * f / 0.9 pixels on each side (+-1 pixel at the edges)
    side = 0.2 * K.fx / 0.9
    assert (side - 1) ** 2 <= hit.sum() <= (side + 1) ** 2
    # only the front face is visible, and its normal faces the camera
    np.testing.assert_allclose(r.normals[hit], np.tile([1.0, 0.0, 0.0], (hit.sum(), 1)), atol=1e-6)
    assert np.all(r.ids[~hit] == -1) and np.all(r.depth[~hit] == 0.0)
    assert np.all(r.normals[~hit] == 0.0)
    np.testing.assert_allclose(r.cos_incidence()[60, 80], 1.0, atol=1e-6)


def test_an_oblique_view_shows_only_the_three_facing_sides():
    box = box_mesh([0.2, 0.2, 0.2])
    eye = np.array([0.8, 0.6, 0.7])
    camera = se3.look_at(eye, [0.0, 0.0, 0.1])
    cloud = capture([box], K, camera, with_normals=True)
    n = np.round(cloud.normals, 6)
    faces = {tuple(v) for v in np.unique(n, axis=0)}
    assert faces == {(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)}
    # every point lies on one of those faces: x = 0.1, y = 0.1 or z = 0.2
    p = cloud.points
    on_face = np.abs(np.c_[p[:, 0] - 0.1, p[:, 1] - 0.1, p[:, 2] - 0.2]).min(axis=1)
    assert on_face.max() < 1e-5
    assert np.all(np.einsum("ij,ij->i", cloud.normals, eye - p) > 0.0)  # facing the camera
    np.testing.assert_array_equal(cloud.viewpoint, eye)


def test_occlusion_and_target_selection():
    front = box_mesh([0.05, 0.3, 0.1], translation(0.3, 0.0))  # a low wall in front
    cyl = cylinder_mesh(0.04, 0.3, translation(0.0, 0.0))
    camera = se3.look_at([1.0, 0.0, 0.05], [0.0, 0.0, 0.05])
    r = render_depth([front, cyl], K, camera)
    assert set(np.unique(r.ids)) == {-1, 0, 1}
    seen = capture([front, cyl], K, camera, target=1)
    # only the part of the cylinder above the wall's top (z = 0.1) and facing the camera shows
    p = seen.points
    radial = np.hypot(p[:, 0], p[:, 1])
    # on the 64-gon: between the flat of a facet, r cos(pi / 64), and the vertices, r
    assert np.all((radial > 0.04 * np.cos(np.pi / 64) - 1e-6) & (radial < 0.04 + 1e-6))
    assert np.all(p[:, 0] > 0.0)
    # the wall hides z < 0.1 up to the parallax of its 0.3 m standoff from the camera's 5 cm height
    assert p[:, 2].min() > 0.1


def test_capture_with_noise_is_a_perturbed_subset():
    cyl = cylinder_mesh(0.035, 0.19)
    camera = se3.look_at([0.7, 0.0, 0.4], [0.0, 0.0, 0.1])
    clean = capture([cyl], Intrinsics.kinect(), camera)
    noisy = capture([cyl], Intrinsics.kinect(), camera, DepthNoise(), seed=0)
    assert 0.8 * len(clean) < len(noisy) < len(clean)  # grazing edges and random holes drop
    radial = np.hypot(noisy.points[:, 0], noisy.points[:, 1])
    on_side = (noisy.points[:, 2] < 0.18) & (radial > 0.02)
    # axial sigma at ~0.75 m is ~1.4 mm; the error lies along the ray, so radially at most that
    assert np.abs(radial[on_side] - 0.035).max() < 0.01
    assert np.median(np.abs(radial[on_side] - 0.035)) < 0.002
    again = capture([cyl], Intrinsics.kinect(), camera, DepthNoise(), seed=0)
    np.testing.assert_array_equal(again.points, noisy.points)


def test_primitives_stand_on_the_plane_and_are_wound_outwards():
    box = box_mesh([0.1, 0.2, 0.3])
    assert box[0][:, 2].min() == 0.0 and box[0][:, 2].max() == pytest.approx(0.3)
    assert signed_volume(box) == pytest.approx(0.1 * 0.2 * 0.3, rel=1e-12)
    k = 32
    cyl = cylinder_mesh(0.05, 0.2, resolution=k)
    assert cyl[0][:, 2].min() == 0.0 and cyl[1].shape == (4 * k, 3)
    prism = 0.5 * k * 0.05**2 * np.sin(2 * np.pi / k) * 0.2  # the inscribed k-gon prism
    assert signed_volume(cyl) == pytest.approx(prism, rel=1e-12)
    moved = box_mesh([0.1, 0.2, 0.3], translation(1.0, 2.0, 3.0))
    np.testing.assert_allclose(moved[0], box[0] + [1.0, 2.0, 3.0])
    plane = plane_mesh((2.0, 1.0))
    V, F = plane
    assert np.cross(V[F[0, 1]] - V[F[0, 0]], V[F[0, 2]] - V[F[0, 0]])[2] > 0  # faces +z


def test_open3d_meshes_are_accepted():
    sphere = o3d.geometry.TriangleMesh.create_sphere(radius=0.1, resolution=40)
    camera = se3.look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0])
    r = render_depth([sphere], K, camera)
    # centre ray hits the sphere's top at z = 0.1: depth 0.9 (the mesh vertex there is exact)
    assert r.depth[60, 80] == pytest.approx(0.9, abs=1e-4)
    r_t = render_depth([o3d.t.geometry.TriangleMesh.from_legacy(sphere)], K, camera)
    np.testing.assert_array_equal(r_t.depth, r.depth)


def test_bad_input():
    box = box_mesh([0.1, 0.1, 0.1])
    camera = se3.look_at([1.0, 0.0, 0.05], [0.0, 0.0, 0.05])
    with pytest.raises(ValidationError, match="wrap a single"):
        render_depth(box, K, camera)
    with pytest.raises(ShapeError, match="mesh 0"):
        render_depth([(np.zeros((3, 2)), np.zeros((1, 3), int))], K, camera)
    with pytest.raises(ValidationError, match=r"\[0, 3\)"):
        render_depth([(np.zeros((3, 3)), np.array([[0, 1, 3]]))], K, camera)
    with pytest.raises(ValidationError, match="must be a"):
        render_depth(["mesh"], K, camera)
    with pytest.raises(ValidationError, match="target"):
        capture([box], K, camera, target=1)
    with pytest.raises(CloudError, match="not visible"):
        capture([box], K, se3.look_at([1.0, 0.0, 0.05], [2.0, 0.0, 0.05]))  # looking away
    with pytest.raises(ValidationError, match="extents"):
        box_mesh([0.1, -0.1, 0.1])
    with pytest.raises(ValidationError, match="resolution"):
        cylinder_mesh(0.1, 0.1, resolution=2)
