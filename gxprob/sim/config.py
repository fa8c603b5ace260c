"""Trial settings: the timings and thresholds of a trial (TrialConfig) and its execution noise (GraspNoise)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import ValidationError
from gxprob.geometry import se3

__all__ = [
    "DEFAULT_DENSITY",
    "DEFAULT_FRICTION",
    "DEFAULT_SPINNING_FRICTION",
    "PARK_HEIGHT",
    "PART_DISTANCE",
    "SHELF_CENTRE",
    "SHELF_HEIGHT",
    "SHELF_SIZE",
    "SOLVER_ITERATIONS",
    "SURFACE_FRICTION",
    "TABLE_HEIGHT",
    "TABLE_SIZE",
    "TIME_STEP",
    "GraspNoise",
    "TrialConfig",
]

DEFAULT_DENSITY = 500.0
"""Density of objects without an explicit mass (kg/m^3): a household container, part full."""
DEFAULT_FRICTION = 0.5
"""Lateral friction of objects (cardboard or plastic on rubber pads gives 0.5 after PyBullet's product)."""
DEFAULT_SPINNING_FRICTION = 0.001
"""Spinning (torsional) friction of objects, the YCB URDFs' value."""
SURFACE_FRICTION = 0.5
"""Lateral friction of the plane, the table and the shelf."""
TABLE_HEIGHT = 0.40
"""Height of the table top above the plane (m)."""
TABLE_SIZE = (0.8, 1.2)
"""Table top extent along x and y (m); centred at (0, 0.15) so the shelf fits on it too."""
SHELF_HEIGHT = 0.10
"""Height of the shelf board above the support surface (m)."""
SHELF_CENTRE = (0.0, 0.45)
"""Centre of the shelf board in x, y (m), beside the workspace centre (0, 0)."""
SHELF_SIZE = (0.30, 0.30)
"""Shelf board extent along x and y (m)."""
PARK_HEIGHT = 3.0
"""Height (m) at which the hand waits between trials, far from everything."""
PART_DISTANCE = 1e3
"""Distance (m) from the origin, along each axis, where :meth:`Scene.reset` parts the bodies (10 m
from each other) to drop their contacts before restoring the saved world."""
TIME_STEP = 1.0 / 240.0
SOLVER_ITERATIONS = 50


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
    hold_tolerance : float
        A lift-and-hold trial (no task) ends its hold early once the in-hand creep, extrapolated over
        the rest of ``hold_time``, moves the object's contact points by at most this much (m) and
        every finger's contact stays further than that inside its pad (see
        :mod:`gxprob.sim.trial`); 0 always simulates the whole hold.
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
    kinematic_approach : bool
        Put the hand at the grasp without simulating the approach when its swept path stays further
        than ``approach_clearance`` from every body and no object moves on its own meanwhile (see
        :mod:`gxprob.sim.trial`). Otherwise, and always when False, the approach is simulated.
    approach_clearance : float
        Smallest gap (m) between the hand's swept path and any body for a kinematic approach; the
        default 2 mm is the hand's largest move in one step (1.875 x ``approach_speed`` x 1/240 s).
    """

    pregrasp_distance: float = 0.05
    approach_speed: float = 0.25
    close_timeout: float = 0.6
    settle_time: float = 0.1
    lift_height: float = 0.15
    lift_time: float = 0.5
    hold_time: float = 1.0
    hold_tolerance: float = 0.002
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
    kinematic_approach: bool = True
    approach_clearance: float = 0.002

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name == "grip_force":
                continue
            if f.name == "kinematic_approach":
                if not isinstance(value, bool):
                    raise ValidationError(
                        f"TrialConfig.kinematic_approach must be True or False, got {value!r}"
                    )
                continue
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0.0:
                raise ValidationError(
                    f"TrialConfig.{f.name} must be a finite non-negative number, got {value!r}"
                )
        for name in ("approach_speed", "store_speed", "lift_time", "pour_time", "shake_frequency"):
            if getattr(self, name) <= 0.0:
                raise ValidationError(
                    f"TrialConfig.{name} must be positive, got {getattr(self, name)!r}"
                )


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
                raise ValidationError(
                    f"GraspNoise.{name} must be a finite non-negative number, got {v!r}"
                )

    def apply(
        self, pose: NDArray[np.float64], seed: int | np.random.Generator | None
    ) -> NDArray[np.float64]:
        """A perturbed copy of ``pose`` (4, 4); rotation about the grasp centre."""
        rng = np.random.default_rng(seed)
        offset = rng.uniform(-self.position, self.position, 3)
        axis = rng.standard_normal(3)
        angle = rng.uniform(-self.rotation, self.rotation)
        out = pose.copy()
        out[:3, :3] = se3.rotation_about_axis(axis, np.asarray(angle)) @ pose[:3, :3]
        out[:3, 3] = pose[:3, 3] + offset
        return out
