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
5. The task's motion: ``pour`` tilts the hand by ``pour_angle`` and back, about the horizontal axis
   perpendicular to its closing axis (a wrist roll for a side grasp),
   ``shake`` moves it up and down by ``shake_amplitude`` at ``shake_frequency`` for
   ``shake_duration``, ``store`` carries the object over the shelf, lowers it onto the board and
   releases it.

Success: the object is still between the fingers at the end (both fingers touch it and nothing else
holds it up), and for ``pour`` it has not turned in the hand by more than ``max_pour_slip``; for
``store`` it rests on the shelf. ``stage`` names where a trial failed, ``"done"`` when it succeeded.
Physics is deterministic, so the same scene, grasp, task and seed give the same :class:`TrialResult`.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import SimulationError, ValidationError
from gxprob.geometry import se3
from gxprob.grasp import Grasp, as_grasp
from gxprob.sim.approach import APPROACH_REST, approach_motion, swept_clear
from gxprob.sim.config import GraspNoise
from gxprob.sim.gripper import HOLD_FORCE
from gxprob.sim.hold import hold
from gxprob.sim.result import TASKS, TrialResult, nested
from gxprob.sim.scene import SHELF_CENTRE, SHELF_SIZE, TIME_STEP

if TYPE_CHECKING:
    from gxprob.sim.config import TrialConfig
    from gxprob.sim.scene import Scene

__all__ = ["run_trial"]

log = logging.getLogger(__name__)


def _min_jerk(n: int) -> NDArray[np.float64]:
    """(n,) smooth profile from 0 (exclusive) to 1 (inclusive)."""
    s = np.arange(1, n + 1, dtype=np.float64) / n
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def _steps(seconds: float) -> int:
    return max(1, round(seconds / TIME_STEP))


class _Run:
    """The state of one trial in progress."""

    def __init__(self, scene: Scene, obj: int, cfg: TrialConfig) -> None:
        self.scene, self.obj, self.cfg = scene, obj, cfg
        self.c = scene.client
        self.grip = scene.gripper
        self.n_steps = 0
        self.target = scene.gripper.pose()

    def follow(self, poses: ArrayLike) -> None:
        """Step once per pose (n, 4, 4) with the hand's target moved there (grasp frame, world)."""
        T = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        pos, quat = se3.pos_quat_from_matrix(T, check=False)  # batched: no scipy call per step
        p, cid, constraint = self.c.p, self.c.id, self.grip.constraint
        force = HOLD_FORCE
        for k in range(len(T)):
            p.changeConstraint(
                constraint,
                jointChildPivot=pos[k].tolist(),
                jointChildFrameOrientation=quat[k].tolist(),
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
    task : {"pour", "shake", "store"} or None
        The motion after lift and hold; None stops after the hold.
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
        Opening wider than the stroke, an unknown task, an ambiguous target, ``store`` without a shelf.
    SimulationError
        The scene is closed. A failure of PyBullet during the trial is not raised: it becomes a
        result with ``stage == "error"``.
    """
    if not scene.client.connected:
        raise SimulationError("this scene is closed; build a new Scene to run trials")
    g = as_grasp(grasp, gripper=scene.spec)  # a bare pose opens to this hand's stroke
    spec = scene.spec
    if g.width > spec.stroke + 1e-9:
        raise ValidationError(
            f"grasp width {g.width:.4f} m is wider than the gripper stroke {spec.stroke:.4f} m; "
            f"open at most {spec.stroke} m"
        )
    if task is not None and task not in TASKS:
        raise ValidationError(
            f"unknown task {task!r}; trials know {TASKS} (or None for lift and hold)"
        )
    if task == "store" and scene.shelf_top is None:
        raise ValidationError(
            "the store task needs a shelf: build the scene with Scene(..., shelf=True)"
        )
    if noise is not None and not isinstance(noise, GraspNoise):
        raise ValidationError(f"noise must be a GraspNoise or None, got {type(noise).__name__}")
    seed = scene.seed if seed is None else int(seed)
    obj, name = _resolve_target(scene, target)
    try:
        return _execute(scene, g, task, obj, name, seed, noise)
    except (SimulationError, scene.client.p.error) as exc:
        log.warning("trial on %r failed in the simulator: %s", name, exc)
        return TrialResult.failure(g, task, name, seed, str(exc))


def _execute(
    scene: Scene,
    g: Grasp,
    task: str | None,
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
    base = {
        "success": False,
        "task": task,
        "object_name": name,
        "seed": seed,
        "grasp": nested(g.pose),
        "width": g.width,
        "executed": nested(pose),
    }
    # the approach's steps: the hand's move, then a pause for it to come to rest
    approach_steps = _steps(cfg.pregrasp_distance / cfg.approach_speed) + _steps(0.02)
    motion = approach_motion(scene, approach_steps) if cfg.kinematic_approach else None
    scene.reset()
    hit = sorted(set(_collisions(scene, pre, g.width, cfg.collision_tolerance)))
    hit = sorted(set(hit) | set(_collisions(scene, pose, g.width, cfg.collision_tolerance)))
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

    # approach: kinematic when the hand meets nothing on its way and no object moves meanwhile
    # (the physics of a free path), else simulated, so that whatever it pushes moves as it would
    if (
        motion is not None
        and max(motion.values()) <= APPROACH_REST
        and swept_clear(scene, pre, pose, cfg.approach_clearance, motion)
    ):
        scene.gripper.teleport(pose, g.width)
        run.target = pose.copy()
        info["approach_kinematic"] = approach_steps * TIME_STEP  # not simulated, as hold_predicted
    else:
        scene.gripper.teleport(pre, g.width)
        run.translate(pose[:3, 3] - pre[:3, 3], cfg.pregrasp_distance / cfg.approach_speed)
        run.wait(0.02)
        if np.linalg.norm(scene.gripper.pose()[:3, 3] - pose[:3, 3]) > cfg.track_tolerance:
            return result("approach")
    # close until the fingers stop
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
    opening = scene.gripper.opening()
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
    tolerance = cfg.hold_tolerance if task is None else 0.0
    predicted = hold(scene, obj, cfg.hold_time, tolerance, run.step, run.object_in_hand)
    if predicted > 0.0:
        info["hold_predicted"] = predicted
    lift = float(scene.pose(obj)[2, 3] - start_z)
    if not run.held():
        return result("hold", opening=opening, lift_height=lift, **slip())
    measured = {"opening": opening, "lift_height": lift}
    if task == "pour":
        _pour(run)
        s = slip()
        ok = run.held() and s["slip_angle"] <= cfg.max_pour_slip
        return result("done" if ok else "pour", ok, **measured, **s)
    if task == "shake":
        _shake(run)
        ok = run.held()
        return result("done" if ok else "shake", ok, **measured, **slip())
    if task == "store":
        _carry_to_shelf(run)
        s = slip()
        _release(run)
        ok = _on_shelf(scene, obj)
        return result("done" if ok else "store", ok, **measured, **s)
    return result("done", True, **measured, **slip())


def _pour(run: _Run) -> None:
    cfg = run.cfg
    start = run.target.copy()
    n = _steps(cfg.pour_time)
    angles = cfg.pour_angle * _min_jerk(n)
    # the wrist turns about the horizontal axis perpendicular to the closing axis (a side grasp
    # rolls about its approach, a top grasp tips about its y axis), as a hand pours: the pads
    # then resist the object's weight as a couple across the opening, not by torsional friction
    R0 = start[:3, :3]
    axis = np.cross(R0[:, 0], [0.0, 0.0, 1.0])
    if np.linalg.norm(axis) < 1e-6:  # a vertical closing axis: turn about the approach
        axis = R0[:, 2]
    local = R0.T @ (axis / np.linalg.norm(axis))
    # (n, 3, 3) rotations about that axis, applied in the grasp frame
    R = se3.rotation_about_axis(local, angles)
    tilt = np.repeat(start[None], n, axis=0)
    tilt[:, :3, :3] = start[:3, :3] @ R
    run.follow(tilt)
    run.wait(cfg.pour_pause)
    run.follow(np.concatenate([tilt[::-1][1:], start[None]]))


def _shake(run: _Run) -> None:
    cfg = run.cfg
    start = run.target.copy()
    n = _steps(cfg.shake_duration)
    t = np.arange(1, n + 1) * TIME_STEP
    dz = cfg.shake_amplitude * np.sin(2.0 * np.pi * cfg.shake_frequency * t)
    poses = np.repeat(start[None], n, axis=0)
    poses[:, 2, 3] += dz
    run.follow(np.concatenate([poses, start[None]]))


def _carry_to_shelf(run: _Run) -> None:
    """Carry the object over the shelf and lower it to just above the board."""
    scene, cfg = run.scene, run.cfg
    assert scene.shelf_top is not None
    lo, hi = scene.aabb(run.obj)
    centre = (lo + hi) / 2.0
    clearance = scene.shelf_top + 0.02 - lo[2]
    if clearance > 0.0:
        run.translate((0.0, 0.0, clearance), clearance / cfg.store_speed + 0.1)
    delta = np.array([SHELF_CENTRE[0] - centre[0], SHELF_CENTRE[1] - centre[1], 0.0])
    run.translate(delta, float(np.linalg.norm(delta)) / cfg.store_speed + 0.1)
    # the gap to the board from the collision shapes: a mesh's AABB can be centimetres too large
    gap = [pt[8] for pt in scene.client.call("getClosestPoints", run.obj, _shelf(scene), 0.5)]
    drop = (min(gap) if gap else scene.aabb(run.obj)[0, 2] - scene.shelf_top) - 0.005
    run.translate((0.0, 0.0, -drop), abs(drop) / cfg.store_speed + 0.1)


def _release(run: _Run) -> None:
    """Open the fingers, back off along the approach and up, and let the object settle."""
    scene, cfg = run.scene, run.cfg
    scene.gripper.open()
    run.wait(cfg.release_time)
    back = -cfg.pregrasp_distance * run.target[:3, 2] + np.array([0.0, 0.0, 0.05])
    run.translate(back, 0.3)
    run.wait(cfg.store_settle)


def _on_shelf(scene: Scene, obj: int) -> bool:
    """The object rests on the shelf board, inside its footprint, touching nothing but the shelf."""
    assert scene.shelf_top is not None
    lo, hi = scene.aabb(obj)
    centre = (lo + hi) / 2.0
    half = np.asarray(SHELF_SIZE) / 2.0
    inside = bool(np.all(np.abs(centre[:2] - np.asarray(SHELF_CENTRE)) <= half))
    # resting on the board: it touches the shelf only on its top face (contact heights, not the
    # AABB, which a convex decomposition can inflate by centimetres)
    contacts = scene.client.call("getContactPoints", obj, _shelf(scene))
    touching = bool(contacts)
    resting = touching and all(abs(pt[6][2] - scene.shelf_top) < 0.005 for pt in contacts)
    free = not scene.gripper.finger_contacts(obj)[0] and not scene.gripper.finger_contacts(obj)[1]
    return inside and resting and touching and free


def _shelf(scene: Scene) -> int:
    return scene.fixtures["shelf"].body
