"""The ``pour`` task: tilt the hand by ``pour_angle`` and back; the object must stay in the hand
without turning in it by more than ``max_pour_slip``.

The wrist turns about the horizontal axis perpendicular to the closing axis (a side grasp rolls about
its approach, a top grasp tips about its y axis), as a hand pours: the pads then resist the object's
weight as a couple across the opening, not by torsional friction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gxprob.geometry import se3
from gxprob.sim.tasks import Measures, SimTask, TrialContext, register_task
from gxprob.sim.tasks.motion import min_jerk, steps

if TYPE_CHECKING:
    from gxprob.sim.config import TrialConfig

__all__ = ["POUR", "Pour", "PourConfig"]


@dataclass(frozen=True)
class PourConfig:
    """Settings of a pour (read from the ``TrialConfig`` fields of the same names, ``pour_*``).

    Attributes
    ----------
    angle : float
        Tilt (rad), ``pour_angle``.
    time : float
        Duration of each way (s), ``pour_time``.
    pause : float
        Pause at full tilt (s), ``pour_pause``.
    max_slip : float
        Largest rotation (rad) of the object in the hand for the pour to count, ``max_pour_slip``.
    """

    angle: float
    time: float
    pause: float
    max_slip: float


class Pour(SimTask):
    """Tilt and back; success: held, turned in the hand by at most ``max_slip``."""

    name = "pour"
    Config = PourConfig

    def config(self, trial: TrialConfig) -> PourConfig:
        """The trial's ``pour_angle``, ``pour_time``, ``pour_pause`` and ``max_pour_slip``."""
        return PourConfig(trial.pour_angle, trial.pour_time, trial.pour_pause, trial.max_pour_slip)

    def run(self, ctx: TrialContext) -> Measures:
        """Tilt, pause, tilt back; the slip at the end."""
        cfg = self.config(ctx.cfg)
        start = ctx.target.copy()
        n = steps(cfg.time)
        angles = cfg.angle * min_jerk(n)
        R0 = start[:3, :3]
        axis = np.cross(R0[:, 0], [0.0, 0.0, 1.0])
        if np.linalg.norm(axis) < 1e-6:  # a vertical closing axis: turn about the approach
            axis = R0[:, 2]
        local = R0.T @ (axis / np.linalg.norm(axis))
        # (n, 3, 3) rotations about that axis, applied in the grasp frame
        R = se3.rotation_about_axis(local, angles)
        tilt = np.repeat(start[None], n, axis=0)
        tilt[:, :3, :3] = start[:3, :3] @ R
        ctx.follow(tilt)
        ctx.wait(cfg.pause)
        ctx.follow(np.concatenate([tilt[::-1][1:], start[None]]))
        return ctx.slip()

    def succeeded(self, ctx: TrialContext, measures: Measures) -> bool:
        """Still held, and turned in the hand by at most ``max_slip``."""
        return ctx.held() and measures["slip_angle"] <= self.config(ctx.cfg).max_slip


POUR = register_task(Pour())
