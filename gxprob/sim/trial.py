"""Grasp trials: approach, close, lift, hold and a task's motion, with a typed, serialisable result.

A trial (:func:`run_trial`, or :meth:`Scene.trial <gxprob.sim.scene.Scene.trial>`) goes through the
stages of :data:`~gxprob.sim.result.STAGES`:

1. ``collision``: the hand, opened to the grasp width, is placed at the pre-grasp (``pregrasp_distance``
   back along the approach) and at the grasp; if it penetrates anything by more than
   ``collision_tolerance`` the trial is rejected before any motion.
2. ``approach``: the hand moves from the pre-grasp to the grasp at ``approach_speed``. When its swept
   path stays further than ``approach_clearance`` from every body (checked with the distance's
   Lipschitz bound between poses spaced by half the thinnest finger dimension) and no object moves
   by more than :data:`~gxprob.sim.approach.APPROACH_REST` on its own over the approach's time (simulated once per saved
   world), the hand is put at the grasp instead (``kinematic_approach``): a free path touches
   nothing, so this skips its 53 steps and closes on the saved world, which they would have moved
   by less than :data:`~gxprob.sim.approach.APPROACH_REST`; ``info["approach_kinematic"]`` is the time not simulated,
   left out of ``sim_time``. Otherwise the approach is simulated, and whatever the hand meets
   moves as it would.
3. ``close``: both fingers close under velocity control, each with force at most the spec's
   ``max_force`` (or ``grip_force``); they must end up touching the object from both sides.
4. ``lift`` ``lift_height`` up, then ``hold`` for ``hold_time``; without a task the hold may end
   as soon as the rest of it cannot change the outcome (:mod:`gxprob.sim.hold`).
5. The task's motion, from the task registry (:mod:`gxprob.sim.tasks`): ``pour`` tilts the hand by
   ``pour_angle`` and back, about the horizontal axis perpendicular to its closing axis (a wrist
   roll for a side grasp), ``shake`` moves it up and down by ``shake_amplitude`` at
   ``shake_frequency`` for ``shake_duration``, ``store`` carries the object over the shelf, lowers
   it onto the board and releases it.

Success is the task's test (:meth:`SimTask.succeeded <gxprob.sim.tasks.SimTask.succeeded>`): the
object is still between the fingers at the end (both fingers touch it and nothing else holds it up),
and for ``pour`` it has not turned in the hand by more than ``max_pour_slip``; for ``store`` it rests
on the shelf. ``stage`` names where a trial failed (the task's name when its motion failed),
``"done"`` when it succeeded.
Physics is deterministic, so the same scene, grasp, task and seed give the same :class:`TrialResult`.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob._validate import seed_value
from gxprob.errors import GxprobError, PoseError, SimulationError, ValidationError
from gxprob.geometry import se3
from gxprob.grasp import PROVENANCE, Grasp, as_grasp
from gxprob.sim.approach import APPROACH_REST, approach_motion, swept_clear
from gxprob.sim.config import GraspNoise
from gxprob.sim.gripper import HOLD_FORCE
from gxprob.sim.hold import hold
from gxprob.sim.result import TrialResult, nested
from gxprob.sim.scene import TIME_STEP
from gxprob.sim.tasks import SimTask, get_task
from gxprob.sim.tasks.motion import min_jerk as _min_jerk
from gxprob.sim.tasks.motion import steps as _steps

if TYPE_CHECKING:
    from gxprob.sim.config import TrialConfig
    from gxprob.sim.scene import Scene

__all__ = ["run_trial"]

log = logging.getLogger(__name__)


class _Run:
    """The state of one trial in progress (the :class:`~gxprob.sim.tasks.TrialContext` of a task)."""

    def __init__(self, scene: Scene, obj: int, cfg: TrialConfig) -> None:
        self.scene, self.obj, self.cfg = scene, obj, cfg
        self.c = scene.client
        self.grip = scene.gripper
        self.n_steps = 0
        self.target = scene.gripper.pose()
        # the object's slip in the hand since the fingers closed, bound then (in _execute)
        self.slip: Callable[[], dict[str, float]] = dict

    def follow(self, poses: ArrayLike) -> None:
        """Step once per pose (n, 4, 4) with the hand's target moved there (grasp frame, world)."""
        T = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        R = T[:, :3, :3]
        if np.array_equal(R, np.broadcast_to(R[:1], R.shape)):  # a translation: one rotation
            pos = T[:, :3, 3]
            # the hand's cache of converted rotations: a trial's moves keep its grasp's rotation
            quat = np.broadcast_to(self.grip.quaternion(R[0]), (len(T), 4))
        else:
            pos, quat = se3.pos_quat_from_matrix(T, check=False)  # batched: no scipy call per step
        p, cid, constraint = self.c.p, self.c.id, self.grip.constraint
        force = HOLD_FORCE
        pivots, frames = pos.tolist(), quat.tolist()
        for k in range(len(T)):
            p.changeConstraint(
                constraint,
                jointChildPivot=pivots[k],
                jointChildFrameOrientation=frames[k],
                maxForce=force,
                physicsClientId=cid,
            )
            p.stepSimulation(physicsClientId=cid)
        self.n_steps += len(T)
        self.target = T[-1].copy()

    def wait(self, seconds: float) -> None:
        self.step(_steps(seconds))

    def step(self, n: int) -> None:
        """Simulate ``n`` steps with the hand's target where it is."""
        p, cid = self.c.p, self.c.id
        for _ in range(n):
            p.stepSimulation(physicsClientId=cid)
        self.n_steps += n

    def translate(self, delta: ArrayLike, seconds: float) -> None:
        """Move the hand by ``delta`` (3,) (m) in ``seconds`` along a minimum-jerk profile."""
        s = _min_jerk(_steps(seconds))
        poses = np.repeat(self.target[None], len(s), axis=0)
        poses[:, :3, 3] += s[:, None] * np.asarray(delta, dtype=np.float64)
        self.follow(poses)

    def held(self) -> bool:
        left, right = self.grip.finger_contacts(self.obj)
        if left == 0 or right == 0:
            return False
        return not any(
            self.c.call("getContactPoints", self.obj, s) for s in self.scene.static_bodies
        )

    def object_in_hand(self) -> NDArray[np.float64]:
        return se3.invert(self.grip.pose(), check=False) @ self.scene.pose(self.obj)


def _collisions(
    scene: Scene, pose: NDArray[np.float64], width: float, tolerance: float
) -> list[str]:
    scene.gripper.teleport(pose, width)
    c = scene.client
    hit = []
    bodies = {
        **{f.name: f.body for f in scene.fixtures.values()},
        **{o.name: o.body for o in scene.objects.values()},
    }
    for name, body in bodies.items():
        points = c.call("getClosestPoints", scene.gripper.body, body, 0.0)
        if any(pt[8] < -tolerance for pt in points):
            hit.append(name)
    return hit


def _rejected(
    scene: Scene,
    pre: NDArray[np.float64],
    pose: NDArray[np.float64],
    width: float,
    tolerance: float,
) -> list[str]:
    """Bodies the open hand penetrates at the pre-grasp or the grasp (sorted), in the saved world."""
    scene.reset()
    hit = sorted(set(_collisions(scene, pre, width, tolerance)))
    return sorted(set(hit) | set(_collisions(scene, pose, width, tolerance)))


def _resolve_target(scene: Scene, target: str | int | None) -> tuple[int, str]:
    if target is None:
        if len(scene.objects) != 1:
            raise ValidationError(
                f"the scene holds {len(scene.objects)} objects {sorted(scene.objects)}; "
                "say which one the trial grasps with target=<name>"
            )
        obj = next(iter(scene.objects.values()))
        return obj.body, obj.name
    if isinstance(target, str):
        return scene.body(target), target
    name = scene.name_of(int(target))
    if name is None:
        raise ValidationError(
            f"body {target} is not an object of the scene {sorted(scene.objects)}"
        )
    return int(target), name


def run_trial(
    scene: Scene,
    grasp: Grasp | ArrayLike,
    task: str | None = None,
    *,
    target: str | int | None = None,
    seed: int | None = None,
    noise: GraspNoise | None = None,
) -> TrialResult:
    """Run one grasp trial in ``scene`` (see the module docstring for the stages).

    Parameters
    ----------
    scene : Scene
    grasp : Grasp or (4, 4) array_like
        Grasp pose in the world frame (a bare pose opens the hand to the full stroke).
    task : str or None
        The motion after lift and hold, a registered task (:func:`gxprob.sim.tasks.task_names`:
        ``"pour"``, ``"shake"``, ``"store"``); None stops after the hold.
    target : str or int, optional
        Name or body id of the grasped object; needed when the scene holds several.
    seed : int, optional
        Seed of the execution noise; the scene's seed by default.
    noise : GraspNoise, optional
        Execution noise; none by default.

    Returns
    -------
    TrialResult

    Raises
    ------
    PoseError
        The pose has NaN, is not a rotation or has a bad shape.
    ValidationError
        Opening wider than the stroke, an unknown task, an ambiguous target, a task whose scene
        needs are not met (``store`` without a shelf).
    SimulationError
        The scene is closed. A failure of PyBullet during the trial is not raised: it becomes a
        result with ``stage == "error"``.
    """
    if not scene.client.connected:
        raise SimulationError("this scene is closed; build a new Scene to run trials")
    try:
        g = as_grasp(grasp, gripper=scene.spec)  # a bare pose opens to this hand's stroke
    except GxprobError:
        raise
    except (TypeError, ValueError) as exc:  # not numbers: the Grasp checks the rest
        raise PoseError(f"a trial's grasp is a Grasp or a (4, 4) pose, got {grasp!r}") from exc
    spec = scene.spec
    if g.width > spec.stroke + 1e-9:
        raise ValidationError(
            f"grasp width {g.width:.4f} m is wider than the gripper stroke {spec.stroke:.4f} m; "
            f"open at most {spec.stroke} m"
        )
    sim_task = get_task(task)
    sim_task.check_scene(scene)
    if noise is not None and not isinstance(noise, GraspNoise):
        raise ValidationError(f"noise must be a GraspNoise or None, got {type(noise).__name__}")
    seed = scene.seed if seed is None else seed_value(seed)
    obj, name = _resolve_target(scene, target)
    try:
        result = _execute(scene, g, task, sim_task, obj, name, seed, noise)
    except (SimulationError, scene.client.p.error) as exc:
        log.warning("trial on %r failed in the simulator: %s", name, exc)
        result = TrialResult.failure(g, task, name, seed, str(exc))
    provenance = g.info.get(PROVENANCE)
    if provenance is None:
        return result
    # a planned grasp's provenance goes with its outcome, so that record_trial can attribute it
    return dataclasses.replace(result, info={**result.info, PROVENANCE: copy.deepcopy(provenance)})


def _execute(
    scene: Scene,
    g: Grasp,
    task: str | None,
    sim_task: SimTask,
    obj: int,
    name: str,
    seed: int,
    noise: GraspNoise | None,
) -> TrialResult:
    cfg = scene.config
    pose = g.pose if noise is None else noise.apply(np.array(g.pose), seed)
    approach = pose[:3, 2]
    pre = pose.copy()
    pre[:3, 3] = pose[:3, 3] - cfg.pregrasp_distance * approach
    base = {"success": False, "task": task, "object_name": name, "seed": seed}
    base.update(grasp=nested(g.pose), width=g.width, executed=nested(pose))
    # the approach's steps: the hand's move, then a pause for it to come to rest
    approach_steps = _steps(cfg.pregrasp_distance / cfg.approach_speed) + _steps(0.02)
    motion = approach_motion(scene, approach_steps) if cfg.kinematic_approach else None
    hit = _rejected(scene, pre, pose, g.width, cfg.collision_tolerance)
    if hit:
        scene.reset()
        return TrialResult(stage="collision", collisions=tuple(hit), **base)
    scene.gripper.teleport(pre, g.width)
    run = _Run(scene, obj, cfg)
    start_z = scene.pose(obj)[2, 3]
    info: dict[str, float] = {}  # the parts of the trial's time (s) not simulated

    def result(stage: str, success: bool = False, **extra: Any) -> TrialResult:
        contacts = scene.gripper.finger_contacts(obj)
        return TrialResult(
            **{**base, "success": success},
            stage=stage,
            contacts=contacts,
            sim_time=run.n_steps * TIME_STEP,
            info=dict(info),
            **extra,
        )

    if not _approach(run, pre, g, pose, motion, approach_steps, info):
        return result("approach")
    opening = _close(run)
    left, right = scene.gripper.finger_contacts(obj)
    if left == 0 or right == 0 or opening < 1e-3:
        return result("close", opening=opening)
    in_hand = run.object_in_hand()

    def slip() -> dict[str, float]:
        now = run.object_in_hand()
        rel = se3.invert(in_hand, check=False) @ now
        return {
            "slip": float(np.linalg.norm(now[:3, 3] - in_hand[:3, 3])),
            "slip_angle": float(se3.rotation_angle(np.trace(rel[:3, :3]))),
        }

    # lift and hold
    run.translate((0.0, 0.0, cfg.lift_height), cfg.lift_time)
    if not run.held():
        return result("lift", opening=opening, **slip())
    # a lift-and-hold trial may end its hold once the rest of it cannot change the outcome (hold.py)
    tolerance = sim_task.hold_tolerance(cfg)
    predicted = hold(scene, obj, cfg.hold_time, tolerance, run.step, run.object_in_hand)
    if predicted > 0.0:
        info["hold_predicted"] = predicted
    lift = float(scene.pose(obj)[2, 3] - start_z)
    if not run.held():
        return result("hold", opening=opening, lift_height=lift, **slip())
    measured = {"opening": opening, "lift_height": lift}
    # the task's motion and success test (gxprob.sim.tasks); its stage names a failed motion
    run.slip = slip
    s = sim_task.run(run)
    ok = sim_task.succeeded(run, s)
    return result("done" if ok else sim_task.stage, ok, **measured, **s)


def _approach(
    run: _Run,
    pre: NDArray[np.float64],
    g: Grasp,
    pose: NDArray[np.float64],
    motion: dict[int, float] | None,
    approach_steps: int,
    info: dict[str, float],
) -> bool:
    """Move the hand from the pre-grasp ``pre`` to the grasp ``pose`` (both (4, 4)); False when it
    ends further than ``track_tolerance`` from it.

    Kinematic when the hand meets nothing on its way and no object moves meanwhile (the physics of
    a free path), else simulated, so that whatever it pushes moves as it would.
    """
    scene, cfg = run.scene, run.cfg
    if (
        motion is not None
        and max(motion.values()) <= APPROACH_REST
        and swept_clear(scene, pre, pose, cfg.approach_clearance, motion)
    ):
        scene.gripper.teleport(pose, g.width)
        run.target = pose.copy()
        info["approach_kinematic"] = approach_steps * TIME_STEP  # not simulated, as hold_predicted
        return True
    scene.gripper.teleport(pre, g.width)
    run.translate(pose[:3, 3] - pre[:3, 3], cfg.pregrasp_distance / cfg.approach_speed)
    run.wait(0.02)
    return not np.linalg.norm(scene.gripper.pose()[:3, 3] - pose[:3, 3]) > cfg.track_tolerance


def _close(run: _Run) -> float:
    """Close the fingers until they stop, let them settle; the opening (m) then."""
    scene, cfg = run.scene, run.cfg
    scene.gripper.close(cfg.grip_force)
    last, still = scene.gripper.opening(), 0
    for _ in range(_steps(cfg.close_timeout)):
        run.wait(TIME_STEP)
        now = scene.gripper.opening()
        still = still + 1 if abs(now - last) < 1e-5 else 0
        last = now
        if still >= 6:
            break
    run.wait(cfg.settle_time)
    return scene.gripper.opening()
