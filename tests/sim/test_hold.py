"""The end of a lift-and-hold trial's hold, predicted instead of simulated, against the full hold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.geometry import se3
from gxprob.sim.config import GraspNoise, TrialConfig
from gxprob.sim.hold import remaining_motion
from gxprob.sim.scene import TIME_STEP, Scene

from .conftest import side_grasp

NOISE = GraspNoise(position=0.003, rotation=math.radians(5.0))
WIDE = GraspNoise(position=0.01, rotation=math.radians(15.0))


def _pair(build, noise, seeds, **config):
    """The same trials with the full hold and with the predicted end."""
    out = []
    for tolerance in (0.0, TrialConfig().hold_tolerance):
        with Scene(seed=0, config=TrialConfig(hold_tolerance=tolerance, **config)) as scene:
            body = build(scene)
            pose = side_grasp(scene, body)
            out.append([scene.trial(pose, seed=k, noise=noise) for k in seeds])
    return out


@pytest.mark.parametrize(
    ("build", "noise", "config"),
    [
        (lambda s: s.add_box((0.06, 0.06, 0.12)), WIDE, {}),  # some grasps fail at close or lift
        # a marginal grip: 2 x 0.6 x 10 N = 12 N against 9.81 N, it swings and slides in the hand
        (
            lambda s: s.add_box((0.06, 0.06, 0.12), mass=1.0, friction=0.6),
            NOISE,
            {"grip_force": 10.0},
        ),
        (lambda s: s.add_cylinder(0.03, 0.15, mass=0.5, friction=0.3), NOISE, {"grip_force": 15.0}),
    ],
    ids=["box-wide-noise", "marginal-grip", "cylinder"],
)
def test_a_predicted_end_of_the_hold_gives_the_outcome_of_the_full_hold(build, noise, config):
    full, fast = _pair(build, noise, range(12), **config)
    assert [(r.success, r.stage) for r in fast] == [(r.success, r.stage) for r in full]
    early = [k for k, r in enumerate(fast) if "hold_predicted" in r.info]
    assert early  # it does end early, and only on trials that were held
    for k in early:
        predicted = fast[k].info["hold_predicted"]
        assert 0.0 < predicted <= 0.8 + 1e-9  # at least HOLD_MIN = 0.2 s of the 1 s is simulated
        assert fast[k].sim_time == pytest.approx(full[k].sim_time - predicted)
        assert fast[k].lift_height == pytest.approx(full[k].lift_height, abs=0.005)
    for k in set(range(12)) - set(early):
        assert fast[k] == full[k]  # nothing else changes


def test_trials_with_a_task_always_simulate_the_whole_hold():
    with Scene(seed=0) as scene:
        body = scene.add_box((0.06, 0.06, 0.12))
        pose = side_grasp(scene, body)
        shake = scene.trial(pose, task="shake")
        held = scene.trial(pose)
    with Scene(seed=0, config=TrialConfig(hold_tolerance=0.0)) as scene:
        body = scene.add_box((0.06, 0.06, 0.12))
        assert scene.trial(side_grasp(scene, body), task="shake") == shake
        full = scene.trial(side_grasp(scene, body))
    assert "hold_predicted" not in shake.info
    assert held.info["hold_predicted"] > 0.0 and held.success and full.success
    assert full.sim_time - held.sim_time == pytest.approx(held.info["hold_predicted"])


def test_the_prediction_refuses_a_speeding_up_or_fast_creep():
    """remaining_motion on the held box with made-up samples of its pose in the hand."""
    with Scene(seed=0, config=TrialConfig(hold_tolerance=0.0)) as scene:
        body = scene.add_box((0.06, 0.06, 0.12))
        assert scene.trial(side_grasp(scene, body)).success  # the hand now holds it, lifted
        world = scene.pose(body)
        dt = 12 * TIME_STEP

        def samples(*drops):  # in-hand poses slid down by drops (m) along the grasp frame's y
            out = []
            for d in drops:
                T = se3.identity()
                T[1, 3] = d
                out.append((T, world))
            return out

        steady = remaining_motion(scene, body, samples(0.0, 1e-5, 2e-5), dt, 0.5)
        assert steady is not None
        assert steady == pytest.approx(1e-5 / dt * 0.5, rel=1e-6)  # v * rest, no turning
        assert remaining_motion(scene, body, samples(0.0, 1e-5, 3e-5), dt, 0.5) is None  # 2x faster
        for drops in ((0.0, 3e-4, 6e-4), (0.0, 1e-3, 2e-3)):  # 3 mm, 1 cm in the rest of the hold
            bound = remaining_motion(scene, body, samples(*drops), dt, 0.5)
            assert bound is None or bound > TrialConfig().hold_tolerance  # the hold goes on
        turning = [
            (
                se3.matrix_from_rotation_translation(
                    se3.rotation_about_axis([1, 0, 0], np.array(a)), [0, 0, 0]
                ),
                world,
            )
            for a in (0.0, 1e-3, 2e-3)
        ]
        bound = remaining_motion(scene, body, turning, dt, 0.5)
        assert bound is not None and bound > 0.0  # a turning rate moves the contact points too
        scene.client.call("resetBasePositionAndOrientation", body, [0.5, 0.5, 0.5], [0, 0, 0, 1])
        scene.client.call("stepSimulation")
        assert remaining_motion(scene, body, samples(0.0, 0.0, 0.0), dt, 0.5) is None  # dropped
