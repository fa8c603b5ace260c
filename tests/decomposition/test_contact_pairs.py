"""Contact pairs: eq. (6)-(7) by hand, neighbour suppression by brute force, real two-Kinect views."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from gxprob.decomposition.contact_pairs import (
    DEFAULT_T_COLLI,
    DEFAULT_T_THETA,
    collinearity,
    contact_pairs,
    local_maxima,
    normal_angle,
    pair_score,
)
from gxprob.errors import ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.supervoxels import supervoxels
from gxprob.geometry.synthetic import Primitive
from gxprob.hand import DEFAULT_GRIPPER

from .conftest import two_kinect_view


def test_eq6_collinearity_by_hand():
    axis = np.array([1.0, 0.0, 0.0])  # l
    assert collinearity(axis, [-1.0, 0.0, 0.0], -0.8) == pytest.approx(-1.0)
    assert collinearity(axis, [0.0, 1.0, 0.0], -0.8) == 0.0  # l . n = 0, not below t_colli
    n30 = [-math.cos(math.radians(30)), math.sin(math.radians(30)), 0.0]  # l . n = -0.866
    assert collinearity(axis, n30, -0.8) == pytest.approx(-math.sqrt(3) / 2)
    assert collinearity(axis, n30, -0.9) == 0.0
    assert collinearity(2 * axis, [-3.0, 0.0, 0.0], -0.8) == pytest.approx(-1.0)  # normalised
    batch = collinearity(np.tile(axis, (2, 1)), [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], -0.5)
    np.testing.assert_allclose(batch, [-1.0, 0.0])


def test_eq7_score_by_hand():
    assert pair_score(math.pi, -1.0, -1.0) == pytest.approx(1.0)  # 0.5 * 1 + 0.5 * (2 / 2)
    # 0.5 * (pi/2)/pi + 0.5 * (0.9 + 0) / 2 = 0.25 + 0.225
    assert pair_score(math.pi / 2, -0.9, 0.0) == pytest.approx(0.475)
    # alpha = 0.2: 0.2 * 0.75 + 0.8 * (0.5 + 0.7) / 2 = 0.15 + 0.48
    assert pair_score(0.75 * math.pi, -0.5, -0.7, alpha=0.2) == pytest.approx(0.63)
    assert normal_angle([0, 0, 1], [0, 0, -1]) == pytest.approx(math.pi)
    assert normal_angle([0, 0, 1], [0, 1, 1]) == pytest.approx(math.pi / 4)


def test_untrained_defaults_are_the_friction_cone_of_mu_one_half():
    half_cone = math.atan(0.5)
    assert pytest.approx(-math.cos(half_cone)) == DEFAULT_T_COLLI
    assert pytest.approx(math.pi - 2 * half_cone) == DEFAULT_T_THETA


def _brute_local_maxima(pairs, score, adjacency_sets):
    def near(a, b):
        return a == b or b in adjacency_sets[a]

    keep = []
    for p, (a, b) in enumerate(pairs):
        beaten = False
        for q, (c, d) in enumerate(pairs):
            if q == p:
                continue
            neighbour = (near(a, c) and near(b, d)) or (near(a, d) and near(b, c))
            if neighbour and (score[q] > score[p] or (score[q] == score[p] and q < p)):
                beaten = True
        keep.append(not beaten)
    return np.array(keep)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_local_maxima_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    k = 14
    edges = [e for e in itertools.combinations(range(k), 2) if rng.random() < 0.25]
    sets = {i: set() for i in range(k)}
    for a, b in edges:
        sets[a].add(b)
        sets[b].add(a)
    indptr = np.zeros(k + 1, dtype=np.int64)
    indptr[1:] = np.cumsum([1 + len(sets[i]) for i in range(k)])
    neighbours = np.concatenate([[i, *sorted(sets[i])] for i in range(k)]).astype(np.int64)
    all_pairs = list(itertools.combinations(range(k), 2))
    pick = rng.choice(len(all_pairs), size=40, replace=False)
    pairs = np.array([all_pairs[i] for i in sorted(pick)])
    score = rng.choice([0.2, 0.5, 0.7, 0.9], size=len(pairs))  # ties on purpose
    got = local_maxima(pairs, score, indptr, neighbours)
    np.testing.assert_array_equal(got, _brute_local_maxima(pairs.tolist(), score, sets))


def test_parallel_plates_give_pairs_across_the_gap():
    g = np.arange(0.0, 0.06, 0.002)
    y, z = np.meshgrid(g, g, indexing="ij")
    face = np.stack([np.zeros(y.size), y.ravel(), z.ravel()], axis=1)
    pts = np.r_[face, face + np.array([0.04, 0.0, 0.0])]
    n = np.r_[np.tile([-1.0, 0.0, 0.0], (len(face), 1)), np.tile([1.0, 0.0, 0.0], (len(face), 1))]
    cp = contact_pairs(supervoxels(PointCloud(pts, normals=n)), max_width=DEFAULT_GRIPPER.stroke)
    assert len(cp) > 0
    np.testing.assert_allclose(cp.width, 0.04, atol=0.004)
    axis = (cp.points[:, 1] - cp.points[:, 0]) / cp.width[:, None]
    assert np.all(np.abs(axis[:, 0]) > math.cos(math.radians(5)))
    assert np.all(cp.score > 0.95)
    assert np.all(np.diff(cp.score) <= 0)  # sorted by decreasing score


def test_two_kinect_box_view_pairs_span_the_thin_side(box_pair_view):
    sv = supervoxels(box_pair_view)
    cp = contact_pairs(sv, max_width=DEFAULT_GRIPPER.stroke)
    assert cp.reason == "" and len(cp) >= 3
    # the box is 0.05 m along x; the 0.1 m faces along y are edge-on to both cameras
    np.testing.assert_allclose(cp.width, 0.05, atol=0.006)
    axis = (cp.points[:, 1] - cp.points[:, 0]) / cp.width[:, None]
    assert np.all(np.abs(axis[:, 0]) > math.cos(math.radians(12)))
    np.testing.assert_array_less(cp.colli, DEFAULT_T_COLLI)  # both contacts collinear
    assert np.all(cp.angle > DEFAULT_T_THETA)
    # no kept pair has a neighbouring kept pair (one of them would beat the other)
    sets = {i: set() for i in range(len(sv))}
    for a, b in sv.adjacency:
        sets[a].add(b)
        sets[b].add(a)
    assert np.all(_brute_local_maxima(cp.index.tolist(), cp.score, sets))
    every = contact_pairs(sv, suppress=False, max_width=DEFAULT_GRIPPER.stroke)
    assert len(every) > len(cp)
    kept = {tuple(p) for p in cp.index.tolist()}
    assert kept <= {tuple(p) for p in every.index.tolist()}


def test_single_view_of_a_box_has_no_antipodal_pair(box_single_view):
    cp = contact_pairs(supervoxels(box_single_view), max_width=DEFAULT_GRIPPER.stroke)
    assert cp.is_empty
    assert "no antipodal pair" in cp.reason and "other side" in cp.reason
    assert cp.points.shape == (0, 2, 3)


def test_an_object_wider_than_the_stroke_has_no_pair():
    cloud = two_kinect_view(Primitive("box", (0.12, 0.05, 0.2)))  # seen along its 0.12 m side
    cp = contact_pairs(supervoxels(cloud), max_width=DEFAULT_GRIPPER.stroke)
    assert cp.is_empty and cp.reason
    narrow = contact_pairs(supervoxels(cloud), max_width=0.01)
    assert narrow.is_empty and "no antipodal pair" in narrow.reason


def test_thresholds_are_validated(box_pair_view):
    sv = supervoxels(box_pair_view)
    with pytest.raises(ValidationError, match="t_colli"):
        contact_pairs(sv, t_colli=0.5, max_width=DEFAULT_GRIPPER.stroke)
    with pytest.raises(ValidationError, match="t_theta"):
        contact_pairs(sv, t_theta=4.0, max_width=DEFAULT_GRIPPER.stroke)
    with pytest.raises(ValidationError, match="Supervoxels"):
        contact_pairs(box_pair_view, max_width=DEFAULT_GRIPPER.stroke)  # type: ignore[arg-type]
    empty = supervoxels(PointCloud(np.zeros((2, 3)), viewpoint=[0, 0, 1]))
    assert "no supervoxels" in contact_pairs(empty, max_width=DEFAULT_GRIPPER.stroke).reason
