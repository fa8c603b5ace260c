"""TrialResult: the outcome of one grasp trial, immutable, comparable and JSON-serialisable."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import ValidationError
from gxprob.grasp import Grasp

__all__ = ["STAGES", "TrialResult"]

STAGES = (
    "collision",
    "approach",
    "close",
    "lift",
    "hold",
    "pour",
    "shake",
    "store",
    "done",
    "error",
)
"""The stages of a trial with the built-in tasks; a registered task fails at a stage of its own
name (:mod:`gxprob.sim.tasks`)."""


def __getattr__(name: str) -> object:
    # TASKS (the built-in task names) is the registry's now: gxprob.sim.tasks.task_names()
    if name == "TASKS":
        import warnings

        from gxprob.sim.tasks import task_names

        warnings.warn(
            "gxprob.sim.result.TASKS moved to gxprob.sim.tasks.task_names(); use that (the old "
            "name goes in the next release)",
            DeprecationWarning,
            stacklevel=2,
        )
        return task_names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def nested(pose: NDArray[np.float64]) -> tuple[tuple[float, ...], ...]:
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
    def lifted(self) -> bool:
        """The object came up with the hand (the trial got past the lift)."""
        return self.stage not in ("collision", "approach", "close", "lift", "error")

    @property
    def held(self) -> bool:
        """The object stayed in the hand through the lift and the hold."""
        return self.lifted and self.stage != "hold"

    @property
    def task_ok(self) -> bool | None:
        """The task's motion succeeded; None for a lift-and-hold trial without task."""
        return None if self.task is None else self.success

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
            raise ValidationError(
                f"unknown TrialResult fields {sorted(unknown)}; known: {sorted(known)}"
            )
        d = dict(data)
        d["grasp"] = nested(np.asarray(d["grasp"], dtype=np.float64))
        if d.get("executed") is not None:
            d["executed"] = nested(np.asarray(d["executed"], dtype=np.float64))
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
        return cls(
            False, stage, task, object_name, seed, nested(grasp.pose), grasp.width, error=error
        )
