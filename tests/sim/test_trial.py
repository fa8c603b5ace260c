"""Grasp trials on a box: the acceptance rates, physics that can fail, determinism, errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gxprob.errors import PoseError, SimulationError, ValidationError
from gxprob.grasp import Grasp
from gxprob.hand import DEFAULT_GRIPPER
from gxprob.sim.config import GraspNoise, TrialConfig
from gxprob.sim.result import TrialResult
from gxprob.sim.scene import Scene

from .conftest import grasp_pose, side_grasp

NOISE = GraspNoise(position=0.003, rotation=math.radians(5.0))


@pytest.fixture(scope="module")
def box_scene():
    with Scene(seed=0, table=True, shelf=True) as scene:
        scene.add_box((0.06, 0.06, 0.12), name="box")
        yield scene


def test_centred_side_grasp_on_a_box_succeeds_in_95_percent_of_40_noisy_trials(box_scene):
    pose = side_grasp(box_scene, box_scene.body("box"))
    results = [box_scene.trial(pose, seed=k, noise=NOISE) for k in range(40)]
    rate = np.mean([r.success for r in results])
    assert rate >= 0.95, [r.stage for r in results if not r.success]  # acceptance: >= 95 % of 40
    ok = [r for r in results if r.success]
    # lifted by the 15 cm lift, give or take the slip in the hand
    np.testing.assert_allclose([r.lift_height for r in ok], 0.15, atol=0.01)
    assert all(r.contacts[0] > 0 and r.contacts[1] > 0 for r in ok)
    assert all(r.opening == pytest.approx(0.06, abs=0.003) for r in ok)  # closed on the 6 cm box
    assert all(r.lifted and r.held and r.task_ok is None for r in ok)
    assert len({r.executed for r in results}) == 40  # each seed perturbs the grasp differently


def test_grasps_beside_the_object_fail_in_all_noisy_trials(box_scene):
    """4 cm beside the box along the closing axis, either way (a finger lands in the box: rejected),
    and the whole open hand 4 cm clear of the box's side (the fingers close on air)."""
    pose = side_grasp(box_scene, box_scene.body("box"))
    clear = 0.03 + DEFAULT_GRIPPER.stroke / 2 + DEFAULT_GRIPPER.finger_thickness + 0.04
    stages = {}
    for name, shift in (("+4 cm", 0.04), ("-4 cm", -0.04), ("clear", clear)):
        beside = pose.copy()
        beside[:3, 3] += shift * pose[:3, 0]
        results = [box_scene.trial(beside, seed=k, noise=NOISE) for k in range(40)]
        assert not any(r.success for r in results), name
        stages[name] = {r.stage for r in results}
    assert stages == {"+4 cm": {"collision"}, "-4 cm": {"collision"}, "clear": {"close"}}


def test_a_grasp_through_the_table_is_rejected_before_any_motion(box_scene):
    body = box_scene.body("box")
    pose = side_grasp(box_scene, body)
    pose[2, 3] -= 0.08  # centre 2 cm below the table top
    box_scene.reset()
    before = box_scene.pose(body)
    result = box_scene.trial(pose)
    assert not result.success and result.rejected and result.stage == "collision"
    assert "table" in result.collisions
    assert result.sim_time == 0.0
    np.testing.assert_array_equal(box_scene.pose(body), before)  # nothing moved


@pytest.mark.parametrize("task", ["pour", "shake", "store"])
def test_a_centred_grasp_performs_each_task(box_scene, task):
    pose = side_grasp(box_scene, box_scene.body("box"))
    result = box_scene.trial(pose, task=task)
    assert result.success and result.stage == "done" and result.task == task and result.task_ok
    if task == "store":
        lo, _ = box_scene.aabb(box_scene.body("box"))
        assert lo[2] == pytest.approx(
            box_scene.shelf_top, abs=0.01
        )  # released onto the shelf board
        assert result.contacts == (0, 0)


def test_same_seed_same_result_and_json_round_trip(box_scene):
    pose = side_grasp(box_scene, box_scene.body("box"))
    a = box_scene.trial(Grasp(pose, width=0.075), task="shake", seed=7, noise=NOISE)
    box_scene.trial(pose, seed=3, noise=NOISE)  # a different trial in between
    b = box_scene.trial(Grasp(pose, width=0.075), task="shake", seed=7, noise=NOISE)
    assert a == b
    assert a != box_scene.trial(Grasp(pose, width=0.075), task="shake", seed=8, noise=NOISE)
    text = json.dumps(a.to_dict())
    back = TrialResult.from_dict(json.loads(text))
    assert back == a and back.width == 0.075 and back.object_name == "box" and back.seed == 7
    np.testing.assert_array_equal(back.grasp_pose, pose)
    with pytest.raises(ValidationError, match="unknown"):
        TrialResult.from_dict({**a.to_dict(), "colour": "red"})


def test_a_heavy_slippery_object_slips_out_of_a_weak_grip():
    """1 kg at friction 0.2 (x 1.0 pads) in a 10 N grip: 2 x 0.2 x 10 N = 4 N < 9.81 N of weight."""
    results = {}
    for friction in (0.2, 1.5):
        with Scene(seed=0, config=TrialConfig(grip_force=10.0)) as scene:
            body = scene.add_box((0.06, 0.06, 0.12), mass=1.0, friction=friction)
            results[friction] = scene.trial(side_grasp(scene, body))
    assert not results[0.2].success and results[0.2].stage == "lift" and not results[0.2].lifted
    assert results[1.5].success  # 2 x 1.5 x 10 N = 30 N > 9.81 N: the same grip holds it


def test_pouring_from_the_very_top_of_a_tall_object_fails_more_often_than_from_its_middle():
    """A 30 cm, 0.8 kg box: held at the top edge its weight turns it in the fingers when tilted."""
    failures = {}
    with Scene(seed=0) as scene:
        body = scene.add_box((0.06, 0.06, 0.30), mass=0.8)
        middle = side_grasp(scene, body)
        top = middle.copy()
        top[2, 3] = 0.30 - DEFAULT_GRIPPER.finger_width / 2 + 0.004  # pads overhang the top by 4 mm
        for name, pose in (("middle", middle), ("top", top)):
            results = [scene.trial(pose, task="pour", seed=k, noise=NOISE) for k in range(10)]
            failures[name] = sum(not r.success for r in results)
    # 10 seeded trials each; the middle grasp holds, the top one loses the object or turns it
    assert failures["middle"] <= 1
    assert failures["top"] >= failures["middle"] + 4


def test_bad_grasps_raise_typed_errors(box_scene):
    pose = side_grasp(box_scene, box_scene.body("box"))
    nan = pose.copy()
    nan[0, 3] = np.nan
    with pytest.raises(PoseError, match="NaN"):
        box_scene.trial(nan)
    sheared = pose.copy()
    sheared[:3, :3] *= 1.1
    with pytest.raises(PoseError, match="rotation"):
        box_scene.trial(sheared)
    with pytest.raises(PoseError):
        box_scene.trial(np.eye(3))
    with pytest.raises(ValidationError, match="stroke"):
        box_scene.trial(Grasp(pose, width=DEFAULT_GRIPPER.stroke + 0.01))
    with pytest.raises(ValidationError, match="unknown task"):
        box_scene.trial(pose, task="juggle")
    with pytest.raises(ValidationError):
        box_scene.trial(pose, noise=0.003)
    with Scene(seed=0) as bare:
        bare.add_box((0.06, 0.06, 0.12))
        with pytest.raises(ValidationError, match="shelf"):
            bare.trial(pose, task="store")
        bare.add_box((0.06, 0.06, 0.12), position=(0.3, 0.0))
        with pytest.raises(ValidationError, match="target"):
            bare.trial(pose)


def test_a_pybullet_failure_inside_a_trial_becomes_an_error_result():
    with Scene(seed=0) as scene:
        body = scene.add_box((0.06, 0.06, 0.12), name="box")
        pose = side_grasp(scene, body)
        scene.base_state()
        scene.client.call("removeBody", body)  # the saved world no longer matches the live one
        result = scene.trial(pose, target="box")
    assert not result.success and result.stage == "error"
    assert result.error and "pybullet" in result.error
    assert json.loads(json.dumps(result.to_dict()))["error"] == result.error
    with pytest.raises(SimulationError, match="closed"):
        scene.trial(pose)


def test_grasp_frame_convention_closing_axis_x_approach_z(box_scene):
    """Rotating the grasp by 90 deg about its approach axis puts the closing axis along the box's
    12 cm height: wider than the 8 cm stroke, so the fingers hit the box and the trial is rejected."""
    pose = side_grasp(box_scene, box_scene.body("box"))
    turned = pose.copy()
    turned[:3, :3] = pose[:3, :3] @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert box_scene.trial(pose).success
    assert box_scene.trial(turned).stage == "collision"
    down = grasp_pose(
        box_scene.pose(box_scene.body("box"))[:3, 3] + [0, 0, 0.04], [1, 0, 0], [0, 0, -1]
    )
    assert box_scene.trial(down).success  # a top-down grasp of the same box
