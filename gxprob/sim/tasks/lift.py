"""Lift and hold: a trial without task (``task=None``) succeeds when the object is still held.

Not registered under a name: :func:`~gxprob.sim.tasks.get_task` returns :data:`LIFT_AND_HOLD` for None.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from gxprob.sim.tasks import Measures, SimTask, TrialContext

if TYPE_CHECKING:
    from gxprob.sim.config import TrialConfig

__all__ = ["LIFT_AND_HOLD", "LiftAndHold", "LiftConfig"]


@dataclass(frozen=True)
class LiftConfig:
    """Settings of a lift and hold (read from ``TrialConfig.hold_tolerance``).

    Attributes
    ----------
    hold_tolerance : float
        The hold ends early once the rest of it cannot move the object's contacts by more (m).
    """

    hold_tolerance: float


class LiftAndHold(SimTask):
    """No motion after the hold; success when the object was held through it."""

    name = "lift and hold"
    Config = LiftConfig

    def config(self, trial: TrialConfig) -> LiftConfig:
        """The trial's ``hold_tolerance``."""
        return LiftConfig(trial.hold_tolerance)

    def hold_tolerance(self, trial: TrialConfig) -> float:
        """A trial without task may end its hold early (:mod:`gxprob.sim.hold`)."""
        return self.config(trial).hold_tolerance

    def run(self, ctx: TrialContext) -> Measures:
        """Nothing to do: the slip at the end of the hold."""
        return ctx.slip()

    def succeeded(self, ctx: TrialContext, measures: Measures) -> bool:
        """Held through lift and hold, which the trial checked before the task."""
        return True


#: The lift and hold of a trial without task.
LIFT_AND_HOLD = LiftAndHold()
