"""Planning: grasps (Grasp, GraspSet), the task-grasp planner of paper 000 (eq. 8-11) and the
decomposition of paper 001 (``gxprob.decomposition``). Names load on first use."""

from __future__ import annotations

from gxprob._lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "Grasp": "gxprob.grasp",
    "GraspSet": "gxprob.grasp",
    "Planner": "gxprob.planning.planner",
    "PlannerConfig": "gxprob.planning.planner",
    "as_grasp": "gxprob.grasp",
    "plan": "gxprob.planning.api",
    "plan_monte_carlo": "gxprob.planning.baseline",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
