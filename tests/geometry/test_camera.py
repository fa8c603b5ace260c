"""Camera model: pinhole intrinsics, pixel rays, and the Kinect-like depth noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry.camera import DepthNoise, Intrinsics, incidence_from_depth
from gxprob.geometry.pointcloud import PointCloud


# -- intrinsics ------------------------------------------------------------------------------------
def test_kinect_intrinsics_match_the_hand_computed_focal_lengths():
    K = Intrinsics.kinect()
    assert (K.width, K.height) == (640, 480)
    # fx = 320 / tan(58.5 / 2 deg) = 571.4 px, fy = 240 / tan(45.6 / 2 deg) = 570.9 px
    assert K.fx == pytest.approx(571.4, abs=0.1)
    assert K.fy == pytest.approx(570.9, abs=0.1)
    assert (K.cx, K.cy) == (319.5, 239.5)
    np.testing.assert_allclose(K.fov_deg, (58.5, 45.6))
    np.testing.assert_array_equal(K.matrix, [[K.fx, 0, 319.5], [0, K.fy, 239.5], [0, 0, 1]])


def test_from_fov_gives_square_pixels_by_default():
    K = Intrinsics.from_fov(100, 50, 60.0)
    assert K.fx == K.fy == pytest.approx(25.0 / math.tan(math.radians(30.0)))
    assert K.fov_deg[1] == pytest.approx(60.0)


@pytest.mark.parametrize(
    "args",
    [(0, 10, 1, 1, 0, 0), (10.5, 10, 1, 1, 0, 0), (10, 10, 0, 1, 0, 0), (10, 10, 1, -1, 0, 0),
     (10, 10, 1, 1, float("nan"), 0), (True, 10, 1, 1, 0, 0), (10, 10, "a", 1, 0, 0)],
)  # fmt: skip
def test_intrinsics_validation(args):
    with pytest.raises(ValidationError):
        Intrinsics(*args)


def test_from_fov_rejects_impossible_angles():
    with pytest.raises(ValidationError, match="fov_y_deg"):
        Intrinsics.from_fov(64, 48, 180.0)


def test_rays_go_through_pixel_centres_and_are_cached():
    K = Intrinsics(width=5, height=3, fx=2.0, fy=3.0, cx=2.0, cy=1.0)
    rays = K.rays()
    assert rays.shape == (3, 5, 3) and not rays.flags.writeable
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0)
    np.testing.assert_allclose(rays[1, 2], [0.0, 0.0, 1.0])  # the principal point
    d = np.array([(4 - 2.0) / 2.0, (0 - 1.0) / 3.0, 1.0])  # pixel u = 4, v = 0
    np.testing.assert_allclose(rays[0, 4], d / np.linalg.norm(d))
    assert K.rays() is rays
    # rays scaled to depth z are exactly the points from_depth back-projects
    z = np.full(K.shape, 2.0)
    cloud = PointCloud.from_depth(z, K)
    np.testing.assert_allclose(cloud.points, (rays / rays[..., 2:] * 2.0).reshape(-1, 3))


# -- noise model -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("z", "sigma"),
    # Nguyen et al. 2012: 0.0012 + 0.0019 (z - 0.4)^2, computed by hand
    [(0.5, 0.001219), (1.0, 0.001884), (2.0, 0.006064), (3.0, 0.014044)],
)
def test_axial_noise_statistics_follow_nguyen(z, sigma):
    noise = DepthNoise(dropout=0.0)
    assert noise.sigma(z) == pytest.approx(sigma, rel=1e-9)
    depth = np.full((480, 640), z)
    out = noise.apply(depth, seed=0)
    err = out - z
    # 307k samples: the sample std is within 0.2 % of sigma (1 s.e.); 2 % is > 10 s.e.
    assert err.std() == pytest.approx(sigma, rel=0.02)
    assert abs(err.mean()) < 4 * sigma / math.sqrt(err.size)
    assert np.all(out > 0.0)  # no dropout head-on with dropout=0


def test_angular_term_hand_computed():
    # theta = 70 deg: theta / (pi/2 - theta) = 70 / 20 = 3.5, term = 1e-4 / sqrt(1) * 3.5^2
    noise = DepthNoise()
    cos70 = math.cos(math.radians(70.0))
    assert noise.sigma(1.0, cos70) == pytest.approx(0.001884 + 0.001225, rel=1e-9)


def test_grazing_incidence_drops_pixels():
    noise = DepthNoise()  # linear ramp from 60 to 80 degrees, 0.5 % random dropout
    depth = np.full((200, 500), 1.0)
    kept = {}
    for angle in (30.0, 70.0, 85.0):
        cos = np.full(depth.shape, math.cos(math.radians(angle)))
        kept[angle] = (noise.apply(depth, cos, seed=1) > 0.0).mean()
    # 100k pixels, binomial s.e. <= 0.0016; tolerances are > 4 s.e.
    assert kept[30.0] == pytest.approx(0.995, abs=0.002)
    assert kept[70.0] == pytest.approx(0.5 * 0.995, abs=0.01)
    assert kept[85.0] == 0.0


def test_normals_as_incidence_need_intrinsics_and_match_cosines():
    K = Intrinsics.from_fov(64, 48, 50.0)
    depth = np.full(K.shape, 1.0)
    normals = np.broadcast_to([0.0, 0.0, -1.0], (*K.shape, 3))  # a wall facing the camera
    cos = np.abs(K.rays()[..., 2])
    noise = DepthNoise(dropout=0.0)
    np.testing.assert_array_equal(
        noise.apply(depth, normals, seed=3, intrinsics=K), noise.apply(depth, cos, seed=3)
    )
    with pytest.raises(ValidationError, match="intrinsics"):
        noise.apply(depth, normals, seed=3)
    with pytest.raises(ShapeError, match="incidence"):
        noise.apply(depth, np.ones((2, 2)))


def test_range_limits_and_invalid_pixels():
    noise = DepthNoise(dropout=0.0)
    depth = np.array([[0.3, 1.0, 5.0, 0.0, np.nan, np.inf]])
    out = noise.apply(depth, seed=0)
    assert out[0, 1] > 0.0
    np.testing.assert_array_equal(out[0, [0, 2, 3, 4, 5]], 0.0)  # 0 = no reading


def test_quantised_depth_lies_on_the_disparity_lattice():
    noise = DepthNoise.kinect_v1()
    out = noise.apply(np.full((100, 100), 1.0), seed=4)
    out = out[out > 0]
    fb = 580.0 * 0.075
    disparity_units = fb / out * 8.0  # integers in 1/8 pixel
    np.testing.assert_allclose(disparity_units, np.round(disparity_units), atol=1e-6)
    levels = np.unique(np.round(out, 9))
    # step at 1 m: z^2 / (8 f b) = 1 / 348 = 2.87 mm
    assert np.diff(levels).min() == pytest.approx(1.0 / (8 * fb), rel=0.02)


def test_off_is_the_identity_and_seeds_repeat():
    depth = np.random.default_rng(0).uniform(0.1, 6.0, (48, 64))
    depth[0, :3] = [0.0, np.nan, np.inf]
    out = DepthNoise.off().apply(depth, np.zeros_like(depth), seed=0)
    np.testing.assert_array_equal(out, depth)
    assert out is not depth
    noise = DepthNoise()
    np.testing.assert_array_equal(noise.apply(depth, seed=7), noise.apply(depth, seed=7))
    assert not np.array_equal(noise.apply(depth, seed=7), noise.apply(depth, seed=8))


@pytest.mark.parametrize(
    "kwargs",
    [{"sigma_a": -1.0}, {"dropout": 1.0}, {"grazing_start_deg": 80.0, "grazing_full_deg": 70.0},
     {"min_range": 5.0}, {"baseline": 0.0}, {"grazing_full_deg": 95.0}],
)  # fmt: skip
def test_noise_validation(kwargs):
    with pytest.raises(ValidationError):
        DepthNoise(**kwargs)


def test_incidence_from_depth_of_a_tilted_plane():
    K = Intrinsics.from_fov(81, 61, 50.0)
    n = np.array([0.0, math.sin(math.radians(50)), -math.cos(math.radians(50))])  # camera frame
    p0 = np.array([0.0, 0.0, 1.0])
    rays = K.rays()
    t = (n @ p0) / (rays @ n)  # ray parameter of the plane n . (x - p0) = 0
    depth = t * rays[..., 2]
    cos = incidence_from_depth(depth, K)
    expected = np.abs(rays @ n)
    np.testing.assert_allclose(cos, expected, atol=1e-9)  # a plane: exact central differences
    holes = depth.copy()
    holes[30, 40] = 0.0
    assert np.isnan(incidence_from_depth(holes, K)[30, 40])
    with pytest.raises(ShapeError):
        incidence_from_depth(depth[:-1], K)


def test_incidence_reads_grazing_on_silhouettes_and_head_on_inside():
    intr = Intrinsics.from_fov(40, 30, 45.0)
    depth = np.zeros(intr.shape)
    depth[10:20, 10:30] = 0.8  # a fronto-parallel patch on an empty background
    cos = incidence_from_depth(depth, intr)
    assert np.isnan(cos[0, 0])  # no reading: no incidence
    assert cos[10, 15] == 0.0 and cos[15, 10] == 0.0  # its border: grazing, so edges can drop out
    assert cos[15, 20] == pytest.approx(1.0, abs=0.02)  # inside: nearly head-on
