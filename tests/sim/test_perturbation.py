"""Robustness sweeps (the graspability paper, sec. 3, eq. 1-4) on a box whose clearances are known."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gxprob.errors import ShapeError, ValidationError
from gxprob.sim.perturbation import (
    DIRECTIONS,
    SweepResult,
    direction_probability,
    sweep,
    sweep_poses,
)
from gxprob.sim.result import TrialResult
from gxprob.sim.scene import Scene

from .conftest import side_grasp


def test_direction_probability_is_eq_4_of_paper_001():
    # p(g|m_i) = sum_j p(g|s_j,m_i) p(s_j|m_i) with p(s_j|m_i) = 1/S; S = 4, hand-computed rows
    p_step = np.array(
        [
            [1, 1, 0, 0],
            [1, 0.5, 0.5, 0],
            [1, 1, 1, 1],
            [0, 0, 0, 0],
            [0.25, 0.25, 0.25, 0.25],
            [1, 0, 1, 0],
        ]
    )
    np.testing.assert_allclose(direction_probability(p_step), [0.5, 0.5, 1.0, 0.0, 0.25, 0.5])
    with pytest.raises(ShapeError):
        direction_probability(np.ones(6))


def test_sweep_poses_move_along_each_axis_both_ways_in_equal_steps():
    pose = np.eye(4)
    pose[:3, 3] = (0.1, 0.2, 0.3)
    axes = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # normalised inside
    poses = sweep_poses(pose, axes, step=0.01, steps=3)
    assert poses.shape == (6, 3, 4, 4)
    np.testing.assert_allclose(
        poses[0, :, :3, 3] - pose[:3, 3], [[0, 0, 0.01], [0, 0, 0.02], [0, 0, 0.03]]
    )
    np.testing.assert_allclose(poses[3, 2, :3, 3] - pose[:3, 3], [-0.03, 0, 0])
    np.testing.assert_array_equal(poses[..., :3, :3], np.broadcast_to(np.eye(3), (6, 3, 3, 3)))
    default = sweep_poses(pose, None, step=0.01, steps=1)  # the grasp's own axes
    expected = 0.01 * np.repeat(np.eye(3), 2, axis=0) * np.array([1.0, -1.0] * 3)[:, None]
    np.testing.assert_allclose(default[:, 0, :3, 3] - pose[:3, 3], expected)
    with pytest.raises(ValidationError):
        sweep_poses(pose, steps=0)
    with pytest.raises(ValidationError):
        sweep_poses(pose, step=-0.01)
    with pytest.raises(ShapeError):
        sweep_poses(pose, np.eye(2))


def test_sweep_of_a_centred_box_grasp_follows_the_clearances():
    """6 x 6 x 12 cm box, 11 cm opening (the full stroke), steps of 1 cm along the grasp's x, y,
    z (4 steps).

    +-x (closing axis): 2.5 cm of clearance a side, so from 3 cm on a finger lands in the box.
    +y (up the box): the 2 cm pads stay on the 12 cm box for all 4 cm: every step holds.
    -y (down): the 7 cm palm reaches the plane once the grasp centre is below 3.5 cm (step 3).
    +z (deeper): the palm is 1.4 cm from the box, so from 2 cm on it hits the box.
    -z (back): the fingertips, 1 cm ahead of the pads' centre, leave the box's 3 cm half at 4 cm.
    """
    with Scene(seed=0) as scene:
        body = scene.add_box((0.06, 0.06, 0.12))
        pose = side_grasp(scene, body)
        assert pose[2, 1] == 1.0  # the grasp's y axis points up
        result = sweep(scene, pose, step=0.01, steps=4)
    assert result.p_step.shape == (6, 4) and len(result.results) == 24
    expected = [[1, 1, 0, 0], [1, 1, 0, 0], [1, 1, 1, 1], [1, 1, 0, 0], [1, 0, 0, 0], [1, 1, 1, 0]]
    np.testing.assert_array_equal(result.p_step, expected)
    np.testing.assert_allclose(result.p_direction, [0.5, 0.5, 1.0, 0.5, 0.25, 0.75])  # eq. (4)
    stages = [r.stage for r in result.results]
    assert stages[1] == "done" and stages[2:4] == ["collision"] * 2
    assert stages[-1] in ("close", "lift")  # the fingertips barely reach the box: not held
    np.testing.assert_allclose(result.offsets, [0.01, 0.02, 0.03, 0.04])
    np.testing.assert_allclose(result.p_direction, result.p_step.mean(axis=1))
    data = json.loads(json.dumps(result.to_dict()))
    assert data["directions"] == list(DIRECTIONS)
    back = SweepResult.from_results(
        [TrialResult.from_dict(r) for r in data["results"]], data["axes"], 0.01, 4
    )
    np.testing.assert_array_equal(back.p_step, result.p_step)


def test_sweep_input_checks():
    with Scene(seed=0) as scene:
        scene.add_box((0.06, 0.06, 0.12))
        with pytest.raises(ValidationError):
            sweep(scene, np.eye(4), repeats=0)
    with pytest.raises(ValidationError, match="needs 24"):
        SweepResult.from_results([], np.eye(3), 0.01, 4)
