"""The jobs of an evaluation: one (object, seed[, task]) each, run in a worker, giving one row.

A row is a JSON-serialisable dict (:data:`ROW_FIELDS`): the outcome, its failure category
(:data:`CATEGORIES`), the stage the trial reached and the timings (s) of each step. A job never
raises: an object that does not load is ``skipped`` with the reason, a job that fails otherwise is
an ``error`` with its message (the campaign backends also turn a dead or overrunning worker into an
``error`` row through :meth:`error_result`).

- :class:`DecompositionJob`: the graspability paper's Table 2 protocol on one object: views from
  the camera rig (``pairs`` of opposite cameras), ``decompose`` with the support height known,
  a lift-and-hold trial of the best region's grasp with execution noise.
- :class:`PlannerJob`: the task planner on one (object, task): the simulated camera's view,
  ``kb.plan`` on a knowledge base holding the paper2014 pack (one per worker, in memory: a worker
  never writes to the user's knowledge base), the top plan tried with execution noise; a success
  also needs the plan's fraction within :data:`FRACTION_TOLERANCE` of the task's mode.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gxprob.errors import ValidationError

__all__ = [
    "CATEGORIES",
    "FRACTION_TOLERANCE",
    "ROW_FIELDS",
    "Conditions",
    "DecompositionJob",
    "PlannerJob",
    "category_of",
    "skipped_row",
]

CATEGORIES = (
    "success",
    "no plan",
    "collision on approach",
    "no closure",
    "slip in lift",
    "drop in hold",
    "slip or drop in the task motion",
    "fraction off the task's region",
    "error",
    "skipped",
)
"""The failure categories of a row (``success`` first); ``skipped`` rows are left out of rates."""
FRACTION_TOLERANCE = 0.1
"""A planner success needs the top plan's main-axis fraction within this of the task's mode."""
ROW_FIELDS = (
    "kind", "object", "source", "seed", "task", "pairs", "success", "category", "stage",
    "planned", "ellipse", "fraction", "mode", "probability", "t_capture", "t_plan", "t_trial", "t_total",
    "reason",
)  # fmt: skip
"""The columns of a row, in the order of the CSV."""

_TASK_STAGES = ("hold", "pour", "shake", "store")


def category_of(kind: str, stage: str, success: bool, off_region: bool = False) -> str:
    """The failure category of a trial that reached ``stage`` (``"planning"``: no plan)."""
    if stage == "planning":
        return "no plan"
    if success:
        return "fraction off the task's region" if off_region else "success"
    if stage in ("collision", "approach"):
        return "collision on approach"
    if stage == "close":
        return "no closure"
    if stage == "lift":
        return "slip in lift"
    if stage in _TASK_STAGES:
        return "drop in hold" if kind == "decomposition" else "slip or drop in the task motion"
    return "error"


def _row(kind: str, obj: Any, seed: int, **values: Any) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(ROW_FIELDS)
    row.update(kind=kind, object=obj.name, source=obj.source, seed=int(seed), reason="")
    row.update(values)
    return row


def skipped_row(kind: str, obj: Any, reason: str, seed: int = 0, **values: Any) -> dict[str, Any]:
    """The row of an object that is not evaluated (it does not load, or its set is bad)."""
    return _row(kind, obj, seed, success=False, category="skipped", stage="load", reason=reason,
                **values)  # fmt: skip


def _skipped(kind: str, obj: Any, seed: int, exc: Exception, **values: Any) -> dict[str, Any]:
    return skipped_row(kind, obj, f"{type(exc).__name__}: {exc}", seed, **values)


@dataclass(frozen=True)
class Conditions:
    """The sensing conditions of a job (the sensitivity curves vary them).

    Attributes
    ----------
    depth_noise : float
        The depth noise's standard deviations times this (1: the Kinect model of
        :class:`~gxprob.geometry.camera.DepthNoise`, 0: exact depth; dropout and range stay).
    elevation : float or None
        The cameras' elevation above the object's support (degrees), at their default distance;
        None: the default rigs (the planner's camera about 31 degrees, the decomposition's
        cameras 45 cm up at 65 cm: about 35 degrees).
    """

    depth_noise: float = 1.0
    elevation: float | None = None

    def __post_init__(self) -> None:
        d = self.depth_noise
        if isinstance(d, bool) or not isinstance(d, int | float) or not 0.0 <= d <= 100.0:
            raise ValidationError(f"depth_noise must be a number in [0, 100], got {d!r}")
        e = self.elevation
        if e is not None and (isinstance(e, bool) or not isinstance(e, int | float)
                              or not 0.0 < e <= 85.0):  # fmt: skip
            raise ValidationError(
                f"elevation must be None or in (0, 85] degrees above the support, got {e!r}"
            )

    def camera_noise(self) -> Any:
        """The Kinect model with its standard deviations times ``depth_noise``."""
        from gxprob.geometry.camera import DepthNoise

        base = DepthNoise()
        k = float(self.depth_noise)
        return dataclasses.replace(
            base, sigma_a=k * base.sigma_a, sigma_b=k * base.sigma_b, sigma_c=k * base.sigma_c
        )

    def aim(self, scene: Any) -> None:
        """Set the planner camera's noise and, with an elevation, its pose (same distance)."""
        scene.camera.noise = self.camera_noise()
        if self.elevation is not None:
            z = scene.support_height
            target = np.array([0.0, 0.0, z + 0.06])
            r = math.hypot(0.65, 0.39)  # the default camera's distance to its target
            e = math.radians(float(self.elevation))
            scene.camera.look_at(target + r * np.array([math.cos(e), 0.0, math.sin(e)]), target)

    def rig_height(self, distance: float = 0.65) -> float:
        """The decomposition cameras' height above the support (m) at ``distance``."""
        if self.elevation is None:
            return 0.45
        return distance * math.tan(math.radians(float(self.elevation)))


def _placed(spec: Any, seed: int) -> Any:
    """``spec`` turned about the vertical by a yaw drawn from ``seed`` (0: as given)."""
    from gxprob.knowledge.practice import placement

    return spec if seed == 0 else placement(spec, seed)[0]


@dataclass(frozen=True)
class DecompositionJob:
    """Table 2's protocol on one object (module docstring); ``pairs`` cameras pairs, ``seed`` the
    views' and the trial's noise."""

    obj: Any
    seed: int
    pairs: int
    noise: Any = None
    conditions: Conditions = field(default_factory=Conditions)

    def error_result(self, message: str) -> dict[str, Any]:
        return _row(
            "decomposition", self.obj, self.seed, pairs=self.pairs, success=False,
            category="error", stage="error", reason=message,
        )  # fmt: skip

    def run(self, cache: Any = None) -> dict[str, Any]:
        from gxprob.decomposition.campaign.evaluation import PAST_CLOSING
        from gxprob.decomposition.campaign.objects import capture_views
        from gxprob.decomposition.decompose import decompose
        from gxprob.decomposition.model import DecompositionModel
        from gxprob.errors import GxprobError
        from gxprob.sim.jobs import SceneSpec

        t0 = time.perf_counter()
        spec = SceneSpec()
        scene = spec.build()
        try:
            try:
                body = _placed(self.obj.spec, self.seed).add_to(scene)
            except GxprobError as exc:
                return _skipped("decomposition", self.obj, self.seed, exc, pairs=self.pairs)
            scene.camera.noise = self.conditions.camera_noise()
            cloud = capture_views(
                scene, body, seed=self.seed, pairs=self.pairs, height=self.conditions.rig_height()
            )
            t1 = time.perf_counter()
            d = decompose(
                cloud, DecompositionModel.default(), gripper=spec.gripper,
                support_height=scene.support_height,
            )  # fmt: skip
            t2 = time.perf_counter()
            times = {"t_capture": t1 - t0, "t_plan": t2 - t1}
            if d.is_empty:
                return _row(
                    "decomposition", self.obj, self.seed, pairs=self.pairs, success=False,
                    planned=False, category="no plan", stage="planning", reason=d.reason,
                    t_total=t2 - t0, **times,
                )  # fmt: skip
            r = scene.trial(d.grasp, target=body, seed=self.seed, noise=self.noise)
            t3 = time.perf_counter()
            return _row(
                "decomposition", self.obj, self.seed, pairs=self.pairs, success=bool(r.success),
                planned=True, category=category_of("decomposition", r.stage, bool(r.success)),
                stage=r.stage, probability=float(d.best.probability),
                ellipse=r.stage in PAST_CLOSING, t_trial=t3 - t2, t_total=t3 - t0, **times,
            )  # fmt: skip
        finally:
            scene.close()


_WORKER_KB: dict[str, Any] = {}
"""The in-memory knowledge base of this worker process (the paper2014 pack), built on first use."""


_WORKER_KB_JOBS = 200
"""A worker's knowledge base is opened afresh after this many jobs (each observes a new object)."""


def _worker_kb() -> Any:
    uses = _WORKER_KB.get("uses", 0)
    if "kb" not in _WORKER_KB or uses >= _WORKER_KB_JOBS:
        import gxprob as gx

        if "kb" in _WORKER_KB:
            _WORKER_KB["kb"].close()
        kb = gx.KnowledgeBase.open(":memory:")
        kb.load_pack("paper2014")
        _WORKER_KB.update(kb=kb, uses=0)
    _WORKER_KB["uses"] = _WORKER_KB.get("uses", 0) + 1
    return _WORKER_KB["kb"]


@dataclass(frozen=True)
class PlannerJob:
    """The task planner on one (object, task) (module docstring); ``seed`` seeds the scene, the
    planner and the execution noise."""

    obj: Any
    task: str
    seed: int
    noise: Any = None
    conditions: Conditions = field(default_factory=Conditions)
    options: dict[str, Any] = field(default_factory=dict)

    def error_result(self, message: str) -> dict[str, Any]:
        return _row(
            "planner", self.obj, self.seed, task=self.task, success=False, category="error",
            stage="error", reason=message,
        )  # fmt: skip

    def run(self, cache: Any = None) -> dict[str, Any]:
        from gxprob import sim
        from gxprob.errors import GxprobError, ValidationError
        from gxprob.sim.tasks import needs_shelf

        kb = _worker_kb()
        t0 = time.perf_counter()
        with sim.Scene(seed=self.seed, shelf=needs_shelf(self.task)) as scene:
            try:
                body = _placed(self.obj.spec, self.seed).add_to(scene)
            except GxprobError as exc:
                return _skipped("planner", self.obj, self.seed, exc, task=self.task)
            self.conditions.aim(scene)
            name = f"eval {self.obj.name} {self.task} {self.seed}"
            record = kb.observe(scene.camera.capture(body), name=name)
            mode = float(
                kb.task_constraint(self.task).mode(record.admissible_fractions(kb.gripper))
            )
            t1 = time.perf_counter()
            try:
                plans = kb.plan(record, self.task, k=3, seed=self.seed, **self.options)
            except ValidationError as exc:
                t2 = time.perf_counter()
                return _row(
                    "planner", self.obj, self.seed, task=self.task, success=False, planned=False,
                    category="no plan", stage="planning", mode=mode, reason=str(exc)[:200],
                    t_capture=t1 - t0, t_plan=t2 - t1, t_total=t2 - t0,
                )  # fmt: skip
            t2 = time.perf_counter()
            r = scene.trial(plans[0], task=self.task, seed=self.seed, noise=self.noise)
            t3 = time.perf_counter()
        fraction = float(plans.fractions[0])
        off = not (math.isfinite(mode) and abs(fraction - mode) <= FRACTION_TOLERANCE)
        return _row(
            "planner", self.obj, self.seed, task=self.task, success=bool(r.success) and not off,
            planned=True, category=category_of("planner", r.stage, bool(r.success), off),
            stage=r.stage, fraction=fraction, mode=mode, t_capture=t1 - t0, t_plan=t2 - t1,
            t_trial=t3 - t2, t_total=t3 - t0,
        )  # fmt: skip
