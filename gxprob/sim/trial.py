"""Grasp trials: approach, close, lift, hold and a task's motion, with a typed, serialisable result.

A trial (:func:`run_trial`, or :meth:`Scene.trial <gxprob.sim.scene.Scene.trial>`) goes through the
stages of :data:`STAGES`:

1. ``collision``: the hand, opened to the grasp width, is placed at the pre-grasp (``pregrasp_distance``
   back along the approach) and at the grasp; if it penetrates anything by more than
   ``collision_tolerance`` the trial is rejected before any motion.
2. ``approach``: the hand moves from the pre-grasp to the grasp at ``approach_speed``.
3. ``close``: both fingers close under velocity control, each with force at most the spec's
   ``max_force`` (or ``grip_force``); they must end up touching the object from both sides.
4. ``lift`` ``lift_height`` up, then ``hold`` for ``hold_time``.
5. The task's motion: ``pour`` tilts the hand by ``pour_angle`` about its closing axis and back,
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
import math
from dataclasses import asdict, dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import SimulationError, ValidationError
from gxprob.geometry import se3
from gxprob.planning.grasp import Grasp, as_grasp
from gxprob.sim.gripper import HOLD_FORCE
from gxprob.sim.scene import SHELF_CENTRE, SHELF_SIZE, TIME_STEP

if TYPE_CHECKING:
    from gxprob.sim.scene import Scene

__all__ = ["STAGES", "TASKS", "GraspNoise", "TrialConfig", "TrialResult", "run_trial"]

log = logging.getLogger(__name__)

TASKS = ("pour", "shake", "store")
STAGES = ("collision", "approach", "close", "lift", "hold", "pour", "shake", "store", "done", "error")


@dataclass(frozen=True)
class TrialConfig:
    """Timings (s), distances (m), angles (rad) and thresholds of a trial.

    Attributes
    ----------
    pregrasp_distance : float
        How far back along the approach the hand starts.
    approach_speed : float
        Speed of the approach (m/s).
    close_timeout : float
        Longest the fingers may take to close.
    settle_time : float
        Pause after the fingers stop, before lifting.
    lift_height, lift_time : float
        Lift distance and its duration (smooth minimum-jerk profile).
    hold_time : float
        Hold still after the lift.
    pour_angle, pour_time, pour_pause : float
        Tilt about the closing axis, the time of each way, the pause at full tilt.
    shake_amplitude, shake_frequency, shake_duration : float
        Vertical oscillation (m, Hz, s).
    store_speed, release_time, store_settle : float
        Carry speed to the shelf (m/s), finger opening time and settling time after release.
    collision_tolerance : float
        Penetration (m) allowed at pre-grasp and grasp before a trial is rejected.
    track_tolerance : float
        Largest distance (m) between the hand and its target at the end of the approach.
    max_pour_slip : float
        Largest rotation (rad) of the object in the hand for a pour to count.
    grip_force : float, optional
        Closing force per finger (N); the gripper spec's ``max_force`` by default.
    """

    pregrasp_distance: float = 0.05
    approach_speed: float = 0.25
    close_timeout: float = 0.6
    settle_time: float = 0.1
    lift_height: float = 0.15
    lift_time: float = 0.5
    hold_time: float = 1.0
    pour_angle: float = math.pi / 2.0
    pour_time: float = 1.0
    pour_pause: float = 0.25
    shake_amplitude: float = 0.05
    shake_frequency: float = 2.0
    shake_duration: float = 2.0
    store_speed: float = 0.3
    release_time: float = 0.3
    store_settle: float = 0.5
    collision_tolerance: float = 0.001
    track_tolerance: float = 0.01
    max_pour_slip: float = math.radians(30.0)
    grip_force: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name == "grip_force":
                continue
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0.0:
                raise ValidationError(f"TrialConfig.{f.name} must be a finite non-negative number, got {value!r}")
        for name in ("approach_speed", "store_speed", "lift_time", "pour_time", "shake_frequency"):
            if getattr(self, name) <= 0.0:
                raise ValidationError(f"TrialConfig.{name} must be positive, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class GraspNoise:
    """Execution noise of a grasp: a uniform offset per axis and a rotation about a random axis.

    Attributes
    ----------
    position : float
        Each world coordinate of the grasp centre moves by U(-position, position) (m).
    rotation : float
        The grasp turns by U(-rotation, rotation) (rad) about an axis uniform on the sphere.
    """

    position: float = 0.003
    rotation: float = math.radians(5.0)

    def __post_init__(self) -> None:
        for name in ("position", "rotation"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v < 0.0:
                raise ValidationError(f"GraspNoise.{name} must be a finite non-negative number, got {v!r}")

    def apply(self, pose: NDArray[np.float64], seed: int | np.random.Generator | None) -> NDArray[np.float64]:
        """A perturbed copy of ``pose`` (4, 4); rotation about the grasp centre."""
        rng = np.random.default_rng(seed)
        offset = rng.uniform(-self.position, self.position, 3)
        axis = rng.standard_normal(3)
        angle = rng.uniform(-self.rotation, self.rotation)
        out = pose.copy()
        out[:3, :3] = se3.rotation_about_axis(axis, np.asarray(angle)) @ pose[:3, :3]
        out[:3, 3] = pose[:3, 3] + offset
        return out


def _nested(pose: NDArray[np.float64]) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(pose))


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one grasp trial (immutable, comparable, JSON-serialisable by :meth:`to_dict`).

    Attributes
    ----------
    success : bool
    stage : str
        Where the trial failed (one of :data:`STAGES`), ``"done"`` on success, ``"error"`` when the
        simulation failed.
    task : str or None
    object_name : str or None
    seed : int or None
        Seed of the execution noise.
    grasp : tuple of 4 tuples of 4 floats
        The requested grasp pose (world frame).
    width : float
        Opening before closing (m).
    executed : tuple of 4 tuples of 4 floats, or None
        The pose actually tried, after execution noise.
    lift_height : float or None
        How far the object rose by the end of the hold (m).
    slip : float or None
        Displacement of the object in the hand from the end of closing to the end (m).
    slip_angle : float or None
        Rotation of the object in the hand over the same span (rad).
    contacts : tuple[int, int]
        Contact points of the left and right finger with the object at the end.
    opening : float or None
        Distance between the finger pads at the end of closing (m).
    collisions : tuple[str, ...]
        Bodies the hand penetrated when the trial was rejected.
    sim_time : float
        Simulated time (s).
    error : str or None
        Message of the simulation failure, for ``stage == "error"``.
    """

    success: bool
    stage: str
    task: str | None
    object_name: str | None
    seed: int | None
    grasp: tuple[tuple[float, ...], ...]
    width: float
    executed: tuple[tuple[float, ...], ...] | None = None
    lift_height: float | None = None
    slip: float | None = None
    slip_angle: float | None = None
    contacts: tuple[int, int] = (0, 0)
    opening: float | None = None
    collisions: tuple[str, ...] = ()
    sim_time: float = 0.0
    error: str | None = None
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def grasp_pose(self) -> NDArray[np.float64]:
        """(4, 4) requested grasp pose."""
        return np.asarray(self.grasp, dtype=np.float64)

    @property
    def rejected(self) -> bool:
        """True when the trial was rejected by the collision check, before any motion."""
        return self.stage == "collision"

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (tuples become lists)."""
        out = asdict(self)
        out["grasp"] = [list(r) for r in self.grasp]
        out["executed"] = None if self.executed is None else [list(r) for r in self.executed]
        out["contacts"] = list(self.contacts)
        out["collisions"] = list(self.collisions)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrialResult:
        """Inverse of :meth:`to_dict`."""
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValidationError(f"unknown TrialResult fields {sorted(unknown)}; known: {sorted(known)}")
        d = dict(data)
        d["grasp"] = _nested(np.asarray(d["grasp"], dtype=np.float64))
        if d.get("executed") is not None:
            d["executed"] = _nested(np.asarray(d["executed"], dtype=np.float64))
        d["contacts"] = tuple(int(v) for v in d.get("contacts", (0, 0)))
        d["collisions"] = tuple(d.get("collisions", ()))
        d["info"] = dict(d.get("info") or {})
        return cls(**d)

    @classmethod
    def failure(
        cls,
        grasp: Grasp,
        task: str | None,
        object_name: str | None,
        seed: int | None,
        error: str,
        stage: str = "error",
    ) -> TrialResult:
        """An error result (the simulation or a worker failed), never a success."""
        return cls(False, stage, task, object_name, seed, _nested(grasp.pose), grasp.width, error=error)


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
        p, cid, n = self.c.p, self.c.id, _steps(seconds)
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
        return not any(self.c.call("getContactPoints", self.obj, s) for s in self.scene.static_bodies)

    def object_in_hand(self) -> NDArray[np.float64]:
        return se3.invert(self.grip.pose(), check=False) @ self.scene.pose(self.obj)


def _collisions(scene: Scene, pose: NDArray[np.float64], width: float, tolerance: float) -> list[str]:
    scene.gripper.teleport(pose, width)
    c = scene.client
    hit = []
    bodies = {**{f.name: f.body for f in scene.fixtures.values()}, **{o.name: o.body for o in scene.objects.values()}}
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
        raise ValidationError(f"body {target} is not an object of the scene {sorted(scene.objects)}")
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
    """
    g = as_grasp(grasp)
    spec = scene.spec
    if g.width > spec.stroke + 1e-9:
        raise ValidationError(
            f"grasp width {g.width:.4f} m is wider than the gripper stroke {spec.stroke:.4f} m; "
            f"open at most {spec.stroke} m"
        )
    if task is not None and task not in TASKS:
        raise ValidationError(f"unknown task {task!r}; trials know {TASKS} (or None for lift and hold)")
    if task == "store" and scene.shelf_top is None:
        raise ValidationError("the store task needs a shelf: build the scene with Scene(..., shelf=True)")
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
    scene.reset()
    pose = g.pose if noise is None else noise.apply(np.array(g.pose), seed)
    approach = pose[:3, 2]
    pre = pose.copy()
    pre[:3, 3] = pose[:3, 3] - cfg.pregrasp_distance * approach
    base = {
        "success": False,
        "task": task,
        "object_name": name,
        "seed": seed,
        "grasp": _nested(g.pose),
        "width": g.width,
        "executed": _nested(pose),
    }
    hit = sorted(set(_collisions(scene, pre, g.width, cfg.collision_tolerance)))
    hit = sorted(set(hit) | set(_collisions(scene, pose, g.width, cfg.collision_tolerance)))
    if hit:
        scene.reset()
        return TrialResult(stage="collision", collisions=tuple(hit), **base)
    scene.gripper.teleport(pre, g.width)
    run = _Run(scene, obj, cfg)
    start_z = scene.pose(obj)[2, 3]

    def result(stage: str, success: bool = False, **extra: Any) -> TrialResult:
        contacts = scene.gripper.finger_contacts(obj)
        return TrialResult(
            **{**base, "success": success},
            stage=stage,
            contacts=contacts,
            sim_time=run.n_steps * TIME_STEP,
            **extra,
        )

    # approach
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
        cos = np.clip((np.trace(rel[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
        return {"slip": float(np.linalg.norm(now[:3, 3] - in_hand[:3, 3])), "slip_angle": float(np.arccos(cos))}

    # lift and hold
    run.translate((0.0, 0.0, cfg.lift_height), cfg.lift_time)
    if not run.held():
        return result("lift", opening=opening, **slip())
    run.wait(cfg.hold_time)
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
    R = se3.rotation_about_axis(np.array([1.0, 0.0, 0.0]), angles)  # (n, 3, 3) about the closing axis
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
    lo, _ = scene.aabb(run.obj)
    drop = lo[2] - (scene.shelf_top + 0.005)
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
    resting = abs(lo[2] - scene.shelf_top) < 0.01
    shelf = scene.fixtures["shelf"].body
    touching = bool(scene.client.call("getContactPoints", obj, shelf))
    free = not scene.gripper.finger_contacts(obj)[0] and not scene.gripper.finger_contacts(obj)[1]
    return inside and resting and touching and free
