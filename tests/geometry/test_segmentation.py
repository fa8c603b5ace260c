"""Segmentation of rendered table-top scenes: plane removal (RANSAC) and clustering (DBSCAN)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from gxprob.errors import CloudError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.raycast import box_mesh, capture, cylinder_mesh, plane_mesh, render_depth
from gxprob.geometry.segmentation import cluster, remove_plane, segment_objects

K = Intrinsics.kinect()
CAMERA = se3.look_at([0.7, 0.0, 0.55], [0.0, 0.0, 0.08])
BOX_AT = np.array([0.0, 0.12, 0.0])
CYL_AT = np.array([0.0, -0.1, 0.0])
SCENE = [
    plane_mesh((1.5, 1.5)),
    box_mesh([0.1, 0.06, 0.2], se3.matrix_from_rotation_translation(np.eye(3), BOX_AT)),
    cylinder_mesh(0.035, 0.19, se3.matrix_from_rotation_translation(np.eye(3), CYL_AT)),
]


@pytest.fixture(scope="module")
def clean() -> PointCloud:
    return capture(SCENE, K, CAMERA)


def test_noiseless_scene_gives_two_pure_clusters_of_the_right_sizes(clean):
    objects, plane = remove_plane(clean, distance=0.005, seed=0)
    np.testing.assert_allclose(plane, [0.0, 0.0, 1.0, 0.0], atol=1e-4)  # z = 0, normal up
    clusters = cluster(objects)
    assert len(clusters) == 2
    sizes = [len(c) for c in clusters]
    assert sizes == sorted(sizes, reverse=True)  # largest first
    # ground truth per point of the capture (same pixel order): mesh id and incidence
    r = render_depth(SCENE, K, CAMERA)
    valid = r.depth > 0
    ids, cos = r.ids[valid], r.cos_incidence()[valid]
    index = {p.tobytes(): i for i, p in enumerate(clean.points)}
    above = clean.points[:, 2] > 0.005
    for c, k in zip(clusters, (1, 2), strict=True):  # the box shows more than the cylinder
        rows = np.array([index[p.tobytes()] for p in c.points])
        assert np.all(ids[rows] == k)  # pure: no point of the table or of the other object
        # at most every point more than 5 mm above the table; at least those seen at less than
        # 80 deg incidence (the box's side seen at 83 deg is a spray of isolated points that
        # DBSCAN calls noise, and that a real sensor would not return at all)
        assert ((ids == k) & above & (cos > np.cos(np.radians(80)))).sum() <= len(c)
        assert len(c) <= ((ids == k) & above).sum()
    np.testing.assert_allclose(clusters[0].points.mean(axis=0)[:2], BOX_AT[:2], atol=0.06)
    np.testing.assert_array_equal(clusters[0].viewpoint, CAMERA[:3, 3])


def test_noisy_scene_segments_into_the_two_objects():
    noisy = capture(SCENE, K, CAMERA, DepthNoise(), seed=0)
    objects = segment_objects(noisy, seed=0)
    assert len(objects) == 2
    truth = [capture(SCENE, K, CAMERA, DepthNoise(), seed=0, target=k) for k in (1, 2)]
    for obj, true, centre in zip(objects, truth, (BOX_AT, CYL_AT), strict=True):
        np.testing.assert_allclose(obj.points.mean(axis=0)[:2], centre[:2], atol=0.06)
        # noise of ~1.5 mm against a 5 mm plane band: objects lose the points of their bottom 5 mm
        # (2.5 % of their height) and a few noisy ones; at most 10 % of the visible points
        assert 0.9 * len(true) <= len(obj) <= len(true)


def test_segmentation_is_repeatable_with_a_seed(clean):
    a, pa = remove_plane(clean, seed=3)
    b, pb = remove_plane(clean, seed=3)
    np.testing.assert_array_equal(pa, pb)
    np.testing.assert_array_equal(a.points, b.points)


def test_plane_normal_points_to_the_camera_side_and_the_floor_is_dropped():
    # a table top seen from above, with points of the floor 0.7 m below it
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.5, 0.5, (4000, 2)), np.full(4000, 0.7)]
    floor = np.c_[rng.uniform(-1, 1, (500, 2)), np.zeros(500)]
    thing = rng.uniform([-0.05, -0.05, 0.72], [0.05, 0.05, 0.8], (300, 3))
    cloud = PointCloud(np.r_[table, floor, thing], viewpoint=[0.0, 0.0, 1.5])
    objects, plane = remove_plane(cloud, voxel=None, seed=0)
    np.testing.assert_allclose(plane, [0.0, 0.0, 1.0, -0.7], atol=1e-9)
    assert len(objects) == 300
    kept, _ = remove_plane(cloud, voxel=None, seed=0, drop_below=False)
    assert len(kept) == 800
    from_below = PointCloud(cloud.points, viewpoint=[0.0, 0.0, -1.0])
    _, flipped = remove_plane(from_below, voxel=None, seed=0)
    np.testing.assert_allclose(flipped, [0.0, 0.0, -1.0, 0.7], atol=1e-9)


def test_empty_and_planeless_input_raise():
    empty = PointCloud(np.zeros((0, 3)))
    for fn in (remove_plane, cluster, segment_objects):
        with pytest.raises(CloudError, match="empty"):
            fn(empty)
    cube = PointCloud(np.random.default_rng(1).uniform(0, 1, (2000, 3)))
    # a 1 cm slab of a uniform unit cube holds about 1 % of the points: 20, below min_inliers
    with pytest.raises(CloudError, match="no supporting plane"):
        remove_plane(cube, distance=0.005, voxel=None, seed=0)
    with pytest.raises(CloudError, match="at least 3"):
        remove_plane(PointCloud([[0.0, 0, 0], [1, 0, 0]]), voxel=None)
    with pytest.raises(ValidationError, match="eps"):
        cluster(cube, eps=0.002, voxel=0.003)
    with pytest.raises(ValidationError, match="distance"):
        remove_plane(cube, distance=-1.0)


def test_an_empty_table_gives_an_empty_list_and_a_warning(caplog):
    table = capture([plane_mesh((1.5, 1.5))], K, CAMERA)
    with caplog.at_level(logging.WARNING, logger="gxprob.geometry.segmentation"):
        assert segment_objects(table, seed=0) == []
    assert "nothing left" in caplog.text


def test_no_cluster_gives_an_empty_list_and_a_warning(caplog):
    sparse = PointCloud(np.random.default_rng(2).uniform(0, 1, (50, 3)))
    with caplog.at_level(logging.WARNING, logger="gxprob.geometry.segmentation"):
        assert cluster(sparse, eps=0.01, min_points=5) == []
    assert "no cluster" in caplog.text
