"""Bayesian relevance of each attribute to a task (beside the rule of Hjelm et al. 2014, sec. III-B).

Per task and attribute a relevance variable chooses between "the label matters" (afforded and
not-afforded examples form two concentrated classes) and "it does not" (all examples spread like
household objects in general); each example updates the posterior in O(1) through per-class
sufficient statistics, and the model gives a predictive probability of the label.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from gxprob.attributes.registry import Attribute
from gxprob.errors import ValidationError
from gxprob.models.base import (
    AttributeSpec,
    FloatArray,
    NormalStats,
    StreamingPosterior,
    as_values,
    cached_specs,
    check_label,
    check_specs,
    normal_log_marginal,
    normal_log_predictive,
)

if TYPE_CHECKING:
    import torch

__all__ = ["RelevanceModel", "attribute_log_predictives", "batch_posterior", "predict_batch"]

_LOG_2PI = math.log(2.0 * math.pi)


# ------------------------------------------------------------------------------------------------
# The Bayesian relevance model
# ------------------------------------------------------------------------------------------------
class RelevanceModel(StreamingPosterior):
    r"""Bayesian attribute relevance and label prediction for one task.

    Generative model, per attribute k (independently; all densities isotropic per dimension)::

        theta ~ Beta(1, 1);  y_i ~ Bernoulli(theta)                   (label of example i)
        r_k ~ Bernoulli(rho0)                                         (does T depend on A_k?)
        r_k = 1:  mu_pos, mu_neg ~ N(m0, s0^2 I);  x_ik ~ N(mu_{y_i}, tau_{k,y_i}^2 I)
        r_k = 0:  mu ~ N(m0, s0^2 I);              x_ik ~ N(mu, sigma_pop^2 I)

    with ``m0`` the middle of the attribute's range, ``tau_{k,1} = Attribute.scale`` (a class is
    concentrated), ``tau_{k,0} = Attribute.negative_scale`` (by default the same: the paper's
    negatives form a class too; a one-sided attribute lets them spread like the population) and ``s0 = sigma_pop = width / sqrt(12)``, the standard deviation of a uniform
    distribution over the range: without knowledge of the task, class centres and the population
    itself spread like values drawn anywhere in the range. For the model to mean anything
    ``tau_k`` should be well below ``sigma_pop``.

    Relevance posterior: the marginal likelihoods are closed-form Gaussians of the per-class
    statistics ``(n, sum x, sum x^2)`` (:func:`~gxprob.models.base.normal_log_marginal`)::

        logit P(r_k = 1 | D) = logit rho0 + log p(D_k^+ | tau_{k,1}) + log p(D_k^- | tau_{k,0})
                                          - log p(D_k | sigma_pop)

    Predictive probability of a query x (derived from the joint): the labels are exchangeable and
    the attributes independent given the labels, so

        P(y, x | D) ∝ P(y | y_D) prod_k p(x_k | y, D_k),   P(y | y_D) = (n_y + 1) / (n + 2)

    and, since ``p(D_k, x_k | y) = sum_r P(r) p(D_k, x_k | y, r)`` and ``p(D_k)`` does not depend
    on y,

        p(x_k | y, D_k) = P(r_k = 1 | D_k) p(x_k | D_k^y, tau_{k,y})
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
        self._specs = cached_specs(self._attributes)[0]
        rho0 = float(prior_relevance)
        if not 0.0 < rho0 < 1.0:
            raise ValidationError(f"prior_relevance must lie in (0, 1), got {prior_relevance!r}")
        self.prior_relevance = rho0
        self._pos = {s.name: NormalStats(s.dim) for s in self._specs}
        self._neg = {s.name: NormalStats(s.dim) for s in self._specs}

    def _hyper(
        self, s: AttributeSpec
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(m0, s0, tau_pos, tau_neg, sigma_pop)`` of an attribute, each (dim,)."""
        pop = np.asarray(s.population_std)
        return (
            np.asarray(s.population_mean),
            pop,
            np.asarray(s.scale),
            np.asarray(s.negative_scale),
            pop,
        )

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
        self._add(as_values(x, self._specs, "attribute values"), check_label(afforded))

    def _add(self, values: Mapping[str, FloatArray], afforded: bool) -> None:
        """:meth:`update` with checked values ``{name: (dim,) float64}`` and label."""
        side = self._pos if afforded else self._neg
        for name, v in values.items():
            side[name].add(v)

    def remove(self, x: Mapping[str, ArrayLike], afforded: bool) -> None:
        """Exactly undo :meth:`update` with the same example."""
        self._sub(as_values(x, self._specs, "attribute values"), check_label(afforded))

    def _sub(self, values: Mapping[str, FloatArray], afforded: bool) -> None:
        """:meth:`remove` with checked values ``{name: (dim,) float64}`` and label."""
        side = self._pos if afforded else self._neg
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
            m0, s0, tau, tau_neg, pop = self._hyper(s)
            pos, neg = self._pos[s.name], self._neg[s.name]
            rel = normal_log_marginal(pos, m0, s0, tau) + normal_log_marginal(neg, m0, s0, tau_neg)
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
            m0, s0, tau, tau_neg, pop = self._hyper(s)
            v = values[s.name]
            lo = log_odds[s.name]
            log_r1, log_r0 = -np.logaddexp(0.0, -lo), -np.logaddexp(0.0, lo)
            irr = log_r0 + normal_log_predictive(
                v, self._pos[s.name] + self._neg[s.name], m0, s0, pop
            )
            for y, stats, t in ((0, self._neg[s.name], tau_neg), (1, self._pos[s.name], tau)):
                rel = log_r1 + normal_log_predictive(v, stats, m0, s0, t)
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
        if list(data["attributes"]) != cached_specs(out._attributes)[1]:
            check_specs(data["attributes"], out._specs, "relevance model")  # raises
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
        import pyro
        import pyro.distributions as dist
        import torch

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
            m0, s0, tau, tau_neg, pop = (torch.as_tensor(a, dtype=f64) for a in self._hyper(s))
            r = pyro.sample(f"relevant_{s.name}", dist.Bernoulli(self.prior_relevance * one))
            prior = dist.Normal(m0, s0).to_event(1)
            mu_pos = pyro.sample(f"{s.name}_mu_pos", prior)
            mu_neg = pyro.sample(f"{s.name}_mu_neg", prior)
            mu_pop = pyro.sample(f"{s.name}_mu_pop", prior)
            is_rel = r.unsqueeze(-1) > 0.5
            loc = torch.where(is_rel, torch.where(y.unsqueeze(-1) > 0.5, mu_pos, mu_neg), mu_pop)
            scale = torch.where(is_rel, torch.where(y.unsqueeze(-1) > 0.5, tau, tau_neg), pop)
            obs = None if values is None else values[s.name]
            with examples:
                pyro.sample(s.name, dist.Normal(loc, scale).to_event(1), obs=obs)
            relevant[s.name] = r
        return relevant


def _sigmoid(z: float) -> float:
    return 1.0 / (1.0 + math.exp(-z)) if z >= 0 else math.exp(z) / (1.0 + math.exp(z))


# -- many hypothetical example sets at once (active learning) ----------------------------------
class _BatchStats:
    """Normal statistics of H hypotheses at once: ``n (H, 1, 1)``, ``s1, s2 (H, 1, d)`` (the
    duck type :func:`~gxprob.models.base.normal_log_predictive` reads)."""

    def __init__(self, n: FloatArray, s1: FloatArray, s2: FloatArray) -> None:
        self.n, self.s1, self.s2 = n, s1, s2

    def __add__(self, other: _BatchStats) -> _BatchStats:
        return _BatchStats(self.n + other.n, self.s1 + other.s1, self.s2 + other.s2)

    def log_marginal(self, m0: FloatArray, s0: FloatArray, t: FloatArray) -> FloatArray:
        """``(H,)`` :func:`~gxprob.models.base.normal_log_marginal` of each hypothesis."""
        n = self.n[:, 0, :]  # (H, 1)
        s1, s2 = self.s1[:, 0, :], self.s2[:, 0, :]
        safe = np.maximum(n, 1.0)
        mean = s1 / safe
        scatter = np.maximum(s2 - s1 * s1 / safe, 0.0)
        t2 = np.square(t)
        v = t2 + n * np.square(s0)
        dev = mean - m0
        per_dim = (
            -0.5 * n * (_LOG_2PI + np.log(t2))
            - scatter / (2.0 * t2)
            + 0.5 * np.log(t2 / v)
            - n * dev * dev / (2.0 * v)
        )
        return np.where(n[:, 0] > 0, per_dim.sum(-1), 0.0)


def _stats(model: RelevanceModel, side: str, name: str, H: int) -> _BatchStats:
    st = getattr(model, side)[name]
    return _BatchStats(
        np.full((H, 1, 1), float(st.n)),
        np.broadcast_to(st.s1, (H, 1, st.dim)).copy(),
        np.broadcast_to(st.s2, (H, 1, st.dim)).copy(),
    )


def predict_batch(
    model: RelevanceModel,
    X: Mapping[str, FloatArray],
    added: Mapping[str, FloatArray] | None = None,
    labels: FloatArray | None = None,
) -> FloatArray:
    """``P(affords | x_j, D_h)`` of M queries under H hypothetical example sets at once.

    Hypothesis ``h`` is the model's examples plus one more, ``added[name][h]`` labelled
    ``labels[h]``; without ``added`` there is one hypothesis, the model itself. The maths is
    :meth:`RelevanceModel.predict` evaluated on arrays (a test checks that they agree).

    Parameters
    ----------
    model : RelevanceModel
    X : dict name -> (M, dim) array
        The queries' attribute values.
    added : dict name -> (H, dim) array, optional
    labels : (H,) array of 0. / 1., optional

    Returns
    -------
    (H, M) float64
    """
    return batch_posterior(model, X, added, labels)[0]


def batch_posterior(
    model: RelevanceModel,
    X: Mapping[str, FloatArray],
    added: Mapping[str, FloatArray] | None = None,
    labels: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """``(H, M)`` predictions and ``(H, K)`` relevance log-odds (one per attribute) of
    :func:`predict_batch` (the relevance posterior under each hypothesis)."""
    H = 1 if added is None else len(np.asarray(labels))
    y = np.zeros(H) if labels is None else np.asarray(labels, dtype=np.float64)
    rho0 = model.prior_relevance
    logit0 = math.log(rho0) - math.log1p(-rho0)
    log_p0 = log_p1 = None
    odds = []
    for s in model._specs:
        pos, neg = _stats(model, "_pos", s.name, H), _stats(model, "_neg", s.name, H)
        if added is not None:
            a = np.asarray(added[s.name], dtype=np.float64).reshape(H, 1, s.dim)
            pos = pos + _BatchStats(
                y[:, None, None], a * y[:, None, None], a * a * y[:, None, None]
            )
            w = (1.0 - y)[:, None, None]
            neg = neg + _BatchStats(w, a * w, a * a * w)
        if log_p0 is None:
            log_p0 = np.log(neg.n[:, 0, 0] + 1.0)[:, None]
            log_p1 = np.log(pos.n[:, 0, 0] + 1.0)[:, None]
        m0, s0, tau, tau_neg, pop = model._hyper(s)
        lo = (
            logit0
            + pos.log_marginal(m0, s0, tau)
            + neg.log_marginal(m0, s0, tau_neg)
            - (pos + neg).log_marginal(m0, s0, pop)
        )[:, None]
        odds.append(lo[:, 0])
        log_r1, log_r0 = -np.logaddexp(0.0, -lo), -np.logaddexp(0.0, lo)
        x = np.asarray(X[s.name], dtype=np.float64)  # (M, dim)
        irr = log_r0 + normal_log_predictive(x, pos + neg, m0, s0, pop)
        log_p0 = log_p0 + np.logaddexp(log_r1 + normal_log_predictive(x, neg, m0, s0, tau_neg), irr)
        log_p1 = log_p1 + np.logaddexp(log_r1 + normal_log_predictive(x, pos, m0, s0, tau), irr)
    return _sigmoid(log_p1 - log_p0), np.stack(odds, axis=1)


def _sigmoid(z: FloatArray) -> FloatArray:
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(z, dtype=np.float64)))


def attribute_log_predictives(
    model: RelevanceModel, X: Mapping[str, FloatArray]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The per-attribute terms of :meth:`RelevanceModel.predict` for M queries at once.

    Parameters
    ----------
    model : RelevanceModel
    X : dict name -> (M, dim) array
        The queries' attribute values.

    Returns
    -------
    afforded : (K, M) float64
        ``log p(x_k | D_k^+, tau_{k,1})``: attribute k relevant, the query afforded.
    not_afforded : (K, M) float64
        ``log p(x_k | D_k^-, tau_{k,0})``: relevant, not afforded.
    irrelevant : (K, M) float64
        ``log p(x_k | D_k, sigma_pop)``: attribute k irrelevant (the same for both labels).
    log_odds : (K,) float64
        ``logit P(r_k = 1 | D)``, in the order of the model's attributes.
    """
    odds = model.log_odds()
    rows: list[list[FloatArray]] = [[], [], []]
    for s in model._specs:
        m0, s0, tau, tau_neg, pop = model._hyper(s)
        x = np.asarray(X[s.name], dtype=np.float64).reshape(-1, s.dim)
        pos, neg = model._pos[s.name], model._neg[s.name]
        rows[0].append(normal_log_predictive(x, pos, m0, s0, tau))
        rows[1].append(normal_log_predictive(x, neg, m0, s0, tau_neg))
        rows[2].append(normal_log_predictive(x, pos + neg, m0, s0, pop))
    a, b, c = (np.stack(r) for r in rows)
    return a, b, c, np.array([odds[s.name] for s in model._specs])
