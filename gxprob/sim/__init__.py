"""PyBullet simulation for grasp evaluation: scenes, a parallel-jaw hand, a depth camera, trials,
robustness sweeps and trial campaigns.

``from gxprob import sim`` is light: the names below load on first use, and pybullet only when a
scene is built.
"""

from __future__ import annotations

import importlib
from typing import Any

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
    "SweepResult": "gxprob.sim.robustness",
    "TrialConfig": "gxprob.sim.config",
    "TrialJob": "gxprob.sim.jobs",
    "TrialResult": "gxprob.sim.result",
    "run_trials": "gxprob.sim.campaign",
    "sweep": "gxprob.sim.robustness",
    "sweep_jobs": "gxprob.sim.robustness",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module_name = _EXPORTS.get(name)
    if module_name is None:
        raise AttributeError(f"module 'gxprob.sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
