"""GraspSet: a ranked set of planned grasps (graspnetAPI style: arrays in, Grasp per index)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np
from numpy.typing import NDArray

from gxprob.constants import DEFAULT_GRIPPER
from gxprob.errors import ShapeError, ValidationError
from gxprob.planning.grasp import Grasp

__all__ = ["GraspSet"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GraspSet:
    """Planned grasps, best first.

    Attributes
    ----------
    poses : (k, 4, 4) float64
        Grasp frames in the world frame.
    scores : (k,) float64
        ``f1 * f2`` (``f2`` alone without a task).
    f1, f2 : (k,) float64
        Task and gripper factors (``f1 = 1`` without a task).
    fractions : (k,) float64
        Main-axis fraction g(x, O) of each grasp centre.
    prototypes : (k,) int64
        Prototype id each grasp came from.
    ess : float
        Effective sample size of the final importance-sampling round.
    log_normalizer : float
        Log of the importance-sampling estimate of ``int f1 f2 dx`` (final round).
    width : float
        Opening of the hand for every grasp (m).
    info : dict
        Provenance (task, object, proposals, rounds, timings).
    """

    poses: FloatArray
    scores: FloatArray
    f1: FloatArray
    f2: FloatArray
    fractions: FloatArray
    prototypes: NDArray[np.int64]
    ess: float = float("nan")
    log_normalizer: float = float("nan")
    width: float = DEFAULT_GRIPPER.stroke
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        poses = np.asarray(self.poses, dtype=np.float64).reshape(-1, 4, 4)
        k = poses.shape[0]
        cols: dict[str, Any] = {"poses": poses}
        for name in ("scores", "f1", "f2", "fractions"):
            a = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if a.shape != (k,):
                raise ShapeError(f"expected {name} of shape ({k},), actual shape = {a.shape}")
            cols[name] = a
        ids = np.asarray(self.prototypes, dtype=np.int64).reshape(-1)
        if ids.shape != (k,):
            raise ShapeError(f"expected prototypes of shape ({k},), actual shape = {ids.shape}")
        cols["prototypes"] = ids
        for name, a in cols.items():
            a = a.copy()
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @overload
    def __getitem__(self, index: int) -> Grasp: ...

    @overload
    def __getitem__(self, index: slice | NDArray[Any] | list[int]) -> GraspSet: ...

    def __getitem__(self, index: Any) -> Grasp | GraspSet:
        """An integer gives a :class:`Grasp`; a slice, index array or mask a :class:`GraspSet`."""
        if isinstance(index, int | np.integer) and not isinstance(index, bool):
            i = int(index)
            if not -len(self) <= i < len(self):
                raise IndexError(f"grasp index {i} out of range for {len(self)} grasps")
            return Grasp(
                pose=self.poses[i],
                width=self.width,
                score=float(self.scores[i]),
                info={
                    "f1": float(self.f1[i]),
                    "f2": float(self.f2[i]),
                    "fraction": float(self.fractions[i]),
                    "prototype": int(self.prototypes[i]),
                    **{k: v for k, v in self.info.items() if isinstance(v, str | int | float)},
                },
            )
        if isinstance(index, slice | list | np.ndarray):
            sel = np.arange(len(self))[index]
            info = dict(self.info)
            if "ranking" in info:  # one entry per grasp: select it with them
                info["ranking"] = [info["ranking"][j] for j in sel]
            return GraspSet(
                self.poses[sel],
                self.scores[sel],
                self.f1[sel],
                self.f2[sel],
                self.fractions[sel],
                self.prototypes[sel],
                self.ess,
                self.log_normalizer,
                self.width,
                info,
            )
        raise ValidationError(
            f"index a GraspSet with an int or a slice, got {type(index).__name__}"
        )

    def __iter__(self):  # type: ignore[no-untyped-def]
        return (self[i] for i in range(len(self)))

    @property
    def positions(self) -> FloatArray:
        """``(k, 3)`` grasp centres (m)."""
        return self.poses[:, :3, 3].copy()

    @property
    def approaches(self) -> FloatArray:
        """``(k, 3)`` approach directions."""
        return self.poses[:, :3, 2].copy()

    @property
    def ess_fraction(self) -> float:
        """ESS over the proposals of the final round."""
        n = self.info.get("proposals")
        return float(self.ess) / float(n) if n else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {
            "poses": self.poses.tolist(),
            "scores": self.scores.tolist(),
            "f1": self.f1.tolist(),
            "f2": self.f2.tolist(),
            "fractions": self.fractions.tolist(),
            "prototypes": self.prototypes.tolist(),
            "ess": self.ess,
            "log_normalizer": self.log_normalizer,
            "width": self.width,
            "info": dict(self.info),
        }

    def __repr__(self) -> str:
        best = (
            f", best={self.scores[0]:.3g} at fraction {self.fractions[0]:.2f}" if len(self) else ""
        )
        return f"GraspSet(k={len(self)}, ess={self.ess:.1f}{best})"
