"""The per-cloud structures the planner keeps between tests of one view (issue 15, session 9):
the antipodal sampler's ``WallIndex`` answers as the k-d tree does, and every hand test answers
the same with a ``HandCloud`` as with the bare array, to the bit, far from the origin too."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from gxprob.hand import DEFAULT_GRIPPER
from gxprob.planning.antipodal import WallIndex, antipodal_poses
from gxprob.planning.collision import (
    closing_contacts,
    closing_normal,
    closing_span,
    collision_free,
)
from gxprob.planning.hand_cloud import HandCloud
from tests.planning.test_collision_exact import scene


@pytest.mark.parametrize("offset", [0.0, 40.0])
@pytest.mark.parametrize("radius", [0.003, 0.02])
def test_wall_index_answers_as_the_tree(offset: float, radius: float) -> None:
    P = scene(seed=1)[0]
    P = P + offset
    rng = np.random.default_rng(0)
    # probes on the surface, near it, inside and far outside the cloud
    probes = np.concatenate(
        [
            P[rng.choice(P.shape[0], 500)] + rng.normal(0.0, 0.004, (500, 3)),
            rng.uniform(P.min(axis=0) - 0.2, P.max(axis=0) + 0.2, (3000, 3)),
        ]
    )
    want = cKDTree(P).query(probes, distance_upper_bound=radius)
    index = WallIndex(P, radius)
    got = index.query(probes)
    assert index.grid is not None and not index.grid.all()  # the grid rules probes out
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert np.isfinite(want[0]).sum() > 100  # the probes test hits, not only misses


def test_wall_index_on_a_huge_cloud_coarsens_and_stays_exact() -> None:
    rng = np.random.default_rng(2)
    P = rng.uniform(-1.0, 1.0, (4000, 3))  # 2 m across: 3 mm cells would not fit
    probes = P[:800] + rng.normal(0.0, 0.003, (800, 3))
    index = WallIndex(P, 0.003)
    assert index.grid is not None and index.grid.shape[0] <= 1 << 22
    want = cKDTree(P).query(probes, distance_upper_bound=0.003)
    got = index.query(probes)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_antipodal_poses_with_an_index_are_the_same() -> None:
    P, N, _ = scene(seed=3)
    kw = {"gripper": DEFAULT_GRIPPER}
    plain = antipodal_poses(P, N, 400, np.random.default_rng(5), **kw)
    index = WallIndex(P, 0.003)
    kept = antipodal_poses(P, N, 400, np.random.default_rng(5), index=index, **kw)
    other = antipodal_poses(
        P, N, 400, np.random.default_rng(5), index=WallIndex(P + 1.0, 0.003), **kw
    )
    assert plain.shape[0] > 50
    np.testing.assert_array_equal(kept, plain)
    np.testing.assert_array_equal(other, plain)  # an index of another cloud is not used


@pytest.mark.parametrize("offset", [0.0, 40.0])
def test_hand_tests_on_a_hand_cloud_are_the_same(offset: float) -> None:
    P, N, T = scene(seed=4)
    P, T = P + offset, T.copy()
    T[:, :3, 3] += offset
    cloud = HandCloud(P)
    for _ in range(2):  # the second pass reads what the first one kept
        np.testing.assert_array_equal(
            collision_free(T, cloud, None, DEFAULT_GRIPPER, min_hits=2, sweep=0.05),
            collision_free(T, P, None, DEFAULT_GRIPPER, min_hits=2, sweep=0.05),
        )
        for a, b in zip(
            closing_contacts(T, cloud, N, DEFAULT_GRIPPER),
            closing_contacts(T, P, N, DEFAULT_GRIPPER),
            strict=True,
        ):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(
            closing_span(T, cloud, DEFAULT_GRIPPER),
            closing_span(T, P, DEFAULT_GRIPPER),
            strict=True,
        ):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(
            closing_normal(T, cloud, N, DEFAULT_GRIPPER), closing_normal(T, P, N, DEFAULT_GRIPPER)
        )
    free = collision_free(T, cloud, None, DEFAULT_GRIPPER)
    assert 0 < free.sum() < free.shape[0]  # both outcomes are tested
