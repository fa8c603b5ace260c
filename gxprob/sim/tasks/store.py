"""The ``store`` task: carry the object over the shelf, lower it onto the board and release it; it
must rest on the shelf. Its scene needs the shelf (``Scene(..., shelf=True)``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gxprob.sim.scene import SHELF_CENTRE, SHELF_SIZE
from gxprob.sim.tasks import Measures, SimTask, TrialContext, register_task

if TYPE_CHECKING:
    from gxprob.sim.config import TrialConfig
    from gxprob.sim.scene import Scene

__all__ = ["STORE", "Store", "StoreConfig", "on_shelf"]


@dataclass(frozen=True)
class StoreConfig:
    """Settings of a store (read from ``TrialConfig``).

    Attributes
    ----------
    speed : float
        Carry speed to the shelf (m/s), ``store_speed``.
    release_time : float
        Finger opening time (s), ``release_time``.
    settle : float
        Settling time after the release (s), ``store_settle``.
    backoff : float
        How far the hand backs off along the approach after the release (m), ``pregrasp_distance``.
    """

    speed: float
    release_time: float
    settle: float
    backoff: float


class Store(SimTask):
    """Carry onto the shelf and release; success: the object rests on the shelf."""

    name = "store"
    needs_shelf = True
    Config = StoreConfig

    def config(self, trial: TrialConfig) -> StoreConfig:
        """The trial's ``store_speed``, ``release_time``, ``store_settle`` and ``pregrasp_distance``."""
        return StoreConfig(
            trial.store_speed, trial.release_time, trial.store_settle, trial.pregrasp_distance
        )

    def run(self, ctx: TrialContext) -> Measures:
        """Carry, lower, measure the slip, then release."""
        cfg = self.config(ctx.cfg)
        _carry_to_shelf(ctx, cfg)
        s = ctx.slip()
        _release(ctx, cfg)
        return s

    def succeeded(self, ctx: TrialContext, measures: Measures) -> bool:
        """The object rests on the shelf (:func:`on_shelf`)."""
        return on_shelf(ctx.scene, ctx.obj)


def _carry_to_shelf(ctx: TrialContext, cfg: StoreConfig) -> None:
    """Carry the object over the shelf and lower it to just above the board."""
    scene = ctx.scene
    assert scene.shelf_top is not None
    lo, hi = scene.aabb(ctx.obj)
    centre = (lo + hi) / 2.0
    clearance = scene.shelf_top + 0.02 - lo[2]
    if clearance > 0.0:
        ctx.translate((0.0, 0.0, clearance), clearance / cfg.speed + 0.1)
    delta = np.array([SHELF_CENTRE[0] - centre[0], SHELF_CENTRE[1] - centre[1], 0.0])
    ctx.translate(delta, float(np.linalg.norm(delta)) / cfg.speed + 0.1)
    # the gap to the board from the collision shapes: a mesh's AABB can be centimetres too large
    gap = [pt[8] for pt in scene.client.call("getClosestPoints", ctx.obj, _shelf(scene), 0.5)]
    drop = (min(gap) if gap else scene.aabb(ctx.obj)[0, 2] - scene.shelf_top) - 0.005
    ctx.translate((0.0, 0.0, -drop), abs(drop) / cfg.speed + 0.1)


def _release(ctx: TrialContext, cfg: StoreConfig) -> None:
    """Open the fingers, back off along the approach and up, and let the object settle."""
    ctx.scene.gripper.open()
    ctx.wait(cfg.release_time)
    back = -cfg.backoff * ctx.target[:3, 2] + np.array([0.0, 0.0, 0.05])
    ctx.translate(back, 0.3)
    ctx.wait(cfg.settle)


def on_shelf(scene: Scene, obj: int) -> bool:
    """The object rests on the shelf board, inside its footprint, touching nothing but the shelf."""
    assert scene.shelf_top is not None
    lo, hi = scene.aabb(obj)
    centre = (lo + hi) / 2.0
    half = np.asarray(SHELF_SIZE) / 2.0
    inside = bool(np.all(np.abs(centre[:2] - np.asarray(SHELF_CENTRE)) <= half))
    # resting on the board: it touches the shelf only on its top face (contact heights, not the
    # AABB, which a convex decomposition can inflate by centimetres)
    contacts = scene.client.call("getContactPoints", obj, _shelf(scene))
    touching = bool(contacts)
    resting = touching and all(abs(pt[6][2] - scene.shelf_top) < 0.005 for pt in contacts)
    free = not scene.gripper.finger_contacts(obj)[0] and not scene.gripper.finger_contacts(obj)[1]
    return inside and resting and touching and free


def _shelf(scene: Scene) -> int:
    return scene.fixtures["shelf"].body


STORE = register_task(Store())
