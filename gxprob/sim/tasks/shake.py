"""The ``shake`` task: move the hand up and down by ``shake_amplitude`` at ``shake_frequency`` for
``shake_duration``; the object must stay in the hand."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gxprob.sim.scene import TIME_STEP
from gxprob.sim.tasks import Measures, SimTask, TrialContext, register_task
from gxprob.sim.tasks.motion import steps

if TYPE_CHECKING:
    from gxprob.sim.config import TrialConfig

__all__ = ["SHAKE", "Shake", "ShakeConfig"]


@dataclass(frozen=True)
class ShakeConfig:
    """Settings of a shake (read from the ``TrialConfig`` fields ``shake_*``).

    Attributes
    ----------
    amplitude, frequency, duration : float
        Vertical oscillation (m, Hz, s).
    """

    amplitude: float
    frequency: float
    duration: float


class Shake(SimTask):
    """Oscillate vertically; success: still held."""

    name = "shake"
    Config = ShakeConfig

    def config(self, trial: TrialConfig) -> ShakeConfig:
        """The trial's ``shake_amplitude``, ``shake_frequency`` and ``shake_duration``."""
        return ShakeConfig(trial.shake_amplitude, trial.shake_frequency, trial.shake_duration)

    def run(self, ctx: TrialContext) -> Measures:
        """A sine in z, back to the start; the slip at the end."""
        cfg = self.config(ctx.cfg)
        start = ctx.target.copy()
        n = steps(cfg.duration)
        t = np.arange(1, n + 1) * TIME_STEP
        dz = cfg.amplitude * np.sin(2.0 * np.pi * cfg.frequency * t)
        poses = np.repeat(start[None], n, axis=0)
        poses[:, 2, 3] += dz
        ctx.follow(np.concatenate([poses, start[None]]))
        return ctx.slip()

    def succeeded(self, ctx: TrialContext, measures: Measures) -> bool:
        """Still held."""
        return ctx.held()


SHAKE = register_task(Shake())
