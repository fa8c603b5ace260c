"""The kinematic approach: the hand is put at the grasp only when its swept path is free and no object
moves meanwhile; otherwise the approach is simulated, and the trial is the one of a simulated approach."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.errors import ValidationError
from gxprob.grasp import Grasp
from gxprob.sim.approach import APPROACH_REST, approach_motion, swept_clear
from gxprob.sim.config import GraspNoise, TrialConfig
from gxprob.sim.scene import TIME_STEP, Scene

from .conftest import side_grasp

NOISE = GraspNoise(position=0.003, rotation=math.radians(5.0))
APPROACH = 53 * TIME_STEP  # 0.05 m at 0.25 m/s (48 steps) and the 0.02 s pause (5 steps)


def _trials(build, grasps, seeds, **config):
    """The same trials with a kinematic approach allowed and with the approach always simulated."""
    out = []
    for kinematic in (True, False):
        cfg = TrialConfig(kinematic_approach=kinematic, **config)
        with Scene(seed=0, config=cfg) as scene:
            body = build(scene)
            pose = side_grasp(scene, body)
            out.append(
                [
                    scene.trial(Grasp(pose, width=w), target=body, seed=k, noise=NOISE)
                    for w in grasps
                    for k in seeds
                ]
            )
    return out


def test_clearance_gives_the_gaps_between_the_open_hand_and_a_box():
    with Scene(seed=0) as scene:
        box = scene.add_box((0.06, 0.06, 0.12))
        pose = side_grasp(scene, box)  # centred on the 6 cm box, fingers opened to 8 cm
        scene.gripper.teleport(pose, 0.08)
        poses = np.repeat(pose[None], 3, axis=0)
        for k, back in enumerate((0.0, 0.02, 0.2)):
            poses[k, :3, 3] -= back * pose[:3, 2]
        plane = scene.fixtures["plane"].body
        d = scene.gripper.clearance(poses, [box, plane], 0.05)
        # 1 cm from each finger's inner face to the box's side, 2.5 cm from the palm (7 cm tall,
        # centred 6 cm up) to the plane, and the cap once the hand is 20 cm back
        np.testing.assert_allclose(d, [[0.01, 0.025], [0.01, 0.025], [0.05, 0.025]], atol=1e-4)
        np.testing.assert_array_equal(scene.gripper.clearance(poses, [box], 0.005), 0.005)


def test_an_obstacle_on_the_swept_path_is_caught_and_the_approach_is_simulated():
    """A low wall 12 cm behind the box: neither the hand at the pre-grasp (15 cm back, its fingers
    over the wall) nor at the grasp (its palm 13 mm short of it) touches it, but the palm sweeps
    through its top on the way. The approach must be simulated: the hand pushes the wall away."""
    results, moved = [], []
    for kinematic in (True, False):
        cfg = TrialConfig(pregrasp_distance=0.15, kinematic_approach=kinematic)
        with Scene(seed=0, config=cfg) as scene:
            box = scene.add_box((0.06, 0.06, 0.12), name="box")
            wall = scene.add_box((0.10, 0.01, 0.04), position=(0.0, 0.122), name="wall")
            pose = side_grasp(scene, box)
            pre = pose.copy()
            pre[:3, 3] -= cfg.pregrasp_distance * pose[:3, 2]
            motion = approach_motion(scene, round(0.6 / TIME_STEP) + round(0.02 / TIME_STEP))
            assert max(motion.values()) <= APPROACH_REST  # both stand still: only the path counts
            scene.gripper.teleport(pre, 0.08)
            assert not swept_clear(scene, pre, pose, cfg.approach_clearance, motion)
            free = dict(motion)
            del free[wall]
            assert swept_clear(scene, pre, pose, cfg.approach_clearance, free)  # the box alone
            scene.reset()
            start = scene.pose(wall)[:3, 3]
            results.append(scene.trial(pose, target="box"))
            moved.append(float(np.linalg.norm(scene.pose(wall)[:3, 3] - start)))
    kinematic, simulated = results
    assert kinematic.stage != "collision"  # the pre-grasp and grasp checks do not see the wall
    assert "approach_kinematic" not in kinematic.info
    assert kinematic == simulated and kinematic.info == simulated.info
    assert moved[0] == moved[1] > 0.01  # the palm pushed the wall centimetres away


def test_a_free_approach_is_kinematic_and_gives_the_outcomes_of_the_simulated_one():
    def box(scene):  # it settles by 0.2 mm on the plane during the approach's time
        return scene.add_box((0.06, 0.06, 0.12))

    fast, full = _trials(box, (0.08,), range(10))  # 1 cm each side, less 3 mm and 5 deg noise
    assert [(r.success, r.stage) for r in fast] == [(r.success, r.stage) for r in full]
    assert all(r.info["approach_kinematic"] == pytest.approx(APPROACH) for r in fast)
    assert not any("approach_kinematic" in r.info for r in full)
    for a, b in zip(fast, full, strict=True):
        assert a.success  # 10 noisy centred grasps: all hold the box
        assert a.lift_height == pytest.approx(b.lift_height, abs=0.002)
        assert a.slip == pytest.approx(b.slip, abs=0.002)


def test_fingers_that_pass_closer_than_the_clearance_are_simulated():
    """Opened to 6.3 cm on the 6 cm box, each finger slides 1.5 mm past its side (less than the
    2 mm clearance), its pose noise aside: the approach is simulated; at 7 cm it is kinematic."""

    def box(scene):
        return scene.add_box((0.06, 0.06, 0.12))

    with Scene(seed=0) as scene:
        body = box(scene)
        pose = side_grasp(scene, body)
        tight, loose = scene.trial(Grasp(pose, width=0.063)), scene.trial(Grasp(pose, width=0.07))
    assert "approach_kinematic" not in tight.info and "approach_kinematic" in loose.info
    with Scene(seed=0, config=TrialConfig(kinematic_approach=False)) as scene:
        body = box(scene)
        assert scene.trial(Grasp(side_grasp(scene, body), width=0.063)) == tight


def test_an_object_that_moves_on_its_own_is_approached_in_simulation():
    """A box let go 1 cm above the plane falls during the approach's time: no kinematic approach,
    and the trial is the one of the simulated approach."""

    def dropped(scene):
        return scene.add_box((0.06, 0.06, 0.12), position=(0.0, 0.0, 0.07))

    fast, full = _trials(dropped, (0.08,), range(3))
    assert fast == full
    assert not any("approach_kinematic" in r.info for r in fast)
    with Scene(seed=0) as scene:
        body = dropped(scene)
        start = scene.pose(body)
        # it falls about 1 cm in the 53 steps; the simulation stops once it has moved by more
        # than APPROACH_REST (0.5 mm in about 3 steps), the answer then being decided
        assert APPROACH_REST < approach_motion(scene, 53)[body] < 0.005
        scene.reset()
        np.testing.assert_array_equal(scene.pose(body), start)


def test_kinematic_approach_settings_are_checked():
    with pytest.raises(ValidationError, match="kinematic_approach"):
        TrialConfig(kinematic_approach=1)
    with pytest.raises(ValidationError, match="approach_clearance"):
        TrialConfig(approach_clearance=-0.001)
