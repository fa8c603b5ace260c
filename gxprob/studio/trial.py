"""A PyBullet trial of one planned grasp for the studio, with a picture of how it ended.

The scene is built as ``gxprob plan --execute`` builds it (:func:`gxprob.cli_sim.execute_plans`):
the object's simulated counterpart (:func:`gxprob.cli_sim.executable`: the spec it was observed
from, or its shipped pack's shape) where its views were taken, the task's shelf when it needs one.
The trial is recorded (``kb.record_trial``: an event of the log, evidence for later plans). An
object without a counterpart (a loaded cloud file) is refused with a message.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import ValidationError
from gxprob.studio.handlers import Reply, guarded

if TYPE_CHECKING:
    from gxprob.knowledge.base import KnowledgeBase

__all__ = ["IMAGE_SIZE", "run_trial"]

#: Width and height (pixels) of the picture of a trial's end.
IMAGE_SIZE = (320, 240)


def _render(scene: Any, target: NDArray[np.float64]) -> NDArray[np.uint8]:
    """An RGB picture ``(H, W, 3)`` of the scene from the default Kinect's side, looking at
    ``target`` (3,) (PyBullet's CPU renderer)."""
    from gxprob.cli_sim import CAMERA_OFFSET
    from gxprob.geometry import se3
    from gxprob.geometry.camera import Intrinsics
    from gxprob.sim.camera import opengl_projection, opengl_view

    width, height = IMAGE_SIZE
    intrinsics = Intrinsics.from_fov(width, height, 45.6)
    eye = target + np.asarray(CAMERA_OFFSET) * 0.9
    pose = se3.look_at(eye, target)
    c = scene.client
    _, _, rgba, _, _ = c.call(
        "getCameraImage",
        width,
        height,
        viewMatrix=opengl_view(pose),
        projectionMatrix=opengl_projection(intrinsics, 0.05, 5.0),
        renderer=c.p.ER_TINY_RENDERER,
        shadow=0,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()


@guarded
def run_trial(
    kb: KnowledgeBase, name: str, task: str | None, grasps: Any, index: int = 0, seed: int = 0
) -> Reply:
    """Run grasp ``index`` of ``grasps`` (a plan of ``name`` from this knowledge base) in
    PyBullet for ``task`` and record it.

    Returns
    -------
    Reply
        ``data``: ``image`` (H, W, 3) uint8 (the scene at the trial's end), ``stage`` (where it
        ended: ``done`` on success), ``success``, ``trial_id``.

    The refusals (nothing is written): no plan yet, an index out of range, a task the simulator
    does not run, an object without a simulated counterpart.
    """
    from gxprob.cli_sim import executable
    from gxprob.sim.scene import Scene
    from gxprob.sim.tasks import needs_shelf

    if grasps is None or len(grasps) == 0:
        raise ValidationError("plan first: a trial runs one of the planned grasps")
    if not 0 <= int(index) < len(grasps):
        raise ValidationError(f"grasp #{int(index) + 1} is not one of the {len(grasps)} planned")
    if grasps.info.get("object") != kb.object(name).name:
        raise ValidationError(f"these grasps were planned on another object; plan {name} again")
    spec = executable(kb, name, task or None)
    grasp = grasps[int(index)]
    with Scene(seed=seed, shelf=needs_shelf(task or None)) as scene:
        body = spec.add_to(scene)
        lo, hi = scene.aabb(body)
        centre = (np.asarray(lo) + np.asarray(hi)) / 2.0
        result = scene.trial(grasp, task=task or None, target=body, seed=seed)
        image = _render(scene, centre)
    info: dict[str, Any] = {"source": "gxprob studio", "rank": int(index) + 1}
    info.update({k: grasp.info[k] for k in ("fraction", "f1", "f2", "prototype")})
    info["score"] = float(grasp.score)
    result = replace(result, info={**result.info, **info})
    trial_id = kb.record_trial(result)
    lift = "" if result.lift_height is None or math.isnan(result.lift_height) else (
        f", lifted {100 * result.lift_height:.1f} cm"
    )  # fmt: skip
    outcome = "succeeded" if result.success else f"failed at the {result.stage} stage"
    return Reply(
        True,
        f"trial {trial_id} of grasp #{int(index) + 1} on {name} for {task or 'lift and hold'} "
        f"{outcome}{lift}",
        {
            "image": image,
            "stage": str(result.stage),
            "success": bool(result.success),
            "trial_id": trial_id,
        },
    )
