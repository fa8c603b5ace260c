"""Pyro models with incremental posteriors (update / remove / merge / get, paper 000 sec. III-IV).

The names below are imported on first use, so importing one model does not import the others.
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "AffordanceBelief": "gxprob.models.affordance",
    "AffordanceModel": "gxprob.models.affordance",
    "AttributeBelief": "gxprob.models.attribute_belief",
    "AttributeEvidence": "gxprob.models.affordance",
    "EllipseRobustness": "gxprob.models.robustness",
    "PrototypeDictionary": "gxprob.models.prototypes",
    "RelevanceModel": "gxprob.models.relevance",
    "RuleDecision": "gxprob.models.induction",
    "StreamingPosterior": "gxprob.models.base",
    "TaskConstraint": "gxprob.models.task_constraint",
    "TaskConstraintModel": "gxprob.models.task_constraint",
    "TransferByAttribute": "gxprob.models.induction",
    "transfer_by_attribute": "gxprob.models.induction",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module_name = _EXPORTS.get(name)
    if module_name is None:
        raise AttributeError(f"module 'gxprob.models' has no attribute {name!r}")
    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
