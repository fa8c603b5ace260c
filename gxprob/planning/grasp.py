"""Grasp: one gripper pose in the world frame with its opening width.

The grasp frame: origin midway between the finger pads, +z the approach direction (palm towards
fingertips), +x the closing axis, +y = z x x (see ``docs/architecture.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.constants import DEFAULT_GRIPPER
from gxprob.errors import ValidationError
from gxprob.geometry import se3

__all__ = ["Grasp", "as_grasp"]


@dataclass(frozen=True)
class Grasp:
    """A parallel-jaw grasp.

    Attributes
    ----------
    pose : (4, 4) float64
        Grasp frame in the world frame.
    width : float
        Opening of the fingers before closing (m), at most the gripper stroke.
    score : float
        Planner score (for example f1 * f2), NaN when unscored.
    info : dict
        Free-form provenance (planner, prototype id, fraction, ...), JSON-serialisable.
    """

    pose: NDArray[np.float64]
    width: float = DEFAULT_GRIPPER.stroke
    score: float = float("nan")
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        T = se3.validate_pose(self.pose)
        if T.shape != (4, 4):
            raise ValidationError(f"a Grasp holds one (4, 4) pose, actual shape = {T.shape}")
        T = T.copy()
        T.setflags(write=False)
        object.__setattr__(self, "pose", T)
        width = float(self.width)
        if not np.isfinite(width) or width <= 0.0:
            raise ValidationError(
                f"grasp width must be a positive finite opening in metres, got {width}"
            )
        object.__setattr__(self, "width", width)

    @property
    def position(self) -> NDArray[np.float64]:
        """(3,) grasp centre (m)."""
        return self.pose[:3, 3].copy()

    @property
    def approach(self) -> NDArray[np.float64]:
        """(3,) unit approach direction (the frame's +z)."""
        return self.pose[:3, 2].copy()

    @property
    def closing_axis(self) -> NDArray[np.float64]:
        """(3,) unit closing axis (the frame's +x)."""
        return self.pose[:3, 0].copy()

    @property
    def quaternion(self) -> NDArray[np.float64]:
        """(4,) orientation as an xyzw quaternion."""
        return se3.quat_from_rotation(self.pose[:3, :3])

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {
            "pose": self.pose.tolist(),
            "width": self.width,
            "score": None if np.isnan(self.score) else self.score,
            "info": dict(self.info),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Grasp:
        score = data.get("score")
        return cls(
            pose=np.asarray(data["pose"], dtype=np.float64),
            width=float(data.get("width", DEFAULT_GRIPPER.stroke)),
            score=float("nan") if score is None else float(score),
            info=dict(data.get("info", {})),
        )


def as_grasp(grasp: Grasp | ArrayLike, width: float | None = None) -> Grasp:
    """A :class:`Grasp` from a Grasp or a bare (4, 4) pose (opened to ``width`` or the full stroke)."""
    if isinstance(grasp, Grasp):
        return grasp
    return Grasp(pose=np.asarray(grasp, dtype=np.float64), width=width or DEFAULT_GRIPPER.stroke)
