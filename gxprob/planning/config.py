"""Settings of the task-grasp planner (:class:`~gxprob.planning.planner.Planner`) and of its object
model (:class:`~gxprob.planning.object_model.ObjectModel`)."""

from __future__ import annotations

import numbers
from dataclasses import dataclass, fields

from gxprob.errors import ValidationError

__all__ = ["PlannerConfig"]


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the planner (lengths in m, angles in rad)."""

    rounds: int = 3
    first_share: float = 0.5  # share of the proposal budget spent on round 0
    sigma_t: float = 0.003  # isotropic kernel; also the tangential sd of the anisotropic one
    sigma_r: float = 0.08  # isotropic kernel; also the sd about the normal of the anisotropic one
    anisotropic: bool = (
        False  # kernel in the contact point frame (Planner.perturb); measured no better
    )
    sigma_normal: float = 0.002  # anisotropic: sd along the surface normal (m)
    sigma_tilt: float = 0.05  # anisotropic: sd of the tilt of the normal (rad)
    shrink: float = 0.5
    temper: float = 1.0  # exponent of the weights when resampling centres (< 1 flattens)
    task_tilt: float = 0.5  # share of round-0 object samples drawn in proportion to f1
    loc_h: float = 0.004
    ori_h: float = 0.3
    spacing: float = 0.005  # voxel of the object density's kernels
    score_points: int = 16  # prototype kernels used by f2
    collision_voxel: float = 0.004  # the cloud the hand must clear, one point per voxel
    hand_clearance: float = 0.002  # palm and outer finger faces must clear that cloud by this
    finger_clearance: float = 0.002  # the open pads' inner faces must clear it by this
    min_hits: int = 3  # cloud points inside the hand that make a collision (one may be noise)
    min_closing_points: int = 8  # completed-cloud points the closing pads must sweep
    friction: float = 0.5  # contact normals within atan(friction) of the closing axis
    antipodal: bool = True  # half the round-0 pool from antipodal pairs of the completed cloud
    nms_distance: float = 0.02
    nms_angle: float = 0.6
    pregrasp: float = 0.05  # the hand must also clear the cloud this far back along the approach
    centre_top: int = 48  # best particles re-centred on the object's axis before the NMS
    max_view_angle: float | None = 1.75  # approach within this of the line of sight (None: any)
    axis_snap: float = 0.17  # a main axis this close to vertical or horizontal is snapped to it
    visibility: bool = True  # drop completed points the camera saw through (.completion)
    sliced: bool = True  # complete slice by slice about each slice's centre (.section)
    robust_draws: int = 8  # f2 of the re-centred particles averaged over this many jittered poses
    robust_t: float = 0.002  # sd of the jitter (m), about that of the trials' GraspNoise
    robust_r: float = 0.05  # sd of the jitter (rad)
    robust_infeasible: float = 1e-3  # weight of a jittered pose that is not feasible
    lever_scale: float = 0.03  # ranking prefers closing axes near the centroid (m; 0: off)
    round_miss: float = 0.004  # on a round section, closing lines this far off the axis rank last
    align_max: float = 0.4  # candidates turn onto the faces they close on by at most this (0: off)
    advance_steps: int = 3  # deeper copies of each candidate ranked beside it ...
    advance_step: float = 0.004  # ... this far apart along the approach (m)
    escalate: int = 2  # doublings of the budget allowed when the top plan misses the task ...
    escalate_f1: float = 2.0  # ... by this many nats of f1 below its best admissible value

    def __post_init__(self) -> None:
        for f in fields(self):  # each number is a real number of its default's kind
            value, default = getattr(self, f.name), f.default
            if isinstance(default, bool) or (value is None and "None" in str(f.type)):
                continue
            kind = numbers.Integral if isinstance(default, int) else numbers.Real
            if isinstance(value, bool) or not isinstance(value, kind):
                raise ValidationError(
                    f"{f.name} must be {'an integer' if kind is numbers.Integral else 'a number'}"
                    f", got {value!r}"
                )
        if self.rounds < 1:
            raise ValidationError(f"rounds must be >= 1, got {self.rounds}")
        if not 0.0 < self.first_share <= 1.0:
            raise ValidationError(f"first_share must lie in (0, 1], got {self.first_share}")
        if not 0.0 < self.robust_infeasible <= 1.0:
            raise ValidationError(
                f"robust_infeasible must lie in (0, 1], got {self.robust_infeasible}"
            )
        if self.advance_steps < 0 or not self.advance_step > 0.0:
            raise ValidationError(
                f"advance_steps must be >= 0 and advance_step > 0 (m), got {self.advance_steps} "
                f"and {self.advance_step}"
            )
        if self.escalate < 0:
            raise ValidationError(f"escalate must be an integer >= 0, got {self.escalate!r}")
        if not 0.0 <= self.align_max < 1.5707963267948966:
            raise ValidationError(f"align_max must be in [0, pi/2) rad, got {self.align_max}")
        if not self.escalate_f1 > 0.0:
            raise ValidationError(f"escalate_f1 must be > 0 (nats), got {self.escalate_f1}")
        if self.robust_draws < 0:
            raise ValidationError(f"robust_draws must be >= 0, got {self.robust_draws}")
        if not self.lever_scale >= 0.0:
            raise ValidationError(f"lever_scale must be >= 0 (m; 0: off), got {self.lever_scale}")
        if not 0.0 <= self.axis_snap < 0.7853981633974483:
            raise ValidationError(f"axis_snap must lie in [0, pi / 4) rad, got {self.axis_snap}")
