"""The geometric front half end to end, and the equations of the trained stages chained after it."""

from __future__ import annotations

import math

import numpy as np

from gxprob import decomposition as dec
from gxprob.geometry.pointcloud import PointCloud
from gxprob.hand import DEFAULT_GRIPPER


def test_candidates_of_a_two_kinect_cylinder_view(cylinder_pair_view):
    cand = dec.candidate_ellipses(
        cylinder_pair_view, max_width=DEFAULT_GRIPPER.stroke, reach=DEFAULT_GRIPPER.finger_length
    )
    assert cand.reason == ""
    assert len(cand.supervoxels) > 50 and len(cand.pairs) > 0
    assert len(cand.ellipses) == len(cand.pairs)
    np.testing.assert_array_equal(cand.ellipses.pair, np.arange(len(cand.pairs)))


def test_empty_decompositions_carry_their_reason(box_single_view):
    cand = dec.candidate_ellipses(
        box_single_view, max_width=DEFAULT_GRIPPER.stroke, reach=DEFAULT_GRIPPER.finger_length
    )
    assert cand.ellipses.is_empty and "no antipodal pair" in cand.reason
    sparse = PointCloud(np.random.default_rng(0).uniform(-1, 1, (15, 3)), viewpoint=[0, 0, 3])
    cand = dec.candidate_ellipses(
        sparse, max_width=DEFAULT_GRIPPER.stroke, reach=DEFAULT_GRIPPER.finger_length
    )
    assert cand.ellipses.is_empty and "too sparse" in cand.reason


def test_regions_and_pose_from_candidate_ellipses(cylinder_pair_view):
    """Chains eq. (10)-(21) on real ellipses; two stand-in clusters take the trained ones' place."""
    el = dec.candidate_ellipses(
        cylinder_pair_view, max_width=DEFAULT_GRIPPER.stroke, reach=DEFAULT_GRIPPER.finger_length
    ).ellipses
    p_dir = np.tile([0.9, 0.9, 0.8, 0.8, 0.7, 0.3], (len(el), 1))  # per-ellipse eq. (4) values
    features = dec.ellipse_features(el, p_dir)
    means = np.array([
        [0.03, 0.03, 0.0, 0.9, 0.9, 0.8, 0.8, 0.7, 0.3],  # a robust round section
        [0.06, 0.08, 1.2, 0.2, 0.2, 0.1, 0.1, 0.1, 0.0],  # a deep, fragile one
    ])  # fmt: skip
    scale = np.array([0.01, 0.01, 0.5, 1, 1, 1, 1, 1, 1])
    cluster, confidence = dec.assign_clusters(features, means, scale)
    assert np.all(cluster == 0)
    keep = dec.remove_overlaps(
        dec.overlap_matrix(el, half_thickness=DEFAULT_GRIPPER.finger_width / 2.0), confidence
    )
    kept = el.select(keep)
    assert 0 < len(kept) <= len(el)
    assert (
        dec.overlap_matrix(kept, half_thickness=DEFAULT_GRIPPER.finger_width / 2.0).nnz == 0
    )  # what remains does not overlap
    region = dec.merge_regions(kept.centre, cluster[keep], link_distance=0.05)
    p_region = dec.cluster_grasp_probability(means)[cluster[keep]]
    np.testing.assert_allclose(p_region, (0.9 + 0.9 + 0.8 + 0.8 + 0.7 + 0.3) / 6)
    mids = dec.middle_ellipses(kept.centre, region)
    best = int(mids[np.argmax([p_region[region == r].max() for r in range(len(mids))])])
    grasp = dec.grasp_from_ellipse(kept, best, score=float(p_region[best]), gripper=DEFAULT_GRIPPER)
    assert np.linalg.norm(grasp.position[:2]) < 0.01  # on the cylinder's axis
    assert 0.0 < grasp.position[2] < 0.2
    assert abs(grasp.approach[2]) < math.sin(math.radians(25))  # a side grasp: horizontal section
