"""Regions: eq. (10)-(11) and (12)-(16) by hand, overlap removal against a sequential greedy pass."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.decomposition.ellipses import Ellipses
from gxprob.decomposition.regions import (
    assign_clusters,
    class_posterior,
    cluster_grasp_probability,
    merge_regions,
    middle_ellipses,
    overlap_matrix,
    remove_overlaps,
)
from gxprob.errors import ShapeError, ValidationError


def _ellipses(centres, a, b, axes=None) -> Ellipses:
    c = np.asarray(centres, dtype=float)
    m = len(c)
    axes = np.tile(np.eye(3), (m, 1, 1)) if axes is None else np.asarray(axes, dtype=float)
    u = axes[:, 0]
    contacts = np.stack([c + np.asarray(a)[:, None] * u, c - np.asarray(a)[:, None] * u], axis=1)
    z = np.zeros(m)
    return Ellipses(np.arange(m), contacts, c, axes, np.asarray(a, float), np.asarray(b, float),
                    np.asarray(a, float), z, z, np.full(m, 10))  # fmt: skip


def test_eq11_by_hand():
    p = class_posterior([[0.0, 0.0]], [[0.0, 0.0], [3.0, 4.0]])  # distances 0 and 5
    np.testing.assert_allclose(p, [[1 / (1 + math.exp(-5)), math.exp(-5) / (1 + math.exp(-5))]])
    # three clusters at distances 1, 2, 2 (scaled: feature 1 divided by 10)
    p = class_posterior([[1.0, 10.0]], [[0.0, 10.0], [1.0, 30.0], [3.0, 10.0]], scale=[1.0, 10.0])
    z = math.exp(-1) + 2 * math.exp(-2)
    np.testing.assert_allclose(p, [[math.exp(-1) / z, math.exp(-2) / z, math.exp(-2) / z]])
    lp = class_posterior([[1.0, 10.0]], [[0.0, 10.0]], log=True)
    np.testing.assert_allclose(lp, [[0.0]])
    with pytest.raises(ShapeError):
        class_posterior([[0.0, 0.0]], [[0.0, 0.0, 0.0]])


def test_eq10_assignment_is_the_closest_cluster_with_its_confidence():
    means = np.array([[0.0, 0.0], [1.0, 0.0]])
    cluster, conf = assign_clusters([[0.1, 0.0], [0.9, 0.0], [2.0, 0.0]], means)
    np.testing.assert_array_equal(cluster, [0, 1, 1])
    # second ellipse: distances 0.9, 0.1 -> p = e^-0.1 / (e^-0.1 + e^-0.9)
    assert conf[1] == pytest.approx(math.exp(-0.1) / (math.exp(-0.1) + math.exp(-0.9)))


def test_overlap_of_discs_by_hand():
    half = 0.01
    # coplanar circles of radius 0.02 (plane normal = z): centres 0.039 apart overlap, 0.041 do not
    ov = overlap_matrix(_ellipses([[0, 0, 0], [0.039, 0, 0], [0.2, 0, 0], [0.241, 0, 0]],
                                  [0.02] * 4, [0.02] * 4), half).toarray()  # fmt: skip
    np.testing.assert_array_equal(ov, [[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
    # stacked along the normal: volumes 2 * half thick meet when 0.019 apart, not when 0.021
    ov = overlap_matrix(_ellipses([[0, 0, 0], [0, 0, 0.019], [1, 0, 0], [1, 0, 0.021]],
                                  [0.02] * 4, [0.02] * 4), half).toarray()  # fmt: skip
    assert ov[0, 1] and not ov[2, 3]
    assert not ov.diagonal().any() and (ov == ov.T).all()


def _greedy(adj: np.ndarray, conf: np.ndarray) -> np.ndarray:
    order = np.lexsort((np.arange(len(conf)), -conf))
    keep = np.zeros(len(conf), dtype=bool)
    for i in order:  # the sequential reference
        if not np.any(adj[i] & keep):
            keep[i] = True
    return keep


def test_eq10_overlap_removal_by_hand_and_against_the_sequential_greedy_pass():
    chain = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], dtype=bool)  # A - B - C
    np.testing.assert_array_equal(remove_overlaps(chain, [0.9, 0.8, 0.7]), [True, False, True])
    np.testing.assert_array_equal(remove_overlaps(chain, [0.7, 0.9, 0.8]), [False, True, False])
    rng = np.random.default_rng(0)
    for _ in range(20):
        m = int(rng.integers(2, 40))
        adj = np.triu(rng.random((m, m)) < 0.15, 1)
        adj = adj | adj.T
        conf = rng.choice([0.1, 0.4, 0.6, 0.9], size=m)  # ties on purpose
        np.testing.assert_array_equal(remove_overlaps(adj, conf), _greedy(adj, conf))
    with pytest.raises(ShapeError):
        remove_overlaps(chain, [0.5, 0.5])


def test_merge_regions_joins_adjacent_ellipses_of_one_cluster_only():
    centres = np.array([[0, 0, 0.00], [0, 0, 0.02], [0, 0, 0.04],  # cluster 0, a chain
                        [0, 0, 0.06],  # cluster 1, adjacent to the chain but another cluster
                        [0, 0, 0.30], [0, 0, 0.31]])  # fmt: skip
    cluster = np.array([0, 0, 0, 1, 0, 0])
    region = merge_regions(centres, cluster, link_distance=0.025)
    np.testing.assert_array_equal(region, [0, 0, 0, 1, 2, 2])
    with pytest.raises(ValidationError):
        merge_regions(centres, cluster, link_distance=0.0)


def test_middle_ellipse_is_the_medoid_of_its_region():
    z = np.array([0.0, 0.02, 0.04, 0.06, 0.08, 0.5, 0.52])
    centres = np.stack([np.zeros(7), np.zeros(7), z], axis=1)
    region = np.array([0, 0, 0, 0, 0, 1, 1])
    perm = np.array([3, 0, 6, 4, 1, 5, 2])  # shuffled rows
    mid = middle_ellipses(centres[perm], region[perm])
    # region 1 is a tie between rows 2 (ellipse 6) and 5 (ellipse 5): the lower row wins
    np.testing.assert_array_equal(perm[mid], [2, 6])


def test_eq12_to_eq16_by_hand():
    p = np.array([[1.0, 1.0, 0.5, 0.5, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.6]])
    np.testing.assert_allclose(cluster_grasp_probability(p), [4.0 / 6.0, 0.1])
    means = np.column_stack([np.full(2, 0.03), np.full(2, 0.04), np.zeros(2), p])  # (C, 9)
    np.testing.assert_allclose(cluster_grasp_probability(means), [4.0 / 6.0, 0.1])
    w = np.array([0.5, 0.5, 0, 0, 0, 0])
    np.testing.assert_allclose(cluster_grasp_probability(p, w), [1.0, 0.0])
    # eq. (13)-(14) with an arbitrary p(m_i, c) = p(m_i | c) p(c)
    p_c = 0.3
    joint = p[0] * w * p_c
    assert joint.sum() / p_c == pytest.approx(cluster_grasp_probability(p[0], w))
    with pytest.raises(ShapeError):
        cluster_grasp_probability(np.ones(5))
