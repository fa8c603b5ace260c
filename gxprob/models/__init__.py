"""Pyro models with incremental posteriors (update / remove / merge / get, Hjelm et al. 2014 sec. III-IV).

The names below are imported on first use, so importing one model does not import the others.
"""

from __future__ import annotations

from gxprob._lazy import lazy_exports

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "AffordanceBelief": "gxprob.models.affordance",
    "AffordanceModel": "gxprob.models.affordance",
    "AttributeBelief": "gxprob.models.attribute_belief",
    "AttributeEvidence": "gxprob.models.affordance",
    "EllipseRobustness": "gxprob.models.ellipse_robustness",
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


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
