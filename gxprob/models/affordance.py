"""Affordance induction (Hjelm et al. 2014, sec. III-B): does an object afford a task, from its attributes?

Two models of the same labelled examples, side by side:

* :class:`TransferByAttribute`, the paper's rule exactly as its algorithm box states: O_s affords T
  iff for every relevant attribute i, ``D(nearest positive_i, s_i) <= D(nearest negative_i, s_i)``.
  An attribute is irrelevant (skipped by the forall) when some current positive example lies within
  ``Attribute.epsilon`` of an example that was shown as a negative for T, including a negative that
  was later relabelled positive: that is how the paper disproves elongation for pouring, by
  relabelling the mashed potato. With no negatives every relevant attribute passes; with no
  positives nothing is afforded.
* :class:`RelevanceModel`, a Bayesian model with a relevance variable per attribute, whose posterior
  each example updates in O(1) and which gives a predictive probability of the label.

:class:`AffordanceModel` holds both, keyed by object, and answers :meth:`AffordanceModel.predict`
with an :class:`AffordanceBelief`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gxprob.attributes.registry import Attribute
from gxprob.errors import ValidationError
from gxprob.models.base import (
    AttributeSpec,
    StreamingPosterior,
    Values,
    as_values,
    check_key,
    check_label,
)
from gxprob.models.induction import (
    Example,
    Key,
    TransferByAttribute,
)
from gxprob.models.relevance import RelevanceModel

__all__ = ["AffordanceBelief", "AffordanceModel", "AttributeEvidence"]


@dataclass(frozen=True)
class AttributeEvidence:
    """What one attribute says about a query.

    Attributes
    ----------
    nearest_positive, nearest_negative : float
        Distances to the nearest positive / negative example (inf when there is none).
    relevance : float
        Posterior probability that the task depends on this attribute (Bayesian model).
    irrelevant_by_rule : bool
        The rule skips this attribute (a positive coincides with a negative within epsilon).
    """

    nearest_positive: float
    nearest_negative: float
    relevance: float
    irrelevant_by_rule: bool

    @property
    def passes_rule(self) -> bool:
        """It does not veto the rule: irrelevant, or nearer a positive than a negative."""
        return self.irrelevant_by_rule or self.nearest_positive <= self.nearest_negative


@dataclass(frozen=True)
class AffordanceBelief:
    """Does an object afford a task? The answer of :meth:`AffordanceModel.predict`.

    Attributes
    ----------
    task : str
    probability : float
        Bayesian predictive probability that the object affords the task.
    decision : bool
        ``probability > 0.5``.
    rule_decision : bool
        The decision of the paper's TRANSFER BY ATTRIBUTE rule.
    evidence : dict name -> AttributeEvidence
    """

    task: str
    probability: float
    decision: bool
    rule_decision: bool
    evidence: dict[str, AttributeEvidence] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (distances may be ``inf``)."""
        return {
            "task": self.task,
            "probability": self.probability,
            "decision": self.decision,
            "rule_decision": self.rule_decision,
            "evidence": {k: vars(v).copy() for k, v in self.evidence.items()},
        }


def _checked_values(x: Mapping[str, ArrayLike], specs: Sequence[AttributeSpec]) -> Values:
    """:func:`~gxprob.models.base.as_values` of ``x``, with a fast path for what a knowledge base
    passes at every teach: finite ``(dim,)`` float64 arrays (an attribute belief's mean), taken
    as they are; anything else goes through ``as_values`` (its conversion and its errors)."""
    if isinstance(x, Mapping):
        out: Values = {}
        for s in specs:
            v = x.get(s.name)
            if (
                type(v) is not np.ndarray
                or v.dtype != np.float64
                or v.shape != (s.dim,)
                or not np.isfinite(v).all()
            ):
                return as_values(x, specs, "attribute values")
            out[s.name] = v
        return out
    return as_values(x, specs, "attribute values")


# ------------------------------------------------------------------------------------------------
# Both together
# ------------------------------------------------------------------------------------------------
class AffordanceModel(StreamingPosterior):
    """Affordance of one task: the rule and the Bayesian model over the same keyed examples.

    The Bayesian statistics are O(1) per update and serialisable on their own
    (:meth:`stats_to_dict`): a knowledge base snapshots them and rebuilds the example set of the
    rule from its demonstration table (:meth:`from_stats`).

    Parameters
    ----------
    attributes : sequence of Attribute
    task : str
        Name of the task (reported in the beliefs).
    prior_relevance : float
        Prior probability ``rho0`` that the task depends on an attribute.
    deferred_counts : bool
        The rule counts its epsilon pairs when first asked rather than at every update
        (:class:`~gxprob.models.induction.TransferByAttribute`; the same answers).
    """

    def __init__(
        self,
        attributes: Sequence[Attribute],
        task: str = "",
        *,
        prior_relevance: float = 0.5,
        deferred_counts: bool = False,
    ) -> None:
        self.task = str(task)
        self.rule = TransferByAttribute(attributes, deferred_counts=deferred_counts)
        self.relevance = RelevanceModel(attributes, prior_relevance=prior_relevance)

    def __len__(self) -> int:
        return len(self.rule)

    def __contains__(self, key: object) -> bool:
        return key in self.rule

    def __iter__(self) -> Iterator[Key]:
        return iter(self.rule)

    def keys(self) -> list[Key]:
        """Keys of the stored examples."""
        return self.rule.keys()

    def example(self, key: Key) -> Example:
        """The stored example of ``key``."""
        return self.rule.example(key)

    def update(
        self, key: Key, x: Mapping[str, ArrayLike], afforded: bool, *, was_negative: bool = False
    ) -> None:
        """Store the labelled example ``key``; a stored key is superseded (remove + update).

        Parameters
        ----------
        key : str or int
            The object.
        x : dict name -> (dim,) array
            Its attribute values (for example the attribute belief's posterior mean).
        afforded : bool
            Its label for the task.
        was_negative : bool
            It was shown as a negative for the task before (when rebuilding from a history).
        """
        key = check_key(key)
        values = _checked_values(x, self.rule._specs)
        afforded = check_label(afforded)
        old = self.rule.example(key) if key in self.rule else None
        self.rule._store(key, values, afforded, bool(was_negative))
        if old is not None:
            self.relevance._sub(old.x, old.afforded)
        self.relevance._add(values, afforded)

    def relabel(self, key: Key, afforded: bool) -> None:
        """Change the label of a stored example (remove + update, keeping its values)."""
        self.update(key, self.rule.example(key).x, afforded)

    def remove(self, key: Key, *, forget: bool = False) -> Example:
        """Withdraw the example ``key`` and return it (undoes :meth:`update` exactly).

        The rule keeps the memory that ``key`` was shown as a negative, so that a relabel done as
        ``remove`` + ``update`` keeps its epsilon-irrelevance; ``forget=True`` drops it as well.
        """
        ex = self.rule.remove(key, forget=forget)
        self.relevance.remove(ex.x, ex.afforded)
        return ex

    def merge(self, other: AffordanceModel) -> AffordanceModel:
        """A new model over the examples of both (shared keys must hold the same example)."""
        self._check_same_kind(other)
        out = AffordanceModel.__new__(AffordanceModel)
        out.task = self.task
        out.rule = self.rule.merge(other.rule)
        shared = [k for k in other.rule if k in self.rule]
        relevance = self.relevance.merge(other.relevance)
        for k in shared:  # counted twice by the statistics merge
            ex = other.rule.example(k)
            relevance.remove(ex.x, ex.afforded)
        out.relevance = relevance
        return out

    def get(self) -> dict[str, float]:
        """Relevance posterior ``{name: P(r_k = 1 | D)}`` of the Bayesian model."""
        return self.relevance.get()

    @property
    def irrelevant(self) -> dict[str, bool]:
        """Attributes the rule holds irrelevant (epsilon-irrelevance)."""
        return self.rule.irrelevant

    def predict(self, x: Mapping[str, ArrayLike]) -> AffordanceBelief:
        """Does an object with attribute values ``x`` afford the task?"""
        decision = self.rule.decide(x)
        probability = self.relevance.predict(x)
        relevance = self.relevance.get()
        evidence = {
            name: AttributeEvidence(
                decision.nearest_positive[name],
                decision.nearest_negative[name],
                relevance[name],
                decision.irrelevant[name],
            )
            for name in relevance
        }
        return AffordanceBelief(
            self.task, probability, probability > 0.5, decision.affords, evidence
        )

    # ------------------------------------------------------------------ serialisation
    def stats_to_dict(self) -> dict[str, Any]:
        """JSON-serialisable snapshot of the O(1) Bayesian statistics only."""
        return self.relevance.to_dict()

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable snapshot of the statistics and the examples."""
        return {
            "kind": "affordance",
            "task": self.task,
            "stats": self.stats_to_dict(),
            "rule": self.rule.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], attributes: Sequence[Attribute]) -> AffordanceModel:
        """Restore :meth:`to_dict` output with the same ``attributes``."""
        if data.get("kind") != "affordance":
            raise ValidationError(f"not an affordance snapshot (kind={data.get('kind')!r})")
        out = cls.__new__(cls)
        out.task = str(data["task"])
        out.rule = TransferByAttribute.from_dict(data["rule"], attributes)
        out.relevance = RelevanceModel.from_dict(data["stats"], attributes)
        return out

    @classmethod
    def from_stats(
        cls,
        stats: Mapping[str, Any],
        examples: Iterable[tuple[Key, Mapping[str, ArrayLike], bool, bool]],
        attributes: Sequence[Attribute],
        task: str = "",
        *,
        verify: bool = False,
        deferred_counts: bool = False,
    ) -> AffordanceModel:
        """Rebuild from statistics and the example set ``(key, x, afforded, ever_negative)``.

        The statistics are taken as given (no O(N) refit); ``verify=True`` refits them from the
        examples and raises :class:`~gxprob.errors.ValidationError` when they disagree (beyond
        1e-9 relative), i.e. when the snapshot is stale; ``deferred_counts`` as in the class.
        """
        out = cls.__new__(cls)
        out.task = str(task)
        out.relevance = RelevanceModel.from_dict(stats, attributes)
        out.rule = TransferByAttribute(attributes, deferred_counts=deferred_counts)
        for key, x, afforded, ever_negative in examples:
            out.rule.update(key, x, afforded, was_negative=ever_negative)
        if verify:
            refit = RelevanceModel(attributes, prior_relevance=out.relevance.prior_relevance)
            for key in out.rule:
                ex = out.rule.example(key)
                refit.update(ex.x, ex.afforded)
            for side in ("_pos", "_neg"):
                for name, st in getattr(refit, side).items():
                    mine = getattr(out.relevance, side)[name]
                    ok = st.n == mine.n and all(
                        np.allclose(a, b, rtol=1e-9, atol=1e-12)
                        for a, b in ((st.s1, mine.s1), (st.s2, mine.s2))
                    )
                    if not ok:
                        raise ValidationError(
                            f"the affordance statistics of {name!r} disagree with the example set; "
                            "rebuild the model from the demonstration history"
                        )
        return out

    def __repr__(self) -> str:
        return (
            f"AffordanceModel(task={self.task!r}, positives={self.rule.n_positive}, "
            f"negatives={self.rule.n_negative})"
        )
