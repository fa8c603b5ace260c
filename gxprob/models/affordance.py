"""Affordance induction (paper 000, sec. III-B): does an object afford a task, from its attributes?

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

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyro
import pyro.distributions as dist
import torch
from numpy.typing import ArrayLike

from gxprob.attributes.registry import Attribute
from gxprob.errors import ValidationError
from gxprob.models.base import (
    AttributeSpec,
    FloatArray,
    NormalStats,
    StreamingPosterior,
    Values,
    as_values,
    check_specs,
    normal_log_marginal,
    normal_log_predictive,
    specs_from_attributes,
)

__all__ = [
    "AffordanceBelief",
    "AffordanceModel",
    "AttributeEvidence",
    "Example",
    "RelevanceModel",
    "RuleDecision",
    "TransferByAttribute",
    "transfer_by_attribute",
]

Key = str | int


def _check_key(key: Any) -> Key:
    if isinstance(key, bool) or not isinstance(key, str | int) or key == "":
        raise ValidationError(f"an example key must be a non-empty str or an int, got {key!r}")
    return key


def _check_label(afforded: Any) -> bool:
    if not isinstance(afforded, bool | np.bool_):
        raise ValidationError(f"afforded must be True or False, got {afforded!r}")
    return bool(afforded)


def _values_to_json(x: Values) -> dict[str, list[float]]:
    return {k: [float(v) for v in a] for k, a in x.items()}


@dataclass(frozen=True)
class Example:
    """One labelled example: attribute values, current label, and whether it was ever negative."""

    x: Values
    afforded: bool
    ever_negative: bool


@dataclass(frozen=True)
class RuleDecision:
    """The outcome of TRANSFER BY ATTRIBUTE for one query.

    Attributes
    ----------
    affords : bool
        The rule's decision.
    nearest_positive, nearest_negative : dict name -> float
        Distance from the query to the nearest current positive / negative example (inf when none).
    irrelevant : dict name -> bool
        Attributes skipped by the forall (epsilon-irrelevance).
    """

    affords: bool
    nearest_positive: dict[str, float]
    nearest_negative: dict[str, float]
    irrelevant: dict[str, bool]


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


# ------------------------------------------------------------------------------------------------
# The rule
# ------------------------------------------------------------------------------------------------
class TransferByAttribute(StreamingPosterior):
    """The TRANSFER BY ATTRIBUTE rule over a keyed set of labelled examples.

    Examples are stored in growing arrays (one row per key, removal swaps in the last row), so an
    update is O(1) amortised plus one vectorised distance pass that keeps, per attribute, the count
    of (current positive, ever-negative) pairs within epsilon; the attribute is irrelevant while
    that count is positive. A query is one vectorised nearest-neighbour pass per attribute.

    The rule remembers which keys were ever shown as negatives, across :meth:`remove`: a relabel
    done as ``remove(key)`` then ``update(key, x, True)`` still knows the object was a negative
    (``remove(key, forget=True)`` drops that memory too).

    Parameters
    ----------
    attributes : sequence of Attribute
        Their ``distance`` and ``epsilon`` define the rule.
    """

    def __init__(self, attributes: Sequence[Attribute]) -> None:
        self._attributes = list(attributes)
        self._specs = specs_from_attributes(self._attributes)
        self._cap = 8
        self._n = 0
        self._X = {s.name: np.zeros((self._cap, s.dim)) for s in self._specs}
        self._pos = np.zeros(self._cap, dtype=bool)
        self._neg_ever = np.zeros(self._cap, dtype=bool)
        self._keys: list[Key] = []
        self._row: dict[Key, int] = {}
        self._pairs = {s.name: 0 for s in self._specs}
        self._shown_negative: dict[Key, None] = {}  # an ordered set of keys ever shown as negative

    # ------------------------------------------------------------------ storage
    def __len__(self) -> int:
        return self._n

    def __contains__(self, key: object) -> bool:
        return key in self._row

    def __iter__(self) -> Iterator[Key]:
        return iter(list(self._keys))

    def keys(self) -> list[Key]:
        """Keys of the stored examples (in storage order)."""
        return list(self._keys)

    def example(self, key: Key) -> Example:
        """The stored example of ``key``."""
        r = self._row_of(key)
        return Example(
            {s.name: self._X[s.name][r].copy() for s in self._specs},
            bool(self._pos[r]),
            bool(self._neg_ever[r]),
        )

    @property
    def n_positive(self) -> int:
        """Number of examples currently labelled afforded."""
        return int(self._pos[: self._n].sum())

    @property
    def n_negative(self) -> int:
        """Number of examples currently labelled not afforded."""
        return self._n - self.n_positive

    def _row_of(self, key: Key) -> int:
        try:
            return self._row[key]
        except (KeyError, TypeError):
            raise ValidationError(
                f"no example with key {key!r} for this task; known keys: {self._keys[:10]}"
            ) from None

    def _grow(self) -> None:
        self._cap *= 2
        for name, X in self._X.items():
            self._X[name] = np.concatenate([X, np.zeros_like(X)])
        self._pos = np.concatenate([self._pos, np.zeros_like(self._pos)])
        self._neg_ever = np.concatenate([self._neg_ever, np.zeros_like(self._neg_ever)])

    def _pair_delta(
        self, x: Values, pos: bool, neg_ever: bool, exclude: int | None
    ) -> dict[str, int]:
        """Coinciding (positive, ever-negative) pairs that one example forms with the others."""
        mask_pos = self._pos[: self._n].copy()
        mask_neg = self._neg_ever[: self._n].copy()
        if exclude is not None:
            mask_pos[exclude] = mask_neg[exclude] = False
        out = {}
        for a, s in zip(self._attributes, self._specs, strict=True):
            close = np.asarray(a.distance(self._X[s.name][: self._n], x[s.name])) <= s.epsilon
            out[s.name] = (
                (int(np.count_nonzero(close & mask_neg)) if pos else 0)
                + (int(np.count_nonzero(close & mask_pos)) if neg_ever else 0)
                + int(pos and neg_ever)
            )
        return out

    # ------------------------------------------------------------------ contract
    def update(
        self, key: Key, x: Mapping[str, ArrayLike], afforded: bool, *, was_negative: bool = False
    ) -> None:
        """Store (or supersede) the example ``key``.

        Parameters
        ----------
        key : str or int
            The object the example is about; a key already stored is superseded. A key once
            shown as a negative stays flagged as such (see the class docstring).
        x : dict name -> (dim,) array
            The object's attribute values.
        afforded : bool
            Its label for the task.
        was_negative : bool
            The object was shown as a negative for the task before (to rebuild from a history).
        """
        key = _check_key(key)
        values = as_values(x, self._specs, "attribute values")
        afforded = _check_label(afforded)
        neg_ever = (not afforded) or bool(was_negative) or key in self._shown_negative
        if key in self._row:
            self.remove(key)
        if neg_ever:
            self._shown_negative[key] = None
        for name, d in self._pair_delta(values, afforded, neg_ever, None).items():
            self._pairs[name] += d
        if self._n == self._cap:
            self._grow()
        r = self._n
        for name, v in values.items():
            self._X[name][r] = v
        self._pos[r] = afforded
        self._neg_ever[r] = neg_ever
        self._keys.append(key)
        self._row[key] = r
        self._n += 1

    def remove(self, key: Key, *, forget: bool = False) -> Example:
        """Withdraw the example ``key`` and return it.

        This exactly undoes :meth:`update` for every decision; the memory that ``key`` was shown
        as a negative survives unless ``forget`` is True (then the state is exactly as before).
        """
        r = self._row_of(key)
        ex = self.example(key)
        for name, d in self._pair_delta(ex.x, ex.afforded, ex.ever_negative, r).items():
            self._pairs[name] -= d
        last = self._n - 1
        if r != last:
            for X in self._X.values():
                X[r] = X[last]
            self._pos[r] = self._pos[last]
            self._neg_ever[r] = self._neg_ever[last]
            moved = self._keys[last]
            self._keys[r] = moved
            self._row[moved] = r
        for X in self._X.values():
            X[last] = 0.0
        self._pos[last] = self._neg_ever[last] = False
        self._keys.pop()
        del self._row[key]
        self._n = last
        if forget:
            self._shown_negative.pop(key, None)
        return ex

    def merge(self, other: TransferByAttribute) -> TransferByAttribute:
        """A new rule over the examples of both (a key in both must hold the same example)."""
        self._check_same_kind(other)
        if other._specs != self._specs:
            raise ValidationError("cannot merge rules over different attributes")
        out = TransferByAttribute.from_dict(self.to_dict(), self._attributes)
        for key in other._keys:
            ex = other.example(key)
            if key in out:
                mine = out.example(key)
                same = mine.afforded == ex.afforded and all(
                    np.array_equal(mine.x[k], ex.x[k]) for k in ex.x
                )
                if not same:
                    raise ValidationError(f"cannot merge: key {key!r} holds different examples")
                continue
            out.update(key, ex.x, ex.afforded, was_negative=ex.ever_negative)
        for key in other._shown_negative:
            out._shown_negative[key] = None
            if key in out and not out._neg_ever[out._row[key]]:
                ex = out.example(key)  # now known to have been a negative: re-file it
                out.update(key, ex.x, ex.afforded)
        return out

    def get(self) -> dict[str, bool]:
        """Irrelevance of each attribute ``{name: bool}`` (the state the rule has learned)."""
        return self.irrelevant

    @property
    def irrelevant(self) -> dict[str, bool]:
        """``{name: True}`` for attributes skipped by the forall (epsilon-irrelevance)."""
        return {name: c > 0 for name, c in self._pairs.items()}

    def decide(self, x: Mapping[str, ArrayLike]) -> RuleDecision:
        """Apply the rule to the query ``x`` (one vectorised distance pass per attribute)."""
        values = as_values(x, self._specs, "query attribute values")
        pos = self._pos[: self._n]
        irrelevant = self.irrelevant
        near_pos: dict[str, float] = {}
        near_neg: dict[str, float] = {}
        ok = self._n > 0 and bool(pos.any())
        for a, s in zip(self._attributes, self._specs, strict=True):
            d = np.asarray(a.distance(self._X[s.name][: self._n], values[s.name]), dtype=np.float64)
            near_pos[s.name] = float(d[pos].min()) if pos.any() else math.inf
            near_neg[s.name] = float(d[~pos].min()) if (~pos).any() else math.inf
            ok = ok and (irrelevant[s.name] or near_pos[s.name] <= near_neg[s.name])
        return RuleDecision(bool(ok), near_pos, near_neg, irrelevant)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """Snapshot of the examples (keys, values, labels, ever-negative flags)."""
        return {
            "kind": "transfer_by_attribute",
            "attributes": [s.to_dict() for s in self._specs],
            "shown_negative": list(self._shown_negative),
            "examples": [
                {
                    "key": k,
                    "x": _values_to_json(self.example(k).x),
                    "afforded": bool(self._pos[r]),
                    "ever_negative": bool(self._neg_ever[r]),
                }
                for r, k in enumerate(self._keys)
            ],
        }

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], attributes: Sequence[Attribute]
    ) -> TransferByAttribute:
        """Restore :meth:`to_dict` output with the same ``attributes``."""
        out = cls(attributes)
        check_specs(data["attributes"], out._specs, "rule")
        out._shown_negative = dict.fromkeys(data.get("shown_negative", []))
        for e in data["examples"]:
            out.update(e["key"], e["x"], bool(e["afforded"]), was_negative=bool(e["ever_negative"]))
        return out


def transfer_by_attribute(
    query: Mapping[str, ArrayLike],
    positives: Sequence[Mapping[str, ArrayLike]],
    negatives: Sequence[Mapping[str, ArrayLike]],
    attributes: Sequence[Attribute],
    *,
    former_negatives: Sequence[Mapping[str, ArrayLike]] = (),
) -> RuleDecision:
    """TRANSFER BY ATTRIBUTE (paper 000, sec. III-B) on explicit lists of examples.

    Parameters
    ----------
    query : dict name -> (dim,) array
        Attribute values of O_s.
    positives, negatives : sequence of dict name -> (dim,) array
        Examples observed during T and during not-T.
    attributes : sequence of Attribute
    former_negatives : sequence of dict, optional
        Positives that were shown as negatives before (relabelled); they count as positives and as
        shown negatives for the epsilon-irrelevance.
    """
    rule = TransferByAttribute(attributes)
    for i, x in enumerate(positives):
        rule.update(f"p{i}", x, True)
    for i, x in enumerate(negatives):
        rule.update(f"n{i}", x, False)
    for i, x in enumerate(former_negatives):
        rule.update(f"f{i}", x, True, was_negative=True)
    return rule.decide(query)


# ------------------------------------------------------------------------------------------------
# The Bayesian relevance model
# ------------------------------------------------------------------------------------------------
class RelevanceModel(StreamingPosterior):
    r"""Bayesian attribute relevance and label prediction for one task.

    Generative model, per attribute k (independently; all densities isotropic per dimension)::

        theta ~ Beta(1, 1);  y_i ~ Bernoulli(theta)                   (label of example i)
        r_k ~ Bernoulli(rho0)                                         (does T depend on A_k?)
        r_k = 1:  mu_pos, mu_neg ~ N(m0, s0^2 I);  x_ik ~ N(mu_{y_i}, tau_k^2 I)
        r_k = 0:  mu ~ N(m0, s0^2 I);              x_ik ~ N(mu, sigma_pop^2 I)

    with ``m0`` the middle of the attribute's range, ``tau_k = Attribute.scale`` (a class is
    concentrated) and ``s0 = sigma_pop = width / sqrt(12)``, the standard deviation of a uniform
    distribution over the range: without knowledge of the task, class centres and the population
    itself spread like values drawn anywhere in the range. For the model to mean anything
    ``tau_k`` should be well below ``sigma_pop``.

    Relevance posterior: the marginal likelihoods are closed-form Gaussians of the per-class
    statistics ``(n, sum x, sum x^2)`` (:func:`~gxprob.models.base.normal_log_marginal`)::

        logit P(r_k = 1 | D) = logit rho0 + log p(D_k^+ | tau) + log p(D_k^- | tau)
                                          - log p(D_k | sigma_pop)

    Predictive probability of a query x (derived from the joint): the labels are exchangeable and
    the attributes independent given the labels, so

        P(y, x | D) ∝ P(y | y_D) prod_k p(x_k | y, D_k),   P(y | y_D) = (n_y + 1) / (n + 2)

    and, since ``p(D_k, x_k | y) = sum_r P(r) p(D_k, x_k | y, r)`` and ``p(D_k)`` does not depend
    on y,

        p(x_k | y, D_k) = P(r_k = 1 | D_k) p(x_k | D_k^y, tau)
                        + P(r_k = 0 | D_k) p(x_k | D_k, sigma_pop)

    with the Gaussian posterior predictives :func:`~gxprob.models.base.normal_log_predictive`. The
    irrelevant term does not depend on y, so an irrelevant attribute cancels out of the decision.
    Everything is O(1) per update and per query.

    Parameters
    ----------
    attributes : sequence of Attribute
    prior_relevance : float
        ``rho0`` in (0, 1).
    """

    def __init__(self, attributes: Sequence[Attribute], *, prior_relevance: float = 0.5) -> None:
        self._attributes = list(attributes)
        self._specs = specs_from_attributes(self._attributes)
        rho0 = float(prior_relevance)
        if not 0.0 < rho0 < 1.0:
            raise ValidationError(f"prior_relevance must lie in (0, 1), got {prior_relevance!r}")
        self.prior_relevance = rho0
        self._pos = {s.name: NormalStats(s.dim) for s in self._specs}
        self._neg = {s.name: NormalStats(s.dim) for s in self._specs}

    def _hyper(self, s: AttributeSpec) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(m0, s0, tau, sigma_pop)`` of an attribute, each (dim,)."""
        pop = np.asarray(s.population_std)
        return np.asarray(s.population_mean), pop, np.asarray(s.scale), pop

    @property
    def n_positive(self) -> int:
        """Number of afforded examples."""
        return self._pos[self._specs[0].name].n

    @property
    def n_negative(self) -> int:
        """Number of not-afforded examples."""
        return self._neg[self._specs[0].name].n

    def update(self, x: Mapping[str, ArrayLike], afforded: bool) -> None:
        """Condition on one labelled example (O(1) per attribute)."""
        values = as_values(x, self._specs, "attribute values")
        side = self._pos if _check_label(afforded) else self._neg
        for name, v in values.items():
            side[name].add(v)

    def remove(self, x: Mapping[str, ArrayLike], afforded: bool) -> None:
        """Exactly undo :meth:`update` with the same example."""
        values = as_values(x, self._specs, "attribute values")
        side = self._pos if _check_label(afforded) else self._neg
        if side[self._specs[0].name].n == 0:
            raise ValidationError(
                f"no {'afforded' if afforded else 'not-afforded'} example to remove; add it first"
            )
        for name, v in values.items():
            side[name].sub(v)

    def merge(self, other: RelevanceModel) -> RelevanceModel:
        """A new model conditioned on the examples of both."""
        self._check_same_kind(other)
        if other._specs != self._specs or other.prior_relevance != self.prior_relevance:
            raise ValidationError(
                "cannot merge relevance models with different attributes or priors"
            )
        out = RelevanceModel(self._attributes, prior_relevance=self.prior_relevance)
        out._pos = {k: self._pos[k] + other._pos[k] for k in self._pos}
        out._neg = {k: self._neg[k] + other._neg[k] for k in self._neg}
        return out

    def log_odds(self) -> dict[str, float]:
        """``logit P(r_k = 1 | D)`` per attribute."""
        out = {}
        logit0 = math.log(self.prior_relevance) - math.log1p(-self.prior_relevance)
        for s in self._specs:
            m0, s0, tau, pop = self._hyper(s)
            pos, neg = self._pos[s.name], self._neg[s.name]
            rel = normal_log_marginal(pos, m0, s0, tau) + normal_log_marginal(neg, m0, s0, tau)
            irr = normal_log_marginal(pos + neg, m0, s0, pop)
            out[s.name] = logit0 + rel - irr
        return out

    def get(self) -> dict[str, float]:
        """Relevance posterior ``{name: P(r_k = 1 | D)}``."""
        return {k: float(_sigmoid(v)) for k, v in self.log_odds().items()}

    def predict(self, x: Mapping[str, ArrayLike]) -> float:
        """Predictive probability ``P(y = 1 | x, D)`` that an object with attributes x affords T."""
        values = as_values(x, self._specs, "query attribute values")
        log_odds = self.log_odds()
        log_p = np.array([math.log(self.n_negative + 1.0), math.log(self.n_positive + 1.0)])
        for s in self._specs:
            m0, s0, tau, pop = self._hyper(s)
            v = values[s.name]
            lo = log_odds[s.name]
            log_r1, log_r0 = -np.logaddexp(0.0, -lo), -np.logaddexp(0.0, lo)
            irr = log_r0 + normal_log_predictive(
                v, self._pos[s.name] + self._neg[s.name], m0, s0, pop
            )
            for y, stats in ((0, self._neg[s.name]), (1, self._pos[s.name])):
                rel = log_r1 + normal_log_predictive(v, stats, m0, s0, tau)
                log_p[y] += np.logaddexp(rel, irr)
        return float(_sigmoid(log_p[1] - log_p[0]))

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable snapshot of the O(1) statistics."""
        return {
            "kind": "relevance",
            "attributes": [s.to_dict() for s in self._specs],
            "prior_relevance": self.prior_relevance,
            "positive": {k: v.to_dict() for k, v in self._pos.items()},
            "negative": {k: v.to_dict() for k, v in self._neg.items()},
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], attributes: Sequence[Attribute]) -> RelevanceModel:
        """Restore :meth:`to_dict` output with the same ``attributes``."""
        if data.get("kind") != "relevance":
            raise ValidationError(f"not a relevance-model snapshot (kind={data.get('kind')!r})")
        out = cls(attributes, prior_relevance=data["prior_relevance"])
        check_specs(data["attributes"], out._specs, "relevance model")
        out._pos = {
            s.name: NormalStats.from_dict(data["positive"][s.name], s.dim) for s in out._specs
        }
        out._neg = {
            s.name: NormalStats.from_dict(data["negative"][s.name], s.dim) for s in out._specs
        }
        return out

    # ------------------------------------------------------------------ Pyro model
    def model(
        self,
        values: Mapping[str, torch.Tensor] | None = None,
        labels: torch.Tensor | None = None,
        n_examples: int | None = None,
    ) -> dict[str, torch.Tensor]:
        """The generative model as a Pyro program (float64; vectorisable by an outer plate).

        Parameters
        ----------
        values : dict name -> (N, dim) tensor, optional
            Observed attribute values (sites named after the attributes).
        labels : (N,) tensor of 0./1., optional
            Observed labels (site ``"afforded"``).
        n_examples : int, optional
            N when nothing is observed.

        Returns
        -------
        dict name -> tensor
            The relevance indicators (sites ``"relevant_<name>"``).
        """
        if labels is not None:
            n = int(labels.shape[-1])
        elif values is not None:
            n = int(next(iter(values.values())).shape[0])
        else:
            n = 1 if n_examples is None else int(n_examples)
        f64 = torch.float64
        one = torch.ones((), dtype=f64)
        theta = pyro.sample("label_rate", dist.Beta(one, one))
        examples = pyro.plate("examples", n, dim=-1)
        with examples:
            y = pyro.sample("afforded", dist.Bernoulli(theta), obs=labels)
        relevant: dict[str, torch.Tensor] = {}
        for s in self._specs:
            m0, s0, tau, pop = (torch.as_tensor(a, dtype=f64) for a in self._hyper(s))
            r = pyro.sample(f"relevant_{s.name}", dist.Bernoulli(self.prior_relevance * one))
            prior = dist.Normal(m0, s0).to_event(1)
            mu_pos = pyro.sample(f"{s.name}_mu_pos", prior)
            mu_neg = pyro.sample(f"{s.name}_mu_neg", prior)
            mu_pop = pyro.sample(f"{s.name}_mu_pop", prior)
            is_rel = r.unsqueeze(-1) > 0.5
            loc = torch.where(is_rel, torch.where(y.unsqueeze(-1) > 0.5, mu_pos, mu_neg), mu_pop)
            scale = torch.where(is_rel, tau, pop)
            obs = None if values is None else values[s.name]
            with examples:
                pyro.sample(s.name, dist.Normal(loc, scale).to_event(1), obs=obs)
            relevant[s.name] = r
        return relevant


def _sigmoid(z: float) -> float:
    return 1.0 / (1.0 + math.exp(-z)) if z >= 0 else math.exp(z) / (1.0 + math.exp(z))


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
    """

    def __init__(
        self, attributes: Sequence[Attribute], task: str = "", *, prior_relevance: float = 0.5
    ) -> None:
        self.task = str(task)
        self.rule = TransferByAttribute(attributes)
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
        key = _check_key(key)
        values = as_values(x, self.rule._specs, "attribute values")
        afforded = _check_label(afforded)
        old = self.rule.example(key) if key in self.rule else None
        self.rule.update(key, values, afforded, was_negative=was_negative)
        if old is not None:
            self.relevance.remove(old.x, old.afforded)
        self.relevance.update(values, afforded)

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
    ) -> AffordanceModel:
        """Rebuild from statistics and the example set ``(key, x, afforded, ever_negative)``.

        The statistics are taken as given (no O(N) refit); ``verify=True`` refits them from the
        examples and raises :class:`~gxprob.errors.ValidationError` when they disagree (beyond
        1e-9 relative), i.e. when the snapshot is stale.
        """
        out = cls.__new__(cls)
        out.task = str(task)
        out.relevance = RelevanceModel.from_dict(stats, attributes)
        out.rule = TransferByAttribute(attributes)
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
