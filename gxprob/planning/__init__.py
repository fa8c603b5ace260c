"""Planning: the task-grasp planner of Hjelm et al. 2014 (eq. 8-11) as target (``PlanTarget``), samplers
(``ImportanceSampler``, ``MonteCarloSampler``), selection and the ``Planner`` facade; the plan query
of a knowledge base is :func:`gxprob.knowledge.planning.plan`. Names load on first use."""

from __future__ import annotations

from typing import Any

from gxprob._lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "DensityConfig": "gxprob.planning.config",
    "EscalationConfig": "gxprob.planning.config",
    "FeasibilityConfig": "gxprob.planning.config",
    "Grasp": "gxprob.grasp",
    "GraspSet": "gxprob.grasp",
    "ImportanceSampler": "gxprob.planning.samplers",
    "MonteCarloSampler": "gxprob.planning.samplers",
    "Particles": "gxprob.planning.samplers",
    "PlanTarget": "gxprob.planning.target",
    "Planner": "gxprob.planning.planner",
    "PlannerConfig": "gxprob.planning.config",
    "ProposalConfig": "gxprob.planning.config",
    "Sampler": "gxprob.planning.samplers",
    "SelectionConfig": "gxprob.planning.config",
    "as_grasp": "gxprob.grasp",
    "plan_monte_carlo": "gxprob.planning.baseline",
    "select": "gxprob.planning.selection",
}

__all__ = sorted(_EXPORTS)

_getattr, __dir__ = lazy_exports(__name__, _EXPORTS, globals())


def __getattr__(name: str) -> Any:
    if name == "plan":  # moved up to the knowledge base (kept one release)
        from gxprob._compat import moved

        return moved("gxprob.planning.plan", "gxprob.knowledge.planning.plan")
    return _getattr(name)
