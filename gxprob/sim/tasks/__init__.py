"""The registry of simulated tasks: what a trial does after lift and hold, and when it succeeded.

Each :class:`SimTask` is one task the trials simulate (:func:`gxprob.sim.trial.run_trial`): its name,
what its scene needs (a shelf), its settings (a frozen config dataclass), its motion
(:meth:`SimTask.run`) and its success test (:meth:`SimTask.succeeded`). The built-in tasks, one module
each, register themselves on first use of the registry: ``pour`` (:mod:`~gxprob.sim.tasks.pour`),
``shake`` (:mod:`~gxprob.sim.tasks.shake`) and ``store`` (:mod:`~gxprob.sim.tasks.store`); a trial
without a task (``task=None``) runs :data:`~gxprob.sim.tasks.lift.LIFT_AND_HOLD`, which is not
registered under a name.

Adding a task is one module that subclasses :class:`SimTask` and calls :func:`register_task` at
import, plus its test (the API page of ``gxprob.sim`` walks through it; the built-in modules show
the pattern).

Examples
--------
>>> from gxprob.sim.tasks import get_task, task_names
>>> task_names()
['pour', 'shake', 'store']
>>> get_task("store").needs_shelf
True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ValidationError

if TYPE_CHECKING:
    from gxprob.sim.config import TrialConfig
    from gxprob.sim.scene import Scene

__all__ = [
    "Measures",
    "NoConfig",
    "SimTask",
    "TrialContext",
    "get_task",
    "needs_shelf",
    "register_task",
    "task_names",
    "unregister_task",
]

#: Measures a task's motion reports (``slip``, ``slip_angle``): fields of the TrialResult.
Measures = dict[str, float]


class TrialContext(Protocol):
    """The trial in progress, as a task's motion sees it (``gxprob.sim.trial._Run``).

    Attributes
    ----------
    scene : Scene
    obj : int
        Body id of the grasped object.
    cfg : TrialConfig
        The scene's trial settings.
    target : (4, 4) float64
        Where the hand is being held (grasp frame, world), updated by every move.
    """

    scene: Scene
    obj: int
    cfg: TrialConfig
    target: NDArray[np.float64]

    def follow(self, poses: ArrayLike) -> None:
        """Step once per pose ``(n, 4, 4)`` with the hand's target moved there."""

    def wait(self, seconds: float) -> None:
        """Simulate ``seconds`` with the hand's target where it is."""

    def step(self, n: int) -> None:
        """Simulate ``n`` steps with the hand's target where it is."""

    def translate(self, delta: ArrayLike, seconds: float) -> None:
        """Move the hand by ``delta`` (3,) (m) in ``seconds`` along a minimum-jerk profile."""

    def held(self) -> bool:
        """Both fingers touch the object and no static body does."""

    def slip(self) -> Measures:
        """The object's displacement and rotation in the hand since the fingers closed."""


@dataclass(frozen=True)
class NoConfig:
    """The settings of a task that has none."""


class SimTask:
    """One simulated task: its name, scene needs, settings, motion and success test.

    Subclasses set :attr:`name` (and :attr:`needs_shelf` when the task needs the shelf), define
    :meth:`run` and :meth:`succeeded`, and, when the task has settings, a frozen dataclass
    :attr:`Config` whose defaults the task uses unless an instance is given ``config=``.

    Parameters
    ----------
    config : Config, optional
        The task's settings; ``Config()`` by default. The built-in tasks read theirs from the
        scene's :class:`~gxprob.sim.config.TrialConfig` instead (its ``pour_*``, ``shake_*`` and
        ``store_*`` fields), see :meth:`config`.
    """

    #: Registry key and the ``task`` of the trials; also the stage a failed motion reports.
    name: ClassVar[str] = ""
    #: The task's scene must have a shelf (``Scene(..., shelf=True)``); a job switches it on.
    needs_shelf: ClassVar[bool] = False
    #: Type of the task's settings (a frozen dataclass).
    Config: ClassVar[type] = NoConfig

    def __init__(self, config: Any | None = None) -> None:
        if config is not None and not isinstance(config, self.Config):
            raise ValidationError(
                f"task {self.name!r} takes a {self.Config.__name__} config, "
                f"got {type(config).__name__}"
            )
        self._config = config

    def __repr__(self) -> str:
        return f"{type(self).__name__}({'' if self._config is None else repr(self._config)})"

    @property
    def stage(self) -> str:
        """The stage a trial reports when this task's motion fails (the task's name)."""
        return self.name

    def config(self, trial: TrialConfig) -> Any:
        """This task's settings in a trial with the settings ``trial``: the instance's config, or
        ``Config()``. A task whose settings live in :class:`~gxprob.sim.config.TrialConfig` (the
        built-in ones) reads them from ``trial`` instead."""
        return self.Config() if self._config is None else self._config

    def hold_tolerance(self, trial: TrialConfig) -> float:
        """How early the hold may end (:mod:`gxprob.sim.hold`); 0: a task simulates all of it."""
        return 0.0

    def check_scene(self, scene: Scene) -> None:
        """Raise ValidationError when ``scene`` lacks what this task needs."""
        if self.needs_shelf and scene.shelf_top is None:
            raise ValidationError(
                f"the {self.name} task needs a shelf: build the scene with Scene(..., shelf=True)"
            )

    def run(self, ctx: TrialContext) -> Measures:
        """Perform the motion with the object held; return the measures of the result (``ctx.slip()``
        where the task measures them)."""
        raise NotImplementedError(f"{type(self).__name__}.run")

    def succeeded(self, ctx: TrialContext, measures: Measures) -> bool:
        """Whether the trial succeeded, tested right after :meth:`run` returned ``measures``."""
        raise NotImplementedError(f"{type(self).__name__}.succeeded")


_REGISTRY: dict[str, SimTask] = {}
_BUILTINS_LOADED = False
#: The built-in tasks, their module's names under gxprob.sim.tasks, in registration order.
_BUILTINS = ("pour", "shake", "store")
_BUILTIN_MODULES = frozenset(f"gxprob.sim.tasks.{m}" for m in _BUILTINS)


def _ensure_builtins() -> None:
    global _BUILTINS_LOADED
    if not _BUILTINS_LOADED:
        _BUILTINS_LOADED = True
        import gxprob.sim.tasks.pour
        import gxprob.sim.tasks.shake
        import gxprob.sim.tasks.store  # noqa: F401  (they register the built-in tasks)

        # the built-in ones first, in their order, whichever module was imported first
        order = [n for n in _BUILTINS if n in _REGISTRY]
        order += [n for n in _REGISTRY if n not in _BUILTINS]
        reordered = {n: _REGISTRY[n] for n in order}
        _REGISTRY.clear()
        _REGISTRY.update(reordered)


def register_task(task: SimTask, *, replace: bool = False) -> SimTask:
    """Add ``task`` to the registry under ``task.name``; a registered name needs ``replace=True``.

    Returns
    -------
    SimTask
        ``task``, so that a module can write ``WAVE = register_task(Wave())``.
    """
    if not isinstance(task, SimTask):
        raise ValidationError(f"register_task takes a SimTask, got {type(task).__name__}")
    if not isinstance(task.name, str) or not task.name:
        raise ValidationError(f"{type(task).__name__}.name must be a non-empty string")
    if type(task).__module__ not in _BUILTIN_MODULES:
        _ensure_builtins()  # built-ins first, so that registration order is stable
    if task.name in _REGISTRY and not replace:
        raise ValidationError(f"task {task.name!r} is already registered; pass replace=True")
    _REGISTRY[task.name] = task
    return task


def unregister_task(name: str) -> SimTask:
    """Remove the task ``name`` from the registry and return it."""
    _ensure_builtins()
    get_task(name)  # raises the usual error for an unknown name
    return _REGISTRY.pop(name)


def get_task(name: str | None) -> SimTask:
    """The task ``name``, or the lift and hold of a trial without task for None.

    Raises
    ------
    ValidationError
        An unknown name; the message lists the registered ones.
    """
    _ensure_builtins()
    if name is None:
        from gxprob.sim.tasks.lift import LIFT_AND_HOLD

        return LIFT_AND_HOLD
    task = _REGISTRY.get(name) if isinstance(name, str) else None
    if task is None:
        raise ValidationError(
            f"unknown task {name!r}; trials know {tuple(_REGISTRY)} (or None for lift and hold)"
        )
    return task


def task_names() -> list[str]:
    """Names of the registered tasks, in registration order."""
    _ensure_builtins()
    return list(_REGISTRY)


def needs_shelf(task: str | None) -> bool:
    """Whether trials of ``task`` need a scene with a shelf (ValidationError for an unknown one)."""
    return get_task(task).needs_shelf
