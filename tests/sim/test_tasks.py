"""The task registry: a toy task registered in a test runs in a real scene; registry errors and state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from gxprob.cli_sim import executable
from gxprob.errors import ValidationError
from gxprob.sim.config import TrialConfig
from gxprob.sim.jobs import ObjectSpec, TrialJob
from gxprob.sim.scene import Scene
from gxprob.sim.tasks import (
    SimTask,
    get_task,
    needs_shelf,
    register_task,
    task_names,
    unregister_task,
)
from gxprob.sim.tasks.lift import LIFT_AND_HOLD
from gxprob.sim.tasks.pour import PourConfig

from .conftest import side_grasp

BUILT_IN = ["pour", "shake", "store"]


@dataclass(frozen=True)
class LiftHighConfig:
    height: float = 0.1  # how much further up the hand goes (m)
    time: float = 0.5
    min_bottom: float = 0.2  # how high the object's bottom must end up (m; lift 0.15 + 0.1)


class LiftHigh(SimTask):
    """A toy task: lift a further ``height`` after the hold; success when the object followed."""

    name = "lift_high"
    Config = LiftHighConfig

    def run(self, ctx):
        cfg = self.config(ctx.cfg)
        ctx.translate((0.0, 0.0, cfg.height), cfg.time)
        return ctx.slip()

    def succeeded(self, ctx, measures):
        bottom = ctx.scene.aabb(ctx.obj)[0, 2]
        return ctx.held() and bottom >= self.config(ctx.cfg).min_bottom


class ShelfWave(LiftHigh):
    name = "shelf_wave"
    needs_shelf = True


@pytest.fixture
def lift_high():
    task = register_task(LiftHigh())
    try:
        yield task
    finally:
        unregister_task("lift_high")


@pytest.fixture(scope="module")
def scene():
    with Scene(seed=0) as s:
        s.add_box((0.06, 0.06, 0.12), name="box")
        yield s


def test_the_built_in_tasks_are_registered_in_order():
    assert task_names() == BUILT_IN
    assert [get_task(n).name for n in BUILT_IN] == BUILT_IN
    assert get_task(None) is LIFT_AND_HOLD
    assert [needs_shelf(t) for t in (None, *BUILT_IN)] == [False, False, False, True]
    # the built-in tasks read their settings from the scene's TrialConfig (its old fields)
    cfg = TrialConfig(pour_angle=1.0, max_pour_slip=0.2, shake_amplitude=0.03, store_speed=0.5)
    assert get_task("pour").config(cfg) == PourConfig(1.0, 1.0, 0.25, 0.2)
    assert get_task("shake").config(cfg).amplitude == 0.03
    assert get_task("store").config(cfg).speed == 0.5
    assert get_task("pour").config(TrialConfig()).angle == TrialConfig().pour_angle
    assert LIFT_AND_HOLD.hold_tolerance(cfg) == cfg.hold_tolerance
    assert get_task("shake").hold_tolerance(cfg) == 0.0  # a task simulates the whole hold


def test_a_registered_task_runs_in_a_real_scene(scene, lift_high):
    assert task_names() == [*BUILT_IN, "lift_high"]
    assert get_task("lift_high") is lift_high
    pose = side_grasp(scene, scene.body("box"))
    result = scene.trial(pose, task="lift_high")
    assert result.success and result.stage == "done" and result.task == "lift_high"
    assert result.task_ok and result.contacts[0] > 0 and result.contacts[1] > 0
    plain = scene.trial(pose)
    assert plain.success and result.sim_time > plain.sim_time  # the task's 0.5 s and a full hold
    assert result.slip is not None and result.slip < 0.01
    np.testing.assert_allclose(result.lift_height, 0.15, atol=0.01)
    assert scene.trial(pose, task="lift_high") == result  # deterministic like the built-in ones
    # its config: an instance with its own settings; a failed motion reports the task's name
    register_task(LiftHigh(LiftHighConfig(min_bottom=0.5)), replace=True)
    failed = scene.trial(pose, task="lift_high")
    assert not failed.success and failed.stage == "lift_high" and failed.held
    # jobs and the CLI's check know it too
    job = TrialJob(ObjectSpec.box((0.06, 0.06, 0.12)), pose, "lift_high")
    assert job.task == "lift_high" and not job.scene.shelf


def test_a_task_that_needs_a_shelf(scene):
    register_task(ShelfWave())
    try:
        pose = side_grasp(scene, scene.body("box"))
        with pytest.raises(ValidationError, match="the shelf_wave task needs a shelf"):
            scene.trial(pose, task="shelf_wave")
        job = TrialJob(ObjectSpec.box((0.06, 0.06, 0.12)), pose, "shelf_wave")
        assert job.scene.shelf  # switched on, as for store
        assert needs_shelf("shelf_wave")
    finally:
        unregister_task("shelf_wave")


def test_unknown_tasks_raise_a_validation_error_naming_the_registered_ones(scene, lift_high):
    pose = side_grasp(scene, scene.body("box"))
    message = r"unknown task 'juggle'; trials know \('pour', 'shake', 'store', 'lift_high'\)"
    for call in (
        lambda: get_task("juggle"),
        lambda: scene.trial(pose, task="juggle"),
        lambda: TrialJob(ObjectSpec.box((0.06, 0.06, 0.12)), pose, "juggle"),
        lambda: needs_shelf("juggle"),
    ):
        with pytest.raises(ValidationError, match=message):
            call()
    for bad in (3, ["pour"], ""):
        with pytest.raises(ValidationError, match="unknown task"):
            get_task(bad)
    with pytest.raises(ValidationError, match="'juggle' is not one"):
        executable(None, "carton", "juggle")  # checked before the knowledge base is read


def test_registry_errors():
    with pytest.raises(ValidationError, match="already registered"):
        register_task(get_task("pour").__class__())
    with pytest.raises(ValidationError, match="takes a SimTask"):
        register_task("pour")

    class Nameless(SimTask):
        pass

    with pytest.raises(ValidationError, match="non-empty string"):
        register_task(Nameless())
    with pytest.raises(ValidationError, match="takes a LiftHighConfig config"):
        LiftHigh(config=PourConfig(1.0, 1.0, 0.0, 0.1))
    with pytest.raises(ValidationError, match="unknown task 'wave'"):
        unregister_task("wave")
    with pytest.raises(NotImplementedError):
        Nameless().run(None)
    assert task_names() == BUILT_IN  # nothing above registered anything


def test_unregistering_restores_the_registry():
    before = task_names()
    pour = get_task("pour")
    task = register_task(LiftHigh())
    assert task_names() == [*before, "lift_high"]
    assert unregister_task("lift_high") is task
    assert task_names() == before
    with pytest.raises(ValidationError, match="unknown task 'lift_high'"):
        get_task("lift_high")
    # replacing a built-in and putting it back leaves it as it was
    other = register_task(type(pour)(), replace=True)
    assert get_task("pour") is other
    register_task(pour, replace=True)
    assert get_task("pour") is pour and task_names() == before
