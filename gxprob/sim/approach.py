"""The kinematic approach of a trial: when the hand's straight path from the pre-grasp to the grasp
touches nothing and no object moves on its own meanwhile, the hand is put at the grasp instead of
simulating the approach (see :mod:`gxprob.sim.trial`, stage 2).

:func:`approach_motion` measures how far each object of a saved world moves on its own over the
approach's time (simulated once per world and cached); :func:`swept_clear` bounds the distance of
the translating hand to every body along the whole path.
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gxprob.geometry import se3

if TYPE_CHECKING:
    from gxprob.sim.scene import Scene

__all__ = ["APPROACH_REST", "approach_motion", "swept_clear"]


APPROACH_REST = 5e-4
"""Largest motion (m) of any object on its own over the approach's time for a kinematic approach:
a sixth of the default execution noise. A box on the plane settles by 0.2 mm (its first step's
sink and tilt), YCB objects rocking on their hulls by 2 - 40 mm."""

_MOTION: weakref.WeakKeyDictionary[Scene, tuple[tuple[int, ...], dict[int, float]]] = (
    weakref.WeakKeyDictionary()
)


def approach_motion(scene: Scene, steps: int) -> dict[int, float]:
    """Per body of the scene, how far any point of it moves (m) in ``steps`` steps from the saved
    world with the hand parked: the objects' own settling during an approach (0 for static bodies).

    Simulated once per saved world and number of steps (each scene caches its last answer);
    :meth:`Scene.reset <gxprob.sim.scene.Scene.reset>` then leaves the world as a fresh one (no
    contact of this run survives it). A point's motion is bounded by the centre of mass's
    displacement plus the rotation angle times the distance from the centre of mass to the
    farthest corner of the body's bounds.

    Parameters
    ----------
    scene : Scene
    steps : int
        Physics steps of the approach (its move and its pause).

    Returns
    -------
    dict of int to float
        Body id to the largest motion (m) over the steps, for the objects and the static bodies.
        The simulation stops as soon as an object has moved by more than :data:`APPROACH_REST`:
        the approach of every trial in this world is then simulated whatever the other values,
        so they are only lower bounds (the largest of the values is above :data:`APPROACH_REST`
        exactly when the full simulation's is).
    """
    objects = sorted(o.body for o in scene.objects.values())
    key = (scene.base_state(), steps, *objects)
    known = _MOTION.get(scene)
    if known is not None and known[0] == key:
        return known[1]
    c = scene.client
    scene.reset()
    start = {b: scene.pose(b) for b in objects}
    # the farthest point of each body from its centre of mass: a corner of its bounds
    corners = np.indices((2, 2, 2)).reshape(3, -1).T  # (8, 3) of 0 / 1: lower or upper bound
    reach = {
        b: float(
            np.max(np.linalg.norm(scene.aabb(b)[corners, [0, 1, 2]] - start[b][:3, 3], axis=1))
        )
        for b in objects
    }
    motion = dict.fromkeys(scene.static_bodies, 0.0) | dict.fromkeys(objects, 0.0)
    for _ in range(steps):
        c.call("stepSimulation")
        for b in objects:
            now = scene.pose(b)
            rel = start[b][:3, :3].T @ now[:3, :3]
            angle = float(se3.rotation_angle(np.trace(rel)))
            moved = float(np.linalg.norm(now[:3, 3] - start[b][:3, 3])) + reach[b] * angle
            motion[b] = max(motion[b], moved)
        if max(motion.values()) > APPROACH_REST:  # decided: no trial of this world is kinematic
            break
    scene.reset()  # parts every pair before restoring: no contact of this run survives it
    _MOTION[scene] = (key, motion)
    return motion


def swept_clear(
    scene: Scene,
    start: NDArray[np.float64],
    end: NDArray[np.float64],
    clearance: float,
    motion: dict[int, float],
) -> bool:
    """Whether the hand, its fingers as they are, translating from ``start`` to ``end`` (4, 4) stays
    further than ``clearance`` (m) from every body of ``motion``, each moving by at most its value.

    The distance between the translating hand and a body is 1-Lipschitz in the translation, so
    between two poses ``s`` apart with distances ``d0``, ``d1`` it is at least
    ``(d0 + d1 - s) / 2``: poses spaced by half the thinnest finger dimension bound the whole swept
    path, not only them.

    Parameters
    ----------
    scene : Scene
    start, end : (4, 4) arrays
        The hand's poses (grasp frame, world) at the path's ends; the hand keeps ``start``'s
        rotation all along (``end``'s is not read).
    clearance : float
        Smallest gap (m) the path must keep from every body.
    motion : dict of int to float
        Body id to how far it may move (m) meanwhile (:func:`approach_motion`).

    Returns
    -------
    bool

    Notes
    -----
    The hand is left at the path's end, moved without physics: teleport it before stepping.
    """
    spec = scene.spec
    spacing = min(spec.finger_thickness, spec.finger_width, spec.pad_depth) / 2.0
    path = end[:3, 3] - start[:3, 3]
    n = max(1, int(np.ceil(float(np.linalg.norm(path)) / spacing)))
    s = float(np.linalg.norm(path)) / n
    poses = np.repeat(start[None], n + 1, axis=0)
    poses[:, :3, 3] += np.linspace(0.0, 1.0, n + 1)[:, None] * path
    bodies = list(motion)
    need = clearance + np.array([motion[b] for b in bodies])  # (m,)
    d = scene.gripper.clearance(poses, bodies, float(np.max(need)) + s)  # (n + 1, m)
    return bool(np.all((d[:-1] + d[1:] - s) / 2.0 > need))
