"""Settings of the task-grasp planner, grouped by concern (lengths in m, angles in rad).

``PlannerConfig(proposal=ProposalConfig(..), density=DensityConfig(..),
feasibility=FeasibilityConfig(..), selection=SelectionConfig(..), escalation=EscalationConfig(..))``:

* :class:`ProposalConfig`: the importance sampler (:class:`~gxprob.planning.samplers.ImportanceSampler`):
  rounds, kernels, tempering, the round-0 pool;
* :class:`DensityConfig`: the object's surface density and the prototype kernels f2 scores with
  (:class:`~gxprob.planning.target.PlanTarget`);
* :class:`FeasibilityConfig`: the factor ``1[x feasible]`` and the object model of the view
  (:class:`~gxprob.planning.object_model.ObjectModel`);
* :class:`SelectionConfig`: from particles to the ``k`` grasps (:func:`~gxprob.planning.selection.select`);
* :class:`EscalationConfig`: budget doublings when the top plan misses the task
  (:meth:`Planner.plan <gxprob.planning.planner.Planner.plan>`).

The flat construction of release 0.2 (``PlannerConfig(pregrasp=0.04)``) and flat reads
(``cfg.pregrasp``) still work for one release with a ``DeprecationWarning``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import warnings
from dataclasses import dataclass, field, fields
from typing import Any

from gxprob.errors import ValidationError

__all__ = [
    "DensityConfig",
    "EscalationConfig",
    "FeasibilityConfig",
    "PlannerConfig",
    "ProposalConfig",
    "SelectionConfig",
]


def _check_kinds(cfg: Any) -> None:
    """Each number of ``cfg`` is a real number of its default's kind (bools and ``None`` skip)."""
    for f in fields(cfg):
        value, default = getattr(cfg, f.name), f.default
        if isinstance(default, bool) or (value is None and "None" in str(f.type)):
            continue
        kind = numbers.Integral if isinstance(default, int) else numbers.Real
        if isinstance(value, bool) or not isinstance(value, kind):
            raise ValidationError(
                f"{f.name} must be {'an integer' if kind is numbers.Integral else 'a number'}"
                f", got {value!r}"
            )


@dataclass(frozen=True)
class ProposalConfig:
    """The importance sampler's proposal: population Monte Carlo rounds of SE(3) kernels."""

    rounds: int = 3
    first_share: float = 0.5  # share of the proposal budget spent on round 0
    sigma_t: float = 0.003  # isotropic kernel; also the tangential sd of the anisotropic one
    sigma_r: float = 0.08  # isotropic kernel; also the sd about the normal of the anisotropic one
    anisotropic: bool = False  # kernel in the contact point frame (.proposal); measured no better
    sigma_normal: float = 0.002  # anisotropic: sd along the surface normal (m)
    sigma_tilt: float = 0.05  # anisotropic: sd of the tilt of the normal (rad)
    shrink: float = 0.5
    temper: float = 1.0  # exponent of the weights when resampling centres (< 1 flattens)
    task_tilt: float = 0.5  # share of round-0 object samples drawn in proportion to f1
    antipodal: bool = True  # half the round-0 pool from antipodal pairs of the completed cloud
    # on an object lower than the pads (PlanTarget.low), pool poses that dip into the support
    # by up to this (m) are raised clear of it
    lift: float = 0.02

    def __post_init__(self) -> None:
        _check_kinds(self)
        if self.rounds < 1:
            raise ValidationError(f"rounds must be >= 1, got {self.rounds}")
        if not 0.0 < self.first_share <= 1.0:
            raise ValidationError(f"first_share must lie in (0, 1], got {self.first_share}")
        if not 0.0 <= self.lift <= 0.1:
            raise ValidationError(f"lift must lie in [0, 0.1] m, got {self.lift}")


@dataclass(frozen=True)
class DensityConfig:
    """The object's surface density ``q`` and the prototype kernels of f2."""

    loc_h: float = 0.004
    ori_h: float = 0.3
    spacing: float = 0.005  # voxel of the object density's kernels
    score_points: int = 16  # prototype kernels used by f2

    def __post_init__(self) -> None:
        _check_kinds(self)


@dataclass(frozen=True)
class FeasibilityConfig:
    """The factor ``1[x feasible]`` and the object model of the view it is tested on."""

    collision_voxel: float = 0.004  # the cloud the hand must clear, one point per voxel
    hand_clearance: float = 0.002  # palm and outer finger faces must clear that cloud by this
    finger_clearance: float = 0.002  # the open pads' inner faces must clear it by this
    min_hits: int = 3  # cloud points inside the hand that make a collision (one may be noise)
    min_closing_points: int = 8  # completed-cloud points the closing pads must sweep
    friction: float = 0.5  # contact normals within atan(friction) of the closing axis
    pregrasp: float = 0.05  # the hand must also clear the cloud this far back along the approach
    max_view_angle: float | None = 1.75  # approach within this of the line of sight (None: any)
    axis_snap: float = 0.17  # a main axis this close to vertical or horizontal is snapped to it
    visibility: bool = True  # drop completed points the camera saw through (.completion)
    sliced: bool = True  # complete slice by slice about each slice's centre (.section)
    support_relief: float | None = 0.015  # the support at most this below the lowest seen point

    def __post_init__(self) -> None:
        _check_kinds(self)
        if not 0.0 <= self.axis_snap < 0.7853981633974483:
            raise ValidationError(f"axis_snap must lie in [0, pi / 4) rad, got {self.axis_snap}")
        r = self.support_relief
        if r is not None and not (math.isfinite(r) and r >= 0.0):
            raise ValidationError(f"support_relief must be None or a distance >= 0 (m), got {r!r}")


@dataclass(frozen=True)
class SelectionConfig:
    """From the particles to the ``k`` grasps returned: suppression, re-centring, ranking."""

    nms_distance: float = 0.02
    nms_angle: float = 0.6
    centre_top: int = 48  # best particles re-centred on the object's axis before the NMS
    robust_draws: int = 8  # f2 of the re-centred particles averaged over this many jittered poses
    robust_t: float = 0.002  # sd of the jitter (m), about that of the trials' GraspNoise
    robust_r: float = 0.05  # sd of the jitter (rad)
    robust_infeasible: float = 1e-3  # weight of a jittered pose that is not feasible
    lever_scale: float = 0.03  # ranking prefers closing axes near the centroid (m; 0: off)
    round_miss: float = 0.004  # on a round section, closing lines this far off the axis rank last
    align_max: float = 0.4  # candidates turn onto the faces they close on by at most this (0: off)
    advance_steps: int = 3  # deeper copies of each candidate ranked beside it ...
    advance_step: float = 0.004  # ... this far apart along the approach (m)
    to_support: bool = True  # and on a low object a copy as deep as the support lets it go
    # with a success prior: candidates within this many nats of the best f1 f2 rank by their
    # success alone (the model's order breaks ties); below it, by f1 f2 times success
    trust_window: float = 3.0
    trust_tiebreak: float = 0.05  # weight of f1 f2 inside the window

    def __post_init__(self) -> None:
        _check_kinds(self)
        if not (self.trust_window >= 0.0 and 0.0 < self.trust_tiebreak <= 1.0):
            raise ValidationError(
                f"trust_window must be >= 0 (nats) and trust_tiebreak in (0, 1], got "
                f"{self.trust_window} and {self.trust_tiebreak}"
            )
        if not 0.0 < self.robust_infeasible <= 1.0:
            raise ValidationError(
                f"robust_infeasible must lie in (0, 1], got {self.robust_infeasible}"
            )
        if self.advance_steps < 0 or not self.advance_step > 0.0:
            raise ValidationError(
                f"advance_steps must be >= 0 and advance_step > 0 (m), got {self.advance_steps} "
                f"and {self.advance_step}"
            )
        if not 0.0 <= self.align_max < 1.5707963267948966:
            raise ValidationError(f"align_max must be in [0, pi/2) rad, got {self.align_max}")
        if self.robust_draws < 0:
            raise ValidationError(f"robust_draws must be >= 0, got {self.robust_draws}")
        if not self.lever_scale >= 0.0:
            raise ValidationError(f"lever_scale must be >= 0 (m; 0: off), got {self.lever_scale}")


@dataclass(frozen=True)
class EscalationConfig:
    """Budget doublings allowed when the top plan's f1 misses the task's best."""

    escalate: int = 2  # doublings of the budget allowed when the top plan misses the task ...
    escalate_f1: float = 2.0  # ... by this many nats of f1 below its best admissible value

    def __post_init__(self) -> None:
        _check_kinds(self)
        if self.escalate < 0:
            raise ValidationError(f"escalate must be an integer >= 0, got {self.escalate!r}")
        if not self.escalate_f1 > 0.0:
            raise ValidationError(f"escalate_f1 must be > 0 (nats), got {self.escalate_f1}")


_GROUPS: dict[str, type] = {
    "proposal": ProposalConfig,
    "density": DensityConfig,
    "feasibility": FeasibilityConfig,
    "selection": SelectionConfig,
    "escalation": EscalationConfig,
}

_FLAT: dict[str, str] = {f.name: group for group, cls in _GROUPS.items() for f in fields(cls)}
"""Flat setting name of release 0.2 -> the group that holds it (under the same name)."""


@dataclass(frozen=True, init=False)
class PlannerConfig:
    """Settings of the planner, one group per concern (each group's defaults by default).

    Parameters
    ----------
    proposal, density, feasibility, selection, escalation : the groups, optional
    **flat
        Deprecated (one release): the flat settings of release 0.2 (``n=value`` for any field of
        a group), applied on top of the groups given.
    """

    proposal: ProposalConfig = field(default_factory=ProposalConfig)
    density: DensityConfig = field(default_factory=DensityConfig)
    feasibility: FeasibilityConfig = field(default_factory=FeasibilityConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    escalation: EscalationConfig = field(default_factory=EscalationConfig)

    def __init__(
        self,
        proposal: ProposalConfig | None = None,
        density: DensityConfig | None = None,
        feasibility: FeasibilityConfig | None = None,
        selection: SelectionConfig | None = None,
        escalation: EscalationConfig | None = None,
        **flat: Any,
    ) -> None:
        given = dict(
            proposal=proposal,
            density=density,
            feasibility=feasibility,
            selection=selection,
            escalation=escalation,
        )
        unknown = sorted(set(flat) - set(_FLAT))
        if unknown:
            raise TypeError(f"PlannerConfig got unexpected keyword arguments {unknown}")
        if flat:
            warnings.warn(
                f"flat PlannerConfig settings ({', '.join(sorted(flat))}) are deprecated; give "
                "them in their groups, e.g. PlannerConfig(feasibility=FeasibilityConfig("
                "pregrasp=0.04)) (the flat form goes in the next release)",
                DeprecationWarning,
                stacklevel=2,
            )
        for name, cls in _GROUPS.items():
            group = given[name]
            if group is None:
                group = cls()
            elif not isinstance(group, cls):
                raise ValidationError(
                    f"{name} must be a {cls.__name__}, got {type(group).__name__}"
                )
            changes = {k: v for k, v in flat.items() if _FLAT[k] == name}
            if changes:
                group = dataclasses.replace(group, **changes)
            object.__setattr__(self, name, group)

    def __getattr__(self, name: str) -> Any:
        # flat reads of release 0.2 (cfg.pregrasp): kept one release with a warning
        group = _FLAT.get(name)
        if group is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        warnings.warn(
            f"PlannerConfig.{name} is deprecated; read PlannerConfig.{group}.{name} "
            "(the flat name goes in the next release)",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(object.__getattribute__(self, group), name)
