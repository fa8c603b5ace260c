"""Supervoxels (VCCS-like) on idealised surfaces and on ray-cast Kinect-like views."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.errors import CloudError, ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.supervoxels import supervoxels


def _plane(size: float = 0.12, step: float = 0.002, z: float = 0.1) -> PointCloud:
    g = np.arange(0.0, size, step)
    x, y = np.meshgrid(g, g, indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)
    return PointCloud(pts, normals=np.tile([0.0, 0.0, 1.0], (len(pts), 1)))


def test_flat_patch_is_tiled_by_compact_supervoxels_of_the_seed_size():
    cloud = _plane()
    sv = supervoxels(cloud, voxel_size=0.004, seed_size=0.02)
    assert sv.reason == ""
    assert np.all(sv.labels >= 0)  # a connected surface: every point is reached
    # 0.12 m square / 0.02 m seeds = 36 cells; allow half to double for the seed grid's phase
    assert 18 <= len(sv) <= 72
    np.testing.assert_allclose(sv.normals, np.tile([0.0, 0.0, 1.0], (len(sv), 1)), atol=1e-9)
    spread = np.linalg.norm(cloud.points - sv.centroids[sv.labels], axis=1)
    assert spread.max() < 1.5 * sv.seed_size  # compact: no supervoxel strays far from its centre
    assert sv.sizes.sum() == len(cloud)
    np.testing.assert_array_equal(np.bincount(sv.labels, minlength=len(sv)), sv.sizes)


def test_centroids_are_the_means_of_their_points(box_single_view):
    sv = supervoxels(box_single_view)
    own = sv.labels >= 0
    for axis in range(3):
        mean = np.bincount(sv.labels[own], box_single_view.points[own, axis]) / sv.sizes
        np.testing.assert_allclose(sv.centroids[:, axis], mean, atol=1e-12)


def test_supervoxels_of_a_real_view_do_not_straddle_box_edges(box_single_view):
    sv = supervoxels(box_single_view)
    assert np.mean(sv.labels >= 0) > 0.99
    yaw = 0.5  # the faces the camera (on +x) sees: +x and -y turned by the yaw, and the top
    faces = np.array([[math.cos(yaw), math.sin(yaw), 0.0], [math.sin(yaw), -math.cos(yaw), 0.0],
                      [0.0, 0.0, 1.0]])  # fmt: skip
    best = np.max(sv.normals @ faces.T, axis=1)
    # mean normals lie on a face: 90 % within 15 deg (the rest sit on an edge, averaged)
    assert np.mean(best > math.cos(math.radians(15.0))) >= 0.9
    own = sv.voxel_labels >= 0
    cos = np.einsum("ij,ij->i", sv.voxel_normals[own], sv.normals[sv.voxel_labels[own]])
    assert np.mean(cos > math.cos(math.radians(30.0))) > 0.95


def test_adjacency_links_only_touching_supervoxels(box_single_view):
    top = box_single_view.select(box_single_view.points[:, 2] > 0.14)  # small enough to brute-force
    sv = supervoxels(top)
    a = sv.adjacency
    assert len(a) > len(sv)  # a surface: each supervoxel has several neighbours
    assert np.all(a[:, 0] < a[:, 1])
    assert len(np.unique(a, axis=0)) == len(a)
    # brute force: some voxel of i within sqrt(3) voxel of some voxel of j
    pts, lab = sv.voxel_points, sv.voxel_labels
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) <= math.sqrt(3) * sv.voxel_size * (
        1 + 1e-9
    )
    i, j = np.nonzero(d)
    ok = (lab[i] >= 0) & (lab[j] >= 0) & (lab[i] < lab[j])
    brute = np.unique(np.stack([lab[i][ok], lab[j][ok]], axis=1), axis=0)
    np.testing.assert_array_equal(a, brute)
    indptr, nb = sv.adjacency_lists()
    assert np.all(nb[indptr[:-1]] == np.arange(len(sv)))  # each row lists itself first


def test_partition_does_not_depend_on_point_order(box_single_view):
    rng = np.random.default_rng(0)
    perm = rng.permutation(len(box_single_view))
    a = supervoxels(box_single_view)
    b = supervoxels(box_single_view.select(perm))
    assert len(a) == len(b)
    # same partition up to renaming: labels map one to one
    la, lb = a.labels[perm], b.labels
    pairs = np.unique(np.stack([la, lb], axis=1), axis=0)
    assert len(pairs) == len(np.unique(la)) == len(np.unique(lb))


def test_opposite_faces_of_a_thin_plate_never_share_a_supervoxel():
    top = _plane(z=0.006).points
    bottom = _plane(z=0.0).points
    n = np.r_[np.tile([0.0, 0.0, 1.0], (len(top), 1)), np.tile([0.0, 0.0, -1.0], (len(bottom), 1))]
    cloud = PointCloud(np.r_[top, bottom], normals=n)  # 6 mm apart: voxels touch across
    sv = supervoxels(cloud, voxel_size=0.004, seed_size=0.02)
    own = sv.labels >= 0
    agree = np.einsum("ij,ij->i", n[own], sv.normals[sv.labels[own]])
    assert np.all(agree > 0.9)


def test_a_cloud_too_sparse_for_supervoxels_is_an_empty_result_with_its_reason():
    tiny = PointCloud(np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]]), viewpoint=[0, 0, 1])
    sv = supervoxels(tiny)
    assert sv.is_empty and "too sparse" in sv.reason
    assert sv.labels.tolist() == [-1, -1]
    rng = np.random.default_rng(1)
    scattered = PointCloud(rng.uniform(-1.0, 1.0, (20, 3)), viewpoint=[0.0, 0.0, 3.0])
    sv = supervoxels(scattered)  # 20 isolated points 1 m apart: no seed has neighbours
    assert sv.is_empty and "no supervoxel seed" in sv.reason and "sparse" in sv.reason
    assert len(sv.centroids) == 0 and sv.adjacency.shape == (0, 2)


def test_bad_input_raises_typed_errors():
    cloud = _plane()
    with pytest.raises(ValidationError, match="PointCloud"):
        supervoxels(cloud.points)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="voxel_size"):
        supervoxels(cloud, voxel_size=0.0)
    with pytest.raises(ValidationError, match="twice"):
        supervoxels(cloud, voxel_size=0.01, seed_size=0.015)
    with pytest.raises(ValidationError, match="refine_iterations"):
        supervoxels(cloud, refine_iterations=-1)
    with pytest.raises(CloudError, match="viewpoint"):
        supervoxels(PointCloud(cloud.points))  # no normals and nothing to orient them by
