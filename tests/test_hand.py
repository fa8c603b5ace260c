"""The one hand: GripperSpec and hand_boxes read by collision, the URDF and the decomposition, and
grasps without a width opened to the stroke of the hand that executes them."""

from __future__ import annotations

import numpy as np
import pytest

from gxprob.errors import ValidationError
from gxprob.grasp import Grasp, GraspSet, as_grasp
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec, hand_boxes

FRANKA = GripperSpec(stroke=0.08, max_force=70.0, name="franka-hand")


def test_a_bare_pose_opens_to_the_given_hands_stroke():
    assert as_grasp(np.eye(4), gripper=FRANKA).width == 0.08
    assert as_grasp(np.eye(4), gripper=DEFAULT_GRIPPER).width == DEFAULT_GRIPPER.stroke
    assert as_grasp(np.eye(4), width=0.05, gripper=FRANKA).width == 0.05  # width wins
    assert as_grasp(np.eye(4), width=0.05).width == 0.05


def test_a_grasp_without_width_means_open_fully_until_a_hand_resolves_it():
    g = Grasp(np.eye(4), score=0.5, info={"a": 1})
    assert np.isnan(g.width) and np.isnan(as_grasp(np.eye(4)).width)
    resolved = as_grasp(g, gripper=FRANKA)
    assert resolved.width == 0.08 and resolved.score == 0.5 and resolved.info == {"a": 1}
    np.testing.assert_array_equal(resolved.pose, g.pose)
    kept = Grasp(np.eye(4), width=0.06)
    assert as_grasp(kept, gripper=FRANKA) is kept  # a Grasp with a width is used as it is
    assert Grasp.from_dict(g.to_dict()).to_dict() == g.to_dict()
    assert g.to_dict()["width"] is None
    assert np.isnan(GraspSet(np.eye(4)[None], [1.0], [1.0], [1.0], [0.5], [0])[0].width)
    with pytest.raises(ValidationError, match="GripperSpec"):
        as_grasp(np.eye(4), gripper=0.08)  # type: ignore[arg-type]
    for bad in (0.0, -0.01, float("inf")):
        with pytest.raises(ValidationError, match="width"):
            Grasp(np.eye(4), width=bad)


def test_hand_boxes_follow_the_spec_and_are_batched():
    b = hand_boxes(FRANKA)
    assert b.shape == (3, 2, 3)
    assert b[1, 0, 0] == pytest.approx(0.04) and b[2, 1, 0] == pytest.approx(-0.04)
    widths = np.array([0.02, 0.08])
    batch = hand_boxes(FRANKA, widths, sweep=0.1)
    assert batch.shape == (2, 3, 2, 3)
    for k, w in enumerate(widths):
        one = hand_boxes(FRANKA, float(w))
        one[:, 0, 2] -= 0.1
        np.testing.assert_array_equal(batch[k], one)


def test_old_collision_hand_boxes_warns_and_is_the_one_model():
    from gxprob.planning import collision

    with pytest.warns(DeprecationWarning, match="gxprob.hand.hand_boxes"):
        assert collision.hand_boxes is hand_boxes


def test_collision_free_reads_the_hand_model():
    """A point just inside the narrow hand's finger (open to 0.08 m) but outside the default hand's
    (open to 0.11 m): only the narrow hand collides with it."""
    from gxprob.planning.collision import collision_free

    p = np.array([[0.045, 0.0, 0.0]])
    kw = dict(margin=0.0, finger_clearance=0.0, min_hits=1)
    assert not collision_free(np.eye(4)[None], p, None, FRANKA, **kw)[0]
    assert collision_free(np.eye(4)[None], p, None, DEFAULT_GRIPPER, **kw)[0]


def test_closing_region_lies_between_the_pads():
    from gxprob.hand import closing_region

    lo, hi = closing_region(FRANKA)
    b = hand_boxes(FRANKA)
    np.testing.assert_array_equal([lo[0], hi[0]], [b[2, 1, 0], b[1, 0, 0]])  # inner faces
    assert hi[2] == b[1, 1, 2] and lo[2] == hi[2] - FRANKA.pad_depth  # the pad, at the tip
    assert hi[1] == b[1, 1, 1] and lo[1] == b[1, 0, 1]
    lo, hi = closing_region(FRANKA, 0.03)
    assert hi[0] == 0.015


def test_graspnet_rows_by_hand_and_the_fingertips_they_place():
    """A top grasp (approach -z, closing along world y) at (0.1, 0.2, 0.3): graspnetAPI's x is
    the approach, its y the closing, its z their cross product; the fingertips lie ``depth``
    ahead of the translation along x, where hand_boxes puts them (half a pad ahead)."""
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 2] = (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)
    pose[:3, 1] = np.cross(pose[:3, 2], pose[:3, 0])  # y = z x x = (1, 0, 0)
    pose[:3, 3] = (0.1, 0.2, 0.3)
    planned = GraspSet(np.stack([pose, np.eye(4)]), [2.5, 1.0], [1.0, 1.0], [2.5, 1.0],
                       [0.5, 0.4], [3, 4], width=0.06)  # fmt: skip
    rows = planned.to_graspnet(FRANKA, object_id=7)
    assert rows.shape == (2, 17)
    want_r = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # cols x_g, y_g, z_g
    np.testing.assert_array_equal(rows[0, 4:13].reshape(3, 3), want_r)
    assert rows[0, :4].tolist() == [2.5, 0.06, FRANKA.finger_width, 0.5 * FRANKA.pad_depth]
    assert rows[0, 13:].tolist() == [0.1, 0.2, 0.3, 7.0]
    R = rows[0, 4:13].reshape(3, 3)
    assert np.linalg.det(R) == pytest.approx(1.0)
    tips = rows[0, 13:16] + rows[0, 3] * R[:, 0]
    tip_z = hand_boxes(FRANKA, 0.06)[1, 1, 2]  # the right finger's tip, grasp frame
    np.testing.assert_allclose(tips, pose[:3, 3] + tip_z * pose[:3, 2], atol=1e-12)
    unplanned = GraspSet(np.eye(4)[None], [1.0], [1.0], [1.0], [0.5], [0])
    assert unplanned.to_graspnet(FRANKA)[0, 1] == FRANKA.stroke  # no width: the stroke
    with pytest.raises(ValidationError, match="GripperSpec"):
        planned.to_graspnet(0.08)  # type: ignore[arg-type]
