"""The planner's feasibility geometry: symmetric completion of a partial view, the contacts the
closing pads meet, and the antipodal candidate sampler, against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.errors import ShapeError
from gxprob.geometry.se3 import exp_so3
from gxprob.hand import DEFAULT_GRIPPER, hand_boxes
from gxprob.planning.antipodal import antipodal_poses
from gxprob.planning.collision import (
    closing_contacts,
    collision_free,
    symmetric_completion,
)
from tests.planning.conftest import box_view, cylinder_view


def test_half_turn_about_an_axis_by_hand() -> None:
    # the axis through (1, 0, 0) along z: (2, 0, 5) -> (0, 0, 5), (1, 1, 0) -> (1, -1, 0)
    P = np.array([[2.0, 0.0, 5.0], [1.0, 1.0, 0.0]])
    N = np.array([[1.0, 0.0, 0.0], [0.0, math.sqrt(0.5), math.sqrt(0.5)]])
    out, n = symmetric_completion(P, (1.0, 0.0, 0.0), (0.0, 0.0, 2.0), N)
    np.testing.assert_allclose(out[2:], [[0.0, 0.0, 5.0], [1.0, -1.0, 0.0]], atol=1e-12)
    # normals turn with the points and stay outward: n -> 2 (n . m) m - n
    np.testing.assert_allclose(n[2:], [[-1.0, 0.0, 0.0], [0.0, -math.sqrt(0.5), math.sqrt(0.5)]])
    with pytest.raises(ShapeError):
        symmetric_completion(P, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_a_half_cylinder_completes_to_the_whole_one() -> None:
    view = cylinder_view(radius=0.03)
    full, normals = symmetric_completion(view.points, (0.0, 0.0, 0.0), (0, 0, 1), view.normals)
    r = np.linalg.norm(full[:, :2], axis=1)
    np.testing.assert_allclose(r, 0.03, atol=1e-9)
    assert full[:, 0].min() < -0.0299  # the far side is there now
    np.testing.assert_allclose(np.einsum("ij,ij->i", full[:, :2] / r[:, None], normals[:, :2]), 1)


def test_closing_contacts_by_hand() -> None:
    # two walls 4 cm apart across the closing axis, normals outward; the 2 cm wide pads sweep
    # 4 x 3 points of each (|y| < 1 cm, |z| < 1 cm)
    y, z = np.meshgrid(np.linspace(-0.0275, 0.0275, 12), [-0.005, 0.0, 0.005], indexing="ij")
    wall = np.stack([np.zeros(y.size), y.ravel(), z.ravel()], axis=1)
    shift = np.array([0.02, 0.0, 0.0])
    P = np.concatenate([wall + shift, wall - shift])
    N = np.concatenate([np.tile([1.0, 0, 0], (y.size, 1)), np.tile([-1.0, 0, 0], (y.size, 1))])
    count, left, right = closing_contacts(np.eye(4)[None], P, N, DEFAULT_GRIPPER)
    assert count.tolist() == [24]
    np.testing.assert_allclose([left[0], right[0]], [1.0, 1.0])
    # the hand turned 45 degrees about its approach axis meets the walls at 45 degrees
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    _, left, right = closing_contacts(T[None], P, N, DEFAULT_GRIPPER)
    np.testing.assert_allclose([left[0], right[0]], [c, c], atol=1e-12)
    # beyond the pads (5 cm ahead of the hand) nothing is met
    far = np.eye(4)
    far[2, 3] = -0.05
    count, left, right = closing_contacts(far[None], P, N, DEFAULT_GRIPPER)
    assert count.tolist() == [0] and left[0] == right[0] == -1.0


@pytest.mark.parametrize("radius", [0.025, 0.035])
def test_antipodal_poses_on_a_completed_cylinder_close_through_its_axis(radius) -> None:
    view = cylinder_view(radius=radius)
    P, N = symmetric_completion(view.points, (0.0, 0.0, 0.0), (0, 0, 1), view.normals)
    T = antipodal_poses(P, N, 400, np.random.default_rng(0), gripper=DEFAULT_GRIPPER)
    assert 300 <= T.shape[0] <= 400  # nearly every ray meets the far wall (step 2 mm)
    # the closing axis is horizontal and the centre lies on the axis within a step
    np.testing.assert_allclose(T[:, 2, 0], 0.0, atol=0.1)
    assert np.abs(np.linalg.norm(T[:, :2, 3], axis=1)).max() < 0.003
    # frames are rotations, the approach perpendicular to the closing axis
    R = T[:, :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    # the hand closes on antipodal contacts there
    count, left, right = closing_contacts(T, P, N, DEFAULT_GRIPPER)
    assert np.mean((count > 0) & (left > 0.9) & (right > 0.9)) > 0.9


def test_objects_wider_than_the_stroke_give_no_antipodal_pose() -> None:
    view = cylinder_view(radius=0.5 * DEFAULT_GRIPPER.stroke)
    P, N = symmetric_completion(view.points, (0.0, 0.0, 0.0), (0, 0, 1), view.normals)
    assert antipodal_poses(P, N, 200, np.random.default_rng(0), gripper=DEFAULT_GRIPPER).shape == (
        0,
        4,
        4,
    )


def test_box_pairs_close_across_opposite_faces() -> None:
    view = box_view(size=(0.05, 0.06, 0.15))
    T = antipodal_poses(
        view.points, view.normals, 300, np.random.default_rng(1), gripper=DEFAULT_GRIPPER
    )
    # the view shows the +x face and both +-y faces: only the +-y faces (6 cm apart) pair up;
    # seeds on the +x face (5/11 of the points) find no opposite wall in the partial view
    assert 100 < T.shape[0] < 250
    np.testing.assert_allclose(np.abs(T[:, 1, 0]), 1.0, atol=1e-9)
    np.testing.assert_allclose(T[:, 1, 3], 0.0, atol=0.003)


def test_hand_collision_matches_a_box_by_box_test() -> None:
    # the symmetric one-pass test against the three boxes of hand_boxes tested one by one: one
    # point per random pose, placed uniformly over the hand's bounding box in the hand frame
    # (about a third of them inside a box), with margins shrunk and grown
    rng = np.random.default_rng(3)
    n = 4000
    boxes = hand_boxes(DEFAULT_GRIPPER)
    u = rng.uniform(boxes[:, 0].min(0) - 0.01, boxes[:, 1].max(0) + 0.01, (n, 3))
    half = n // 2  # and half of them around the fingers
    s = 0.5 * DEFAULT_GRIPPER.stroke  # the open fingers' inner faces, 1.2 cm thick
    u[:half, 0] = rng.uniform(s - 0.01, s + 0.02, half) * rng.choice([-1.0, 1.0], half)
    u[:half, 1] = rng.uniform(-0.015, 0.015, half)
    u[:half, 2] = rng.uniform(-0.05, 0.015, half)
    T = np.repeat(np.eye(4)[None], n, axis=0)
    T[:, :3, :3] = exp_so3(rng.normal(0.0, 1.0, (n, 3)))
    p = np.array([0.1, -0.2, 0.3])
    T[:, :3, 3] = p - np.einsum("nij,nj->ni", T[:, :3, :3], u)  # the point sits at u in each hand
    for margin, finger in ((0.002, 0.003), (-0.002, 0.002)):
        lo, hi = boxes[:, 0] + margin, boxes[:, 1] - margin
        hi[2, 0] += margin + finger
        lo[1, 0] -= margin + finger
        inside = ((u[:, None] > lo) & (u[:, None] < hi)).all(-1)  # (n, 3 boxes)
        assert inside[:, 0].sum() > 100 and inside[:, 1].sum() > 100 and inside[:, 2].sum() > 100
        got = collision_free(
            T, p[None], None, DEFAULT_GRIPPER, margin=margin, finger_clearance=finger, min_hits=1
        )
        np.testing.assert_array_equal(got, ~inside.any(axis=1))
