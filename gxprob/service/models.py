"""The JSON bodies the service takes (pydantic models): what FastAPI validates before a handler
runs, so that a malformed body gets a 422 naming the field, and what ``/docs`` shows.

Poses are a position (m) and an xyzw quaternion in the frame ``frame_id``; the knowledge base
holds one frame, the frame its views were given in, which the service calls ``"world"``.
Unknown fields are refused (a mistyped field name is a 422, not silently ignored).
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from gxprob.planning.planner import MAX_PROPOSALS

__all__ = ["WORLD_FRAME", "PlanIn", "PoseIn", "TeachIn", "TrialIn"]

WORLD_FRAME = "world"
"""The frame id of the knowledge base's poses: the frame the views were observed in."""

Finite = Annotated[float, Field(allow_inf_nan=False)]
Name = Annotated[str, Field(min_length=1, max_length=256)]


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class PoseIn(_Body):
    """A grasp pose: the grasp frame's origin and orientation in ``frame_id``."""

    position: Annotated[list[Finite], Field(min_length=3, max_length=3)] = Field(
        description="x, y, z of the grasp centre (m)"
    )
    quaternion_xyzw: Annotated[list[Finite], Field(min_length=4, max_length=4)] = Field(
        description="the orientation as a unit quaternion, xyzw order"
    )
    frame_id: str = Field(
        WORLD_FRAME,
        description="the frame of the pose; only 'world' (the frame of the object's views)",
    )

    @model_validator(mode="after")
    def _world_only(self) -> PoseIn:
        if self.frame_id != WORLD_FRAME:
            raise ValueError(
                f"frame_id {self.frame_id!r}: poses are taken in the frame of the object's views "
                f"({WORLD_FRAME!r}); transform the pose into it first (e.g. with tf2)"
            )
        return self


class TeachIn(_Body):
    """A demonstration: ``object`` used (or not) for ``task``, maybe with where it was grasped."""

    task: Name
    object: Name
    fraction: Annotated[Finite, Field(ge=0.0, le=1.0)] | None = Field(
        None, description="the grasp as a fraction of the main axis, 0 at the bottom"
    )
    pose: PoseIn | None = Field(None, description="the grasp as a pose (instead of a fraction)")
    afforded: bool = Field(True, description="false: the object does NOT afford the task")
    source: Annotated[str, Field(min_length=1, max_length=256)] | None = Field(
        None, description="a unique key: teaching the same key again is a no-op (retries)"
    )

    @model_validator(mode="after")
    def _one_grasp(self) -> TeachIn:
        if self.fraction is not None and self.pose is not None:
            raise ValueError("give the grasp as fraction or as pose, not both")
        if not self.afforded and (self.fraction is not None or self.pose is not None):
            raise ValueError("a negative example (afforded false) carries no fraction or pose")
        return self


class PlanIn(_Body):
    """A planning request: ``k`` grasps on ``object`` for ``task`` (none: the gripper's f2 alone)."""

    object: Name
    task: Name | None = None
    k: Annotated[int, Field(ge=1, le=100)] = 5
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    proposals: Annotated[int, Field(ge=1, le=MAX_PROPOSALS)] = 1024
    budget_ms: Annotated[Finite, Field(gt=0.0)] | None = Field(
        None, description="a time budget (ms): the best grasps found within it"
    )


class TrialIn(_Body):
    """The outcome of a grasp the robot executed (a plan's grasp, or one of its own)."""

    object: Name
    task: Name | None = None
    success: bool
    stage: Annotated[str, Field(min_length=1, max_length=64)] | None = Field(
        None, description="where it failed (close, lift, hold, the task); default done / failed"
    )
    pose: PoseIn | None = Field(None, description="the grasp pose that was executed")
    width: Annotated[Finite, Field(gt=0.0)] | None = Field(None, description="the opening (m)")
    lift_height: Finite | None = Field(None, description="how far the object rose (m)")
    provenance: dict[str, Any] | None = Field(
        None,
        description="the grasp's provenance as /plan returned it: the trial then counts as "
        "evidence for the grasp-success model",
    )
    info: dict[str, Any] | None = Field(None, description="anything else to store (JSON)")
