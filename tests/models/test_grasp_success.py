"""GraspSuccess: the Beta-Bernoulli cells against hand-computed posteriors and the Pyro model by
importance sampling, the pose features and kernel against brute force, the memory's predictive."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.se3 import matrix_from_pos_quat
from gxprob.models.grasp_success import (
    ANGLE_BANDWIDTH,
    AZIMUTH_BANDWIDTH,
    POSITION_BANDWIDTH,
    GraspSuccess,
    frame_symmetries,
    local_pose,
    pose_features,
    pose_kernel,
)


def _frame() -> ObjectFrame:
    # an upright object: main axis +z through (0.1, 0.2, 0.1)
    return ObjectFrame(
        centroid=np.array([0.1, 0.2, 0.1]),
        axes=np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),  # columns z, x, y
        extents=np.array([0.2, 0.06, 0.06]),
        lower=-0.1,
        upper=0.1,
        upright=True,
    )


def _side_grasp(height: float, offset: float = 0.0) -> np.ndarray:
    # approach along +x (horizontal), closing axis along y, centre at the given height
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # columns x, y, z
    T[:3, 3] = [0.1 + offset, 0.2, 0.1 + height]
    return T


def test_pose_features_by_hand() -> None:
    f = _frame()
    x = pose_features(f, _side_grasp(0.03, offset=0.02))
    # height 3 cm, 2 cm off the axis, approach perpendicular (pi/2), closing axis along y (pi/2);
    # the hand comes from -x, the far side from the frame's second axis (+x): azimuth pi; the
    # closing axis lies along the shortest axis (y): angle 0
    np.testing.assert_allclose(
        x, [[0.03, 0.02, math.pi / 2, math.pi / 2, math.pi, 0.0]], atol=1e-12
    )
    # a sensor on the -x side sees the hand's side: azimuth 0
    seen = pose_features(f, _side_grasp(0.03, offset=0.02), viewpoint=[-1.0, 0.2, 0.5])
    assert seen[0, 4] == pytest.approx(0.0, abs=1e-12)
    top = np.eye(4)
    top[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach -z (from above), closing +x
    top[:3, 3] = [0.1, 0.2, 0.25]
    np.testing.assert_allclose(
        pose_features(f, top), [[0.15, 0.0, math.pi, math.pi / 2, 0.0, math.pi / 2]]
    )
    # the hand's half turn about its approach flips the closing axis: the same features
    tilted = _side_grasp(0.0)
    tilted[:3, 0], tilted[:3, 1] = [0.0, 0.6, 0.8], [0.0, -0.8, 0.6]
    flipped = tilted.copy()
    flipped[:3, :2] *= -1.0
    np.testing.assert_allclose(pose_features(f, tilted), pose_features(f, flipped))
    # a turn of the object (its frame with it) about its axis moves nothing
    c, s = math.cos(1.1), math.sin(1.1)
    Rz = np.eye(4)
    Rz[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    about = np.eye(4)
    about[:3, 3] = f.centroid
    move = about @ Rz @ np.linalg.inv(about)
    g = _side_grasp(0.01, offset=0.015)
    turned = f.transformed(move)
    np.testing.assert_allclose(pose_features(turned, move @ g), pose_features(f, g), atol=1e-12)


def test_kernel_against_a_loop() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(5, 6)) * 0.02, rng.normal(size=(7, 6)) * 0.02
    k = pose_kernel(a, b)
    s = np.array([POSITION_BANDWIDTH] * 2 + [ANGLE_BANDWIDTH] * 2 + [AZIMUTH_BANDWIDTH] * 2)
    for i in range(5):
        for j in range(7):
            assert k[i, j] == pytest.approx(
                math.exp(-0.5 * float(np.sum(((a[i] - b[j]) / s) ** 2)))
            )
    assert np.all((k > 0.0) & (k <= 1.0)) and pose_kernel(a, a).diagonal() == pytest.approx(1.0)


def test_cells_by_hand_and_in_any_order() -> None:
    trials = [
        (3, "pour", 1, [0.0, 0.0, 1.5, 1.5, 0.0, 0.0], s) for s in (True, False, False, True, False)
    ]
    trials += [(4, "shake", 2, [0.01, 0.0, 1.5, 1.5, 0.0, 0.0], True)]
    a, b = GraspSuccess(alpha0=2.0, beta0=1.0), GraspSuccess(alpha0=2.0, beta0=1.0)
    for t in trials:
        a.update(*t)
    for t in reversed(trials):
        b.update(*t)
    assert a.counts(3, "pour") == (2, 3) and a.counts(4, "shake") == (1, 0)
    assert a.cell_mean(3, "pour") == pytest.approx((2 + 2) / (2 + 1 + 5))
    assert a.cell_mean(9, "pour") == pytest.approx(2 / 3)  # untried: the prior mean
    assert a.get() == b.get()
    both = a.merge(GraspSuccess(alpha0=2.0, beta0=1.0))
    assert both.get() == a.get()
    a.remove(*trials[0])
    assert a.counts(3, "pour") == (1, 3)
    with pytest.raises(ValidationError, match="never added"):
        GraspSuccess().remove(*trials[0])
    c = GraspSuccess.from_dict(b.to_dict())
    assert c.to_dict() == b.to_dict()


def test_memory_predictive_by_hand() -> None:
    s = GraspSuccess()
    failed = [0.0, 0.0, math.pi / 2, math.pi / 2, 0.0, 0.0]
    s.update(0, "pour", 7, failed, False)
    s.update(0, "pour", 7, [0.05, 0.0, math.pi / 2, math.pi / 2, 0.0, 0.0], True)
    near = [
        0.005,
        0.0,
        math.pi / 2,
        math.pi / 2,
        0.0,
        0.0,
    ]  # 5 mm from the failure, 45 mm from the success
    k1 = math.exp(-0.5 * (0.005 / POSITION_BANDWIDTH) ** 2)
    k2 = math.exp(-0.5 * (0.045 / POSITION_BANDWIDTH) ** 2)
    # the cell: Beta(1 + 1, 1 + 1); the memory adds k2 successes and k1 failures
    want = (2 + k2) / (4 + k1 + k2)
    got = s.predictive([0], "pour", 7, [near])
    assert got[0] == pytest.approx(want)
    assert s.has_evidence(7, "pour") and s.has_evidence(8, "pour")  # the cell is shared
    assert not s.has_evidence(7, "shake")
    # on another object only the cell counts; the failed pose itself ranks below the success
    assert s.predictive([0], "pour", 8, [near])[0] == pytest.approx(0.5)
    p = s.predictive([0, 0], "pour", 7, [failed, [0.05, 0.0, math.pi / 2, math.pi / 2, 0.0, 0.0]])
    assert p[0] < 0.5 < p[1]
    draws = s.thompson([0, 0], "pour", 7, [failed, near], seed=3)
    assert np.array_equal(draws, s.thompson([0, 0], "pour", 7, [failed, near], seed=3))
    assert np.all((draws > 0) & (draws < 1))


def test_closed_form_matches_the_pyro_model_by_importance_sampling(importance) -> None:
    rng = np.random.default_rng(4)
    cells = rng.integers(0, 3, 30)
    y = rng.random(30) < np.array([0.2, 0.5, 0.9])[cells]
    s = GraspSuccess(alpha0=2.0, beta0=3.0)
    for c, o in zip(cells, y, strict=True):
        s.update(int(c), "pour", 0, [0.0, 0.0, 1.0, 1.0, 0.0, 0.0], bool(o))
    P = 100_000
    w, trace, _ = importance(
        s.model, torch.as_tensor(cells), torch.as_tensor(y), 3, num_samples=P, seed=0
    )
    ess = float(1.0 / (w**2).sum())
    assert ess > 500
    theta = trace.nodes["theta"]["value"].reshape(P, 3)
    mean = (w[:, None] * theta).sum(0).numpy()
    want = np.array([s.cell_mean(c, "pour") for c in range(3)])
    # tolerance: 5 Monte Carlo standard errors (posterior std <= 0.15, over sqrt(ESS))
    np.testing.assert_allclose(mean, want, atol=5 * 0.15 / math.sqrt(ess))


def test_bad_input_is_a_typed_error() -> None:
    s = GraspSuccess()
    with pytest.raises(ValidationError, match="True or False"):
        s.update(0, "pour", 1, [0, 0, 0, 0, 0, 0], "no")
    with pytest.raises(ValidationError, match="task"):
        s.update(0, 12345, 1, [0, 0, 0, 0, 0, 0], True)
    with pytest.raises(ValidationError, match="prototype"):
        s.update(True, "pour", 1, [0, 0, 0, 0, 0, 0], True)
    with pytest.raises(ShapeError, match="6 finite"):
        s.update(0, "pour", 1, [0, 0, 0], True)
    with pytest.raises(ShapeError, match="feature rows"):
        s.predictive([0, 1], "pour", 1, [[0, 0, 0, 0, 0, 0]])
    with pytest.raises(ShapeError):
        pose_features(_frame(), np.full((4, 4), np.nan))


def _box_frame(yaw: float = 0.0) -> ObjectFrame:
    # an upright box 20 x 12 x 7 cm turned by yaw about its vertical axis through (0.1, 0.2, 0.1)
    c, s = math.cos(yaw), math.sin(yaw)
    second, third = np.array([c, s, 0.0]), np.array([-s, c, 0.0])
    return ObjectFrame(
        centroid=np.array([0.1, 0.2, 0.1]),
        axes=np.column_stack([[0.0, 0.0, 1.0], second, third]),
        extents=np.array([0.2, 0.12, 0.07]),
        lower=-0.1,
        upper=0.1,
        upright=True,
    )


def test_a_flat_section_measures_the_azimuth_from_its_faces() -> None:
    f = _box_frame()
    g = _side_grasp(0.02)  # approach +x: along the box's second axis, closing along y (third)
    x = pose_features(f, g, viewpoint=[2.0, -1.0, 0.5])
    # onto the wide faces: azimuth 0 whatever the sensor; closing across the thin side: face 0
    assert x[0, 4] == pytest.approx(0.0, abs=1e-12) and x[0, 5] == pytest.approx(0.0, abs=1e-9)
    # from the opposite side the mirror symmetry folds it back to 0; from the narrow face pi / 2
    back = g.copy()
    back[:3, :3] = g[:3, :3] @ np.diag([-1.0, 1.0, -1.0])
    assert pose_features(f, back)[0, 4] == pytest.approx(0.0, abs=1e-9)
    narrow = g.copy()
    # approach +y (onto the narrow face), closing axis along x: columns x, y, z of the hand
    narrow[:3, :3] = np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    assert pose_features(f, narrow)[0, 4] == pytest.approx(math.pi / 2, abs=1e-9)
    # 30 degrees off the wide face's normal, by hand
    t = math.radians(30.0)
    off = g.copy()
    R = np.array([[math.cos(t), -math.sin(t), 0.0], [math.sin(t), math.cos(t), 0.0], [0, 0, 1.0]])
    off[:3, :3] = R @ g[:3, :3]
    assert pose_features(f, off)[0, 4] == pytest.approx(t, abs=1e-9)
    # the box and the grasp turned together about the vertical: the same features, any sensor
    yaw = 1.3
    Rz = np.eye(4)
    Rz[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
    about = np.eye(4)
    about[:3, 3] = f.centroid
    move = about @ Rz @ np.linalg.inv(about)
    np.testing.assert_allclose(
        pose_features(_box_frame(yaw), move @ off, viewpoint=[0.0, -2.0, 0.6]),
        pose_features(f, off, viewpoint=[1.0, 1.0, 0.6]),
        atol=1e-9,
    )


def test_local_poses_and_the_frame_symmetries_by_hand() -> None:
    f = _box_frame(0.4)
    g = _side_grasp(0.03, offset=-0.05)
    local = local_pose(f, g)
    assert local.shape == (1, 7)
    back = f.pose @ matrix_from_pos_quat(local[:, :3], local[:, 3:])
    np.testing.assert_allclose(back[0], g, atol=1e-12)
    # in the frame: the main axis is z of the world, so the height is the local x
    assert local[0, 0] == pytest.approx(0.03)
    turns = frame_symmetries(f)
    assert turns.shape == (2, 4, 4)  # upright: the identity and the half turn about the axis
    np.testing.assert_allclose(turns[1][:3, :3], np.diag([1.0, -1.0, -1.0]))
    lying = ObjectFrame(
        centroid=f.centroid, axes=f.axes, extents=f.extents, lower=-0.1, upper=0.1, upright=False
    )
    turns = frame_symmetries(lying)
    assert turns.shape == (4, 4, 4)
    for R in turns[:, :3, :3]:  # proper turns that keep or reverse each axis
        assert np.linalg.det(R) == pytest.approx(1.0) and np.allclose(np.abs(R), np.eye(3))


def test_the_memory_keeps_the_local_poses_of_its_successes() -> None:
    s = GraspSuccess()
    f = _box_frame()
    good, bad = _side_grasp(0.02), _side_grasp(-0.04)
    s.update(4, "pour", 1, pose_features(f, good)[0], True, local_pose(f, good)[0])
    s.update(5, "pour", 1, pose_features(f, bad)[0], False, local_pose(f, bad)[0])
    s.update(6, "pour", 1, [0.0] * 6, True)  # a trial of before: no local pose
    poses, ids = s.successes(1, "pour")
    assert ids.tolist() == [4] and poses.shape == (1, 4, 4)
    np.testing.assert_allclose(f.pose @ poses[0], good, atol=1e-12)
    assert s.successes(2, "pour")[0].shape == (0, 4, 4)
    # the snapshot carries them, and removing a trial needs its pose too
    again = GraspSuccess.from_dict(s.to_dict())
    np.testing.assert_allclose(again.successes(1, "pour")[0], poses)
    with pytest.raises(ValidationError, match="never added"):
        again.remove(4, "pour", 1, pose_features(f, good)[0], True)
    again.remove(4, "pour", 1, pose_features(f, good)[0], True, local_pose(f, good)[0])
    assert again.successes(1, "pour")[1].size == 0
    with pytest.raises(ShapeError, match="local"):
        s.update(4, "pour", 1, [0.0] * 6, True, [0.0] * 6)
    with pytest.raises(ValidationError, match="unit norm"):
        s.update(4, "pour", 1, [0.0] * 6, True, [0.0] * 7)
    with pytest.raises(ValidationError, match="memory row"):
        s.set_memory(1, "pour", [[0.0] * 9])
