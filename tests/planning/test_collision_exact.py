"""The fast hand tests of :mod:`gxprob.planning.collision` (windows along the principal axis, early
decision in rounds, pairs of the closing slab) against a float64 brute force over every (pose,
point) pair, including far from the origin and with a NaN point in the cloud."""

from __future__ import annotations

import numpy as np
import pytest

from gxprob.geometry.se3 import exp_so3
from gxprob.hand import DEFAULT_GRIPPER, hand_boxes
from gxprob.planning import collision
from gxprob.planning.antipodal import antipodal_poses
from gxprob.planning.collision import (
    _hit_counts,
    closing_contacts,
    collision_free,
    symmetric_completion,
)
from tests.planning.conftest import cylinder_view


def scene(seed: int = 0, n: int = 300) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A completed cylinder (points, normals) and poses about it: half antipodal grasps (mostly
    clear of it), half random poses within 8 cm of it (mostly colliding)."""
    view = cylinder_view(radius=0.03)
    P, N = symmetric_completion(view.points, (0.0, 0.0, 0.0), (0, 0, 1), view.normals)
    rng = np.random.default_rng(seed)
    T = antipodal_poses(P, N, n // 2, rng, gripper=DEFAULT_GRIPPER)
    R = np.repeat(np.eye(4)[None], n - T.shape[0], axis=0)
    R[:, :3, :3] = exp_so3(rng.normal(0.0, 1.5, (R.shape[0], 3)))
    R[:, :3, 3] = rng.uniform([-0.08, -0.08, 0.0], [0.08, 0.08, 0.16], (R.shape[0], 3))
    return P, N, np.concatenate([T, R])


def local(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``(M, P, 3)`` hand-frame coordinates in float64."""
    return np.einsum("mji,mpj->mpi", T[:, :3, :3], P[None] - T[:, None, :3, 3])


def hand_counts(T, P, lo, hi, eps):
    """(certain, possible) counts of points in the boxes of ``_hand_hits``, float64, with every
    threshold moved by ``eps`` inwards (certain) or outwards (possible)."""
    u = local(T, P)
    ax, ay, z = np.abs(u[..., 0]), np.abs(u[..., 1]), u[..., 2]

    def inside(e):
        palm = (z > lo[0, 2] + e) & (z < hi[0, 2] - e) & (ax < hi[0, 0] - e) & (ay < hi[0, 1] - e)
        finger = (z > lo[1, 2] + e) & (z < hi[1, 2] - e) & (ay < hi[1, 1] - e)
        finger &= (ax > lo[1, 0] + e) & (ax < hi[1, 0] - e)
        return (palm | finger).sum(axis=1)

    return inside(eps), inside(-eps)


def boxes(margin: float, finger: float, sweep: float) -> tuple[np.ndarray, np.ndarray]:
    """The grown or shrunk boxes ``collision_free`` tests."""
    b = hand_boxes(DEFAULT_GRIPPER)
    b[:, 0, 2] -= sweep
    lo, hi = b[:, 0] + margin, b[:, 1] - margin
    hi[2, 0] += margin + finger
    lo[1, 0] -= margin + finger
    return lo, hi


@pytest.mark.parametrize(
    ("margin", "finger", "sweep", "min_hits"),
    [(0.002, 0.003, 0.0, 1), (-0.002, 0.002, 0.05, 3), (-0.002, 0.002, 0.0, 40)],
)
def test_collision_free_equals_the_brute_force_count(margin, finger, sweep, min_hits) -> None:
    P, _, T = scene()
    lo, hi = boxes(margin, finger, sweep)
    # float32 coordinates err by ~1e-8 m here: pairs within 1e-6 m of a face may go either way
    certain, possible = hand_counts(T, P, lo, hi, 1e-6)
    free, hit = possible < min_hits, certain >= min_hits
    decided = free | hit
    assert decided.mean() > 0.98 and free.sum() > 20 and hit.sum() > 20  # both kinds tested
    got = collision_free(
        T,
        P,
        None,
        DEFAULT_GRIPPER,
        margin=margin,
        finger_clearance=finger,
        min_hits=min_hits,
        sweep=sweep,
    )
    np.testing.assert_array_equal(got[decided], free[decided])
    # the counts are exact below min_hits and at least min_hits above
    counts = _hit_counts(T, P, lo, hi, min_hits)
    np.testing.assert_array_equal(counts[free], certain[free])
    assert np.all(counts[hit] >= min_hits)


def test_far_from_the_origin_and_with_a_nan_point() -> None:
    P, _, T = scene(seed=1)
    shift = np.array([100.0, -50.0, 20.0])  # float32 steps of 8e-6 m there
    Ps, Ts = P + shift, T.copy()
    Ts[:, :3, 3] += shift
    Ps = np.concatenate([Ps, [[np.nan, 0.0, 0.0]]])  # a NaN point is in no box
    lo, hi = boxes(-0.002, 0.002, 0.05)
    certain, possible = hand_counts(Ts, Ps[:-1], lo, hi, 2e-4)
    free, hit = possible < 3, certain >= 3
    decided = free | hit
    assert decided.mean() > 0.95 and free.sum() > 20 and hit.sum() > 20
    got = collision_free(
        Ts, Ps, None, DEFAULT_GRIPPER, margin=-0.002, finger_clearance=0.002, min_hits=3, sweep=0.05
    )
    np.testing.assert_array_equal(got[decided], free[decided])


def test_closing_contacts_equal_the_brute_force_sums() -> None:
    P, N, T = scene(seed=2)
    g = DEFAULT_GRIPPER
    lo = np.array([-0.5 * g.stroke, -0.5 * g.finger_width, -0.5 * g.pad_depth])
    hi = -lo
    u = local(T, P)
    eps = 1e-6  # as above: pairs this close to a face or to a patch edge may go either way

    def inside(e):
        return ((u > lo + e) & (u < hi - e)).all(axis=-1)

    sure, maybe = inside(eps), inside(-eps)
    nx = np.einsum("mi,pi->mp", T[:, :3, 0], N)
    ref_count = sure.sum(axis=1)
    decided = sure.sum(axis=1) == maybe.sum(axis=1)
    ref_cos = []
    for sign in (-1.0, 1.0):  # the left finger, then the right one
        sx = np.where(sure, sign * u[..., 0], -np.inf)
        edge = sx.max(axis=1, keepdims=True)
        contact = sure & (sx >= edge - 0.004)
        near_edge = np.abs(np.where(sure, sx, 0.0) - np.where(np.isfinite(edge), edge, 0.0) + 0.004)
        decided &= ~(sure & (near_edge < eps)).any(axis=1)
        k = contact.sum(axis=1)
        total = np.where(contact, sign * nx, 0.0).sum(axis=1)
        ref_cos.append(np.where(k > 0, total / np.maximum(k, 1), -1.0))
    assert decided.mean() > 0.98 and (ref_count[decided] > 0).sum() > 50
    count, left, right = closing_contacts(T, P, N, g)
    np.testing.assert_array_equal(count[decided], ref_count[decided])
    # normals along the closing axis in float64 and their mean: float64 round-off only
    np.testing.assert_allclose(left[decided], ref_cos[0][decided], rtol=0, atol=1e-12)
    np.testing.assert_allclose(right[decided], ref_cos[1][decided], rtol=0, atol=1e-12)


@pytest.mark.parametrize(("offset", "depth"), [(0.0, 2e-7), (100.0, 1e-4)])
def test_a_point_in_a_corner_of_a_box_is_a_hit_at_any_orientation(
    monkeypatch, offset, depth
) -> None:
    # one point ``depth`` (m) inside a corner of the palm or of a finger, in every corner and for
    # random orientations: the corners are where a box reaches furthest along the cloud's
    # principal axis (a line of far points through the hand sets that axis), the edge of the
    # windows. float32 steps are 3e-8 m at 0.3 m from the origin, 8e-6 m at 100 m. Blocks of
    # one pose: each pose meets the points of its own window only (not of its block's union).
    monkeypatch.setattr(collision, "_BLOCK", 1)
    rng = np.random.default_rng(4)
    axis = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    p0 = np.array([0.3, -0.1, 0.2]) + offset
    P = np.stack([p0, p0 + 5.0 * axis, p0 - 5.0 * axis, p0 + 3.0 * axis])
    lo, hi = boxes(0.002, 0.003, 0.0)
    corners = np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), axis=-1).reshape(-1, 3)
    R = exp_so3(rng.normal(0.0, 2.0, (100, 3)))
    for b in (0, 1):  # the palm, the right finger (the left one mirrors it)
        inner = np.where(corners == 1, hi[b] - depth, lo[b] + depth)  # (8, 3) hand frame
        T = np.repeat(np.eye(4)[None], 800, axis=0)
        T[:, :3, :3] = np.repeat(R, 8, axis=0)
        T[:, :3, 3] = p0 - np.einsum("mij,mj->mi", T[:, :3, :3], np.tile(inner, (100, 1)))
        assert not collision_free(T, P, None, DEFAULT_GRIPPER, min_hits=1).any()
        # and just outside the corner, no hit
        outer = np.where(corners == 1, hi[b] + depth, lo[b] - depth)
        # the palm's front corners touch the fingers (its back ones only), the finger's inner
        # corners face the centre (its outer face only)
        outer = outer[corners[:, 2] == 0] if b == 0 else outer[corners[:, 0] == 1]
        T = np.repeat(np.eye(4)[None], 100 * outer.shape[0], axis=0)
        T[:, :3, :3] = np.repeat(R, outer.shape[0], axis=0)
        T[:, :3, 3] = p0 - np.einsum("mij,mj->mi", T[:, :3, :3], np.tile(outer, (100, 1)))
        assert collision_free(T, P, None, DEFAULT_GRIPPER, min_hits=1).all()
