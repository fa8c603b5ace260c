"""The simulated depth camera: metric depth, segmentation, noise, back-projection, several views."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.errors import CloudError, DependencyError, PoseError, ValidationError
from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.sim.camera import Camera, opengl_view
from gxprob.sim.scene import Scene

K = Intrinsics.from_fov(320, 240, 45.0)
EXACT = DepthNoise.off()


def test_view_matrix_matches_pybullets_own():
    with Scene(seed=0) as scene:
        cam = Camera(scene, K).look_at((0.3, -0.2, 0.9), (0.0, 0.1, 0.05), up=(0.0, 0.0, 1.0))
        expected = scene.client.p.computeViewMatrix(
            [0.3, -0.2, 0.9], [0.0, 0.1, 0.05], [0.0, 0.0, 1.0]
        )
        np.testing.assert_allclose(opengl_view(cam.pose), expected, atol=1e-6)


def test_depth_of_a_known_plane_and_a_box_top_within_2_mm():
    with Scene(seed=0) as scene:
        box = scene.add_box((0.1, 0.1, 0.12), position=(0.0, 0.0))
        cam = Camera(scene, K, noise=EXACT).look_at(
            (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0)
        )
        frame = cam.render()
        plane = frame.depth[frame.segmentation == scene.body("plane")]
        top = frame.depth[frame.segmentation == box]
        assert plane.size > 10_000 and top.size > 1_000
        np.testing.assert_allclose(
            plane, 1.0, atol=0.002
        )  # camera 1 m above the plane, looking down
        np.testing.assert_allclose(
            top, 1.0 - 0.12, atol=0.002
        )  # only the top face is seen from above
        # the box's pixels cover its 10 x 10 cm top: (0.1 * f / 0.88)^2 pixels, to a pixel row or so
        side = 0.1 * K.fx / 0.88
        assert top.size == pytest.approx(side * side, rel=0.05)
        cloud = frame.cloud(box)
        np.testing.assert_allclose(cloud.points[:, 2], 0.12, atol=0.002)
        np.testing.assert_allclose(cloud.points[:, :2].min(axis=0), -0.05, atol=0.004)
        np.testing.assert_allclose(cloud.points[:, :2].max(axis=0), 0.05, atol=0.004)
        np.testing.assert_array_equal(cloud.viewpoint, (0.0, 0.0, 1.0))


def test_a_cylinder_seen_from_one_view_gives_its_visible_half():
    r, h, D = 0.04, 0.2, 0.8
    with Scene(seed=0) as scene:
        cyl = scene.add_cylinder(r, h, position=(0.0, 0.0))
        eye = np.array([D, 0.0, h / 2])
        cam = Camera(scene, K, noise=EXACT).look_at(eye, (0.0, 0.0, h / 2))
        cloud = cam.capture(cyl)
    p = cloud.points
    radial = np.linalg.norm(p[:, :2], axis=1)
    np.testing.assert_allclose(
        radial, r, atol=0.0025
    )  # on the mantle (the visual mesh is a polygon)
    assert p[:, 2].min() == pytest.approx(0.0, abs=0.01) and p[:, 2].max() == pytest.approx(
        h, abs=0.01
    )
    # from a point at distance D the visible arc spans +- arccos(r / D) (87 deg) about the view
    # direction: every point is on the camera's side, and the silhouette reaches +- r sideways, to
    # a pixel footprint (D / f) or two
    angle = np.arctan2(p[:, 1], p[:, 0])
    assert np.abs(angle).max() <= math.acos(r / D) + 1e-3
    assert p[:, 0].min() > 0.0
    pixel = (D - r) / K.fx
    assert p[:, 1].min() == pytest.approx(-r, abs=2 * pixel) and p[:, 1].max() == pytest.approx(
        r, abs=2 * pixel
    )
    # the image column of each point spans the silhouette width 2 r f / D evenly: half a mantle
    cols = np.unique(np.round(p[:, 1] * K.fx / (D - r)))
    assert len(cols) == pytest.approx(2 * r * K.fx / (D - r), abs=3)
    np.testing.assert_allclose(cloud.viewpoint, eye)


def test_segmentation_gives_one_objects_cloud():
    with Scene(seed=0) as scene:
        a = scene.add_box((0.06, 0.06, 0.12), position=(0.0, -0.1))
        b = scene.add_cylinder(0.03, 0.15, position=(0.0, 0.1), name="can")
        cam = Camera(scene, noise=EXACT)
        for body in (a, b):
            lo, hi = scene.aabb(body)
            pts = cam.capture(body).points
            assert len(pts) > 500
            assert np.all(pts >= lo - 3e-3) and np.all(
                pts <= hi + 3e-3
            )  # polygonal visual cylinder
        assert len(cam.capture("can")) == len(cam.capture(b))
        whole = cam.capture()
        assert len(whole) > len(cam.capture(a)) + len(cam.capture(b))  # plus the plane


def test_kinect_noise_follows_its_model_and_its_seed():
    with Scene(seed=3) as scene:
        cam = Camera(scene, K).look_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))
        clean = cam.render().depth
        noisy = cam.frame(seed=1).depth
        valid = noisy > 0
        residual = noisy[valid] - clean[valid]
        # head-on plane at 1 m: sigma = 1.2 mm + 1.9 mm/m^2 * 0.36 m^2 = 1.88 mm (Nguyen et al.)
        expected = cam.noise.sigma(1.0)
        assert residual.std() == pytest.approx(float(expected), rel=0.05)  # 76 800 pixels
        assert abs(residual.mean()) < 1e-4
        assert 1.0 - valid.mean() == pytest.approx(0.005, abs=0.002)  # the 0.5 % dropout
        np.testing.assert_array_equal(cam.frame(seed=1).depth, noisy)
        assert not np.array_equal(cam.frame(seed=2).depth, noisy)
        np.testing.assert_array_equal(
            cam.frame().depth, cam.frame(seed=3).depth
        )  # the scene's seed


def test_grazing_surfaces_drop_out_with_noise_on():
    with Scene(seed=0) as scene:
        cyl = scene.add_cylinder(0.04, 0.2, position=(0.0, 0.0))
        cam = Camera(scene, K).look_at((0.8, 0.0, 0.1), (0.0, 0.0, 0.1))
        exact = cam.capture(cyl, noise=EXACT)
        noisy = cam.capture(cyl, seed=0)
    angle = lambda c: np.abs(np.arctan2(c.points[:, 1], c.points[:, 0]))  # noqa: E731
    # past 60 deg of incidence pixels start to drop, past 80 deg all of them
    assert len(noisy) < len(exact)
    assert angle(noisy).max() < angle(exact).max() - math.radians(5.0)


def test_several_views_merge_into_a_fuller_cloud_with_outward_normals():
    r, h = 0.04, 0.2
    with Scene(seed=0) as scene:
        cyl = scene.add_cylinder(r, h, position=(0.0, 0.0))
        cam = Camera(scene, K, noise=EXACT)
        before = cam.pose
        eyes = [(0.8, 0.0, 0.3), (-0.8, 0.0, 0.3)]
        merged = cam.capture_views(eyes, (0.0, 0.0, h / 2), cyl)
        single = cam.capture_views(eyes[:1], (0.0, 0.0, h / 2), cyl)
        np.testing.assert_array_equal(cam.pose, before)  # the camera is put back
    assert len(merged) > 1.8 * len(single)
    angle = np.arctan2(merged.points[:, 1], merged.points[:, 0])
    covered = np.histogram(angle, bins=36, range=(-np.pi, np.pi))[0] > 0
    assert covered.mean() > 0.9  # two opposite views see nearly the whole mantle
    side = merged.points[:, 2] < h - 0.01
    radial = merged.points[side].copy()
    radial[:, 2] = 0.0
    outward = np.einsum(
        "ij,ij->i", merged.normals[side], radial / np.linalg.norm(radial, axis=1, keepdims=True)
    )
    assert np.mean(outward > 0.8) > 0.95  # oriented towards each view's camera, so outward
    np.testing.assert_allclose(merged.viewpoint, (0.0, 0.0, 0.3))


def test_camera_bad_input():
    with Scene(seed=0) as scene:
        body = scene.add_box((0.05, 0.05, 0.05), position=(0.0, 0.0))
        cam = Camera(scene, K, noise=EXACT)
        with pytest.raises(PoseError):
            cam.pose = np.full((4, 4), np.nan)
        with pytest.raises(PoseError):
            cam.look_at((0.0, 0.0, 1.0), (0.0, 0.0, 1.0))
        cam.look_at((0.0, 0.0, 1.0), (0.0, 0.0, 2.0), up=(0.0, 1.0, 0.0))  # looking away
        with pytest.raises(CloudError, match="not visible"):
            cam.capture(body)
        with pytest.raises(ValidationError):
            Camera(scene, near=1.0, far=0.5)
        with pytest.raises(ValidationError):
            cam.capture_views(np.zeros(3), (0.0, 0.0, 0.0))


def test_scene_default_camera_sees_the_object():
    with Scene(seed=0, table=True) as scene:
        body = scene.add_box((0.06, 0.06, 0.12))
        cloud = scene.camera.capture(body)
        assert len(cloud) > 1000
        assert cloud.points[:, 2].min() > scene.support_height - 0.01


def test_egl_renderer_matches_tiny_renderer_when_available():
    frames = []
    for egl in (False, True):
        try:
            scene = Scene(seed=0, egl=egl)
        except DependencyError as exc:
            pytest.skip(f"no EGL here: {exc}")
        with scene:
            scene.add_box((0.1, 0.1, 0.12), position=(0.0, 0.0))
            cam = Camera(scene, K, noise=EXACT).look_at(
                (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0)
            )
            frames.append(cam.render())
    a, b = frames
    agree = (a.segmentation == b.segmentation) & (a.depth > 0)
    assert agree.mean() > 0.98
    np.testing.assert_allclose(a.depth[agree], b.depth[agree], atol=0.002)
