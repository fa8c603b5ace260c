"""Planning: grasps (Grasp, GraspSet), the task-grasp planner of paper 000 (eq. 8-11) and the
decomposition of paper 001 (``gxprob.planning.decomposition``). Names load on first use."""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    "Grasp": "gxprob.planning.grasp",
    "GraspSet": "gxprob.planning.graspset",
    "Planner": "gxprob.planning.planner",
    "PlannerConfig": "gxprob.planning.planner",
    "as_grasp": "gxprob.planning.grasp",
    "plan": "gxprob.planning.api",
    "plan_monte_carlo": "gxprob.planning.baseline",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module_name = _EXPORTS.get(name)
    if module_name is None:
        raise AttributeError(f"module 'gxprob.planning' has no attribute {name!r}")
    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
