"""PyBullet simulation for grasp evaluation: scenes, a parallel-jaw hand, a depth camera, trials and
their registry of tasks, robustness sweeps and trial campaigns.

``from gxprob import sim`` is light: the names below load on first use, and pybullet only when a
scene is built.
"""

from __future__ import annotations

from gxprob._lazy import lazy_exports

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "Camera": "gxprob.sim.camera",
    "DepthFrame": "gxprob.sim.camera",
    "Gripper": "gxprob.sim.gripper",
    "GraspNoise": "gxprob.sim.config",
    "ObjectSpec": "gxprob.sim.jobs",
    "Scene": "gxprob.sim.scene",
    "SceneCache": "gxprob.sim.jobs",
    "SceneObject": "gxprob.sim.scene",
    "SceneSpec": "gxprob.sim.jobs",
    "SimTask": "gxprob.sim.tasks",
    "SweepResult": "gxprob.sim.perturbation",
    "TrialConfig": "gxprob.sim.config",
    "TrialJob": "gxprob.sim.jobs",
    "TrialResult": "gxprob.sim.result",
    "get_task": "gxprob.sim.tasks",
    "register_task": "gxprob.sim.tasks",
    "run_trials": "gxprob.sim.campaign",
    "sweep": "gxprob.sim.perturbation",
    "sweep_jobs": "gxprob.sim.perturbation",
    "task_names": "gxprob.sim.tasks",
    "unregister_task": "gxprob.sim.tasks",
    "ycb_object": "gxprob.sim.ycb",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
