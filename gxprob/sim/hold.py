"""The hold of a trial, and when the end of a lift-and-hold trial's hold is predicted, not simulated.

The hold simulates ``hold_time`` with the hand standing still. In a lift-and-hold trial (no task)
the hold is the last stage, and its outcome is :meth:`held <gxprob.sim.trial._Run.held>` at its end:
both fingers touch the object and no static body does. The object does not come exactly to rest in
the hand (PyBullet's 50-iteration solver does not converge on a squeezed object): it creeps at a
steady rate, 0.2 - 1.5 mm/s and 5 - 45 mrad/s for the boxes and YCB objects of the tests, about
1 mm over the whole hold. So the hold may end as soon as the rest of it cannot change the outcome:

1. at least :data:`HOLD_MIN` has been simulated (the swing after the lift has died out);
2. over the last two :data:`HOLD_WINDOW` intervals the object's motion in the hand did not speed
   up (by more than :data:`SPEED_UP` plus a jitter floor): it creeps steadily, it is not sliding
   out, which in PyBullet's single-coefficient Coulomb friction starts at once and accelerates;
3. at the larger of its two displacements, the rest of the hold moves each contact's material
   point of the object by at most ``delta_i = s_i * t_rest`` (``s_i`` the point's speed in the
   hand: a steady creep is a screw motion, every point of the object keeps its speed), and the
   largest of them, ``delta``, is at most ``hold_tolerance``;
4. each finger keeps touching: it has a contact point more than its ``delta_i`` inside its pad
   face (the material point there stays in front of the pad, which the force-controlled finger
   keeps pressed on it), or its contact patch (the hull of its contact points, a face lying on
   the pad) holds a disc of radius its largest ``delta_i`` (whose centre then stays on the
   object's face); and no static body lies within the object's largest possible motion (its
   bounding half-diagonal times its turning rate plus its speed, in the world).

Then both parts of ``held`` are the same at the end of the full hold as now, and the trial ends with
``sim_time`` short of the full hold and ``info["hold_predicted"]`` (s) the part not simulated. The
prediction extrapolates a steady creep, it does not prove rest: a sudden change of the contact
set after the early end would not be seen. It is checked against the full hold in
``tests/sim/test_hold.py``. Trials with a task always simulate the whole hold, since the task
starts from the state it leaves. ``TrialConfig(hold_tolerance=0)`` always simulates it.

Until session 8 the bound of condition 3 was ``(v + r * w) * t_rest`` for every contact (``v``
the speed of the centre of mass in the hand, ``w`` the turning rate, ``r`` the farthest contact
from the centre of mass): true, but for an object turning about the axis through its two contacts
(a blob pinched at two points, the common case of a mesh) many times the contacts' real motion.
The per-contact bound is checked against the full hold on the mesh objects of the evaluation
(docs/architecture.md, "Faster trials on meshes").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from gxprob.geometry import se3
from gxprob.sim.scene import TIME_STEP

if TYPE_CHECKING:
    from gxprob.sim.scene import Scene

__all__ = ["HOLD_MIN", "HOLD_WINDOW", "SPEED_UP", "hold", "remaining_motion"]

HOLD_MIN = 0.2
"""Simulated hold (s) before its end may be predicted: the swing after the lift has died out."""
HOLD_WINDOW = 0.05
"""Interval (s) between the checks of the object's motion in the hand."""
SPEED_UP = 1.25
"""Largest ratio of the in-hand speeds (and turning rates) of two consecutive intervals of a creep."""
_JITTER_V = 1e-4  # m/s: speed changes below this are jitter, not a speed-up
_JITTER_W = 1e-3  # rad/s


def _angle(R: NDArray[np.float64]) -> float:
    """Rotation angle (rad) of a (3, 3) rotation."""
    return float(se3.rotation_angle(np.trace(R)))


def _rates(a: NDArray[np.float64], b: NDArray[np.float64], dt: float) -> tuple[float, float]:
    """Speed (m/s) and turning rate (rad/s) from pose ``a`` to pose ``b`` (4, 4) in ``dt`` s."""
    return (
        float(np.linalg.norm(b[:3, 3] - a[:3, 3])) / dt,
        _angle(a[:3, :3].T @ b[:3, :3]) / dt,
    )


def _inradius(points: NDArray[np.float64]) -> float:
    """Distance (m) from the centroid of the hull of ``points`` (n, 2) to its nearest edge; 0 for
    fewer than three points or collinear ones (a point or line contact)."""
    if len(points) < 3:
        return 0.0
    try:
        hull = ConvexHull(points)
    except QhullError:
        return 0.0
    centre = points[hull.vertices].mean(axis=0)
    return float(max(0.0, np.min(-(hull.equations[:, :2] @ centre + hull.equations[:, 2]))))


def _point_speeds(
    samples: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
    points: NDArray[np.float64],
    dt: float,
) -> NDArray[np.float64]:
    """Speed (m/s) in the hand of each material point of the object now at ``points`` (n, 3)
    (grasp frame): the larger of its displacements over the last two intervals of ``samples``
    (in-hand poses (4, 4), ``dt`` s apart), over ``dt``."""
    h0, h1, h2 = (h for h, _ in samples[-3:])
    local = (points - h2[:3, 3]) @ h2[:3, :3]  # (n, 3) in the object's frame
    at = [local @ h[:3, :3].T + h[:3, 3] for h in (h0, h1, h2)]  # (3, n, 3) in the grasp frame
    moved = np.maximum(np.linalg.norm(at[1] - at[0], axis=1), np.linalg.norm(at[2] - at[1], axis=1))
    return moved / dt


def remaining_motion(
    scene: Scene,
    obj: int,
    samples: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
    dt: float,
    rest: float,
    limit: float | None = None,
) -> float | None:
    """Bound (m) on the contact points' motion in the hand over the ``rest`` (s) of the hold.

    Parameters
    ----------
    scene : Scene
    obj : int
        Body id of the held object.
    samples : list of ((4, 4), (4, 4))
        The last three (pose in the hand, world pose) of the object, ``dt`` (s) apart.
    dt, rest : float
        Sampling interval and remaining hold (s).
    limit : float, optional
        Give up (None) as soon as the bound exceeds this (m): the checks that follow are skipped.

    Returns
    -------
    float or None
        ``delta`` of the module docstring when conditions 2 and 4 hold, else None.
    """
    (h0, w0), (h1, w1), (h2, w2) = samples[-3:]
    (v1, a1), (v2, a2) = _rates(h0, h1, dt), _rates(h1, h2, dt)
    if v2 > SPEED_UP * v1 + _JITTER_V or a2 > SPEED_UP * a1 + _JITTER_W:
        return None  # speeding up: possibly sliding out
    c, grip, spec = scene.client, scene.gripper, scene.spec
    frame = se3.invert(grip.pose(), check=False)
    pads, objs = [], []
    for finger in grip.fingers:
        points = c.call("getContactPoints", grip.body, obj, finger)
        if not points:
            return None
        on_pad = np.array([pt[5] for pt in points])  # (n, 3) on the finger (body A), world
        on_obj = np.array([pt[6] for pt in points])  # (n, 3) on the object
        pads.append(on_pad @ frame[:3, :3].T + frame[:3, 3])  # in the grasp frame
        objs.append(on_obj @ frame[:3, :3].T + frame[:3, 3])
    # each contact's material point moves at its own speed in the steady creep (a screw motion)
    deltas = [_point_speeds(samples, q, dt) * rest for q in objs]  # (n_f,) per finger
    delta = float(max(float(np.max(d)) for d in deltas))
    if limit is not None and delta > limit:
        return None
    tip = spec.pad_depth / 2.0
    for local, moves in zip(pads, deltas, strict=True):
        # inner face of a finger in the grasp frame: |y| <= finger_width / 2, z from the tip back
        inside = np.minimum.reduce(
            [
                spec.finger_width / 2.0 - np.abs(local[:, 1]),
                tip - local[:, 2],
                local[:, 2] - (tip - spec.finger_length),
            ]
        )
        if not np.any(inside > moves) and _inradius(local[:, 1:]) <= float(np.max(moves)):
            return None
    lo, hi = scene.aabb(obj)
    vw, aw = max(_rates(w0, w1, dt)[0], _rates(w1, w2, dt)[0]), max(a1, a2)
    reach_all = float(np.linalg.norm(hi - lo)) / 2.0
    clearance = (vw + reach_all * aw) * rest + 1e-4
    for body in scene.static_bodies:
        if c.call("getClosestPoints", obj, body, clearance):
            return None
    return delta


def hold(
    scene: Scene,
    obj: int,
    seconds: float,
    tolerance: float,
    step: Callable[[int], None],
    in_hand: Callable[[], NDArray[np.float64]],
) -> float:
    """Hold the hand still for ``seconds``, ending early as the module docstring says.

    Parameters
    ----------
    scene : Scene
    obj : int
        Body id of the held object.
    seconds : float
        The hold time (s).
    tolerance : float
        ``hold_tolerance`` (m); 0 simulates the whole hold.
    step : callable
        ``step(n)`` simulates ``n`` steps.
    in_hand : callable
        ``in_hand()`` gives the object's (4, 4) pose in the grasp frame.

    Returns
    -------
    float
        The part of the hold (s) predicted instead of simulated; 0 when all of it was simulated.
    """
    total = max(1, round(seconds / TIME_STEP))
    window = max(1, round(HOLD_WINDOW / TIME_STEP))
    first = max(3 * window, round(HOLD_MIN / TIME_STEP))
    if tolerance <= 0.0 or total <= first + window:
        step(total)
        return 0.0
    done = first - 2 * window
    step(done)
    samples = [(in_hand(), scene.pose(obj))]
    while done < total:
        k = min(window, total - done)
        step(k)
        done += k
        samples.append((in_hand(), scene.pose(obj)))
        if done < first or done >= total or k < window:
            continue
        rest = (total - done) * TIME_STEP
        delta = remaining_motion(scene, obj, samples, window * TIME_STEP, rest, tolerance)
        if delta is not None and delta <= tolerance:
            return rest
    return 0.0
