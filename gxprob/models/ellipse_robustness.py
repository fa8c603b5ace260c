"""Ellipse robustness clusters: per cluster and direction a Beta-Bernoulli posterior (the graspability paper).

The graspability paper (sec. 3-4) describes each ellipse cluster ``c`` by its grasp probability along each of the
six movement directions ``m_i`` (:data:`~gxprob.decomposition.robustness.DIRECTIONS`),
``p(g | m_i, c)``, and marginalises them into ``p(g | c)`` (eq. 12-16). gxprob learns them from
trials: a robustness sweep moves a grasp of an ellipse of cluster ``c`` along ``m_i`` and each
trial's outcome is one Bernoulli draw. Generative model, per cluster ``c`` and direction ``i``::

    theta_ci ~ Beta(alpha0, beta0)                    the prior (uniform by default)
    y_k | c_k, i_k ~ Bernoulli(theta_{c_k i_k})       trial k of an ellipse of cluster c_k moved along m_{i_k}

The posterior ``theta_ci | y ~ Beta(alpha0 + s_ci, beta0 + f_ci)`` depends on the trials only through
the counts of successes ``s_ci`` and failures ``f_ci``: :meth:`EllipseRobustness.update` adds a trial
in O(1), :meth:`~EllipseRobustness.remove` subtracts it exactly, :meth:`~EllipseRobustness.merge`
adds counts, and a batch of trials gives the same counts in any order. ``p(g | m_i, c)`` is the
posterior mean, :meth:`~EllipseRobustness.model` the same model as a Pyro program.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob._validate import positive_number
from gxprob.errors import ShapeError, ValidationError
from gxprob.models.base import FloatArray, StreamingPosterior

if TYPE_CHECKING:
    import torch

__all__ = ["DIRECTIONS", "EllipseRobustness", "marginal_over_directions"]

IntArray = NDArray[np.int64]

DIRECTIONS = ("+x", "-x", "+y", "-y", "+z", "-z")
"""The movement directions ``m_i`` (the order of :mod:`gxprob.decomposition.robustness`)."""


def marginal_over_directions(
    p_direction: ArrayLike, direction_weights: ArrayLike | None = None
) -> FloatArray:
    """Eq. (12)-(16) of the graspability paper: ``p(g | c) = sum_i p(g | m_i, c) p(m_i | c)``.

    Parameters
    ----------
    p_direction : (..., 6) array_like
        ``p(g | m_i, c)`` per cluster and direction (:data:`DIRECTIONS`), each in [0, 1].
    direction_weights : (6,) array_like, optional
        ``p(m_i | c)``; uniform ``1 / 6`` by default (the paper).

    Returns
    -------
    (...,) float64
    """
    p = np.asarray(p_direction, dtype=np.float64)
    n_dir = len(DIRECTIONS)
    if p.ndim == 0 or p.shape[-1] != n_dir:
        raise ShapeError(
            f"expected p(g | m_i, c) of shape (..., {n_dir}), actual shape = {p.shape}"
        )
    if not np.all((p >= 0.0) & (p <= 1.0)):
        raise ValidationError("p(g | m_i, c) are probabilities: every entry must be in [0, 1]")
    if direction_weights is None:
        w = np.full(n_dir, 1.0 / n_dir)
    else:
        w = np.asarray(direction_weights, dtype=np.float64)
        if w.shape != (n_dir,) or np.any(w < 0.0) or not math.isclose(w.sum(), 1.0):
            raise ValidationError(f"direction_weights is p(m_i | c): {n_dir} non-negative, sum 1")
    return p @ w


class EllipseRobustness(StreamingPosterior):
    """Beta-Bernoulli posteriors of ``p(g | m_i, c)`` for ``C`` clusters and the six directions.

    Parameters
    ----------
    n_clusters : int
        Number of ellipse clusters ``C``.
    alpha0, beta0 : float
        Beta prior of every ``theta_ci`` (1, 1: uniform).

    Examples
    --------
    >>> rob = EllipseRobustness(3)
    >>> rob.update(cluster=0, direction="+x", success=True)
    >>> rob.update([1, 1], ["-z", "-z"], [True, False])      # a batch: the same as one at a time
    >>> rob.mean.shape
    (3, 6)
    """

    def __init__(self, n_clusters: int, alpha0: float = 1.0, beta0: float = 1.0) -> None:
        if isinstance(n_clusters, bool) or not isinstance(n_clusters, int | np.integer):
            raise ValidationError(f"n_clusters must be a positive integer, got {n_clusters!r}")
        if n_clusters < 1:
            raise ValidationError(f"n_clusters must be a positive integer, got {n_clusters!r}")
        self.n_clusters = int(n_clusters)
        self.alpha0 = positive_number(alpha0, "alpha0")
        self.beta0 = positive_number(beta0, "beta0")
        self._success = np.zeros((self.n_clusters, len(DIRECTIONS)), dtype=np.int64)
        self._failure = np.zeros((self.n_clusters, len(DIRECTIONS)), dtype=np.int64)

    # ------------------------------------------------------------------ input
    def _trials(
        self, cluster: ArrayLike, direction: ArrayLike, success: ArrayLike
    ) -> tuple[IntArray, IntArray, NDArray[np.bool_]]:
        c = np.asarray(cluster).reshape(-1)
        d = np.asarray(direction).reshape(-1)
        y = np.asarray(success).reshape(-1)
        if not (len(c) == len(d) == len(y)):
            raise ShapeError(
                f"cluster, direction and success must have one entry per trial, got "
                f"{len(c)}, {len(d)} and {len(y)}"
            )
        if len(c) and not np.issubdtype(c.dtype, np.integer):
            raise ValidationError(f"cluster must hold integer cluster indices, got {c.dtype}")
        c = c.astype(np.int64)
        if np.any((c < 0) | (c >= self.n_clusters)):
            raise ValidationError(f"cluster indices must lie in 0 .. {self.n_clusters - 1}")
        if d.dtype.kind in "US":
            unknown = sorted(set(d.tolist()) - set(DIRECTIONS))
            if unknown:
                raise ValidationError(f"unknown directions {unknown}; use {DIRECTIONS}")
            lookup = {label: i for i, label in enumerate(DIRECTIONS)}
            d = np.vectorize(lookup.__getitem__, otypes=[np.int64])(d)
        elif len(d) and not np.issubdtype(d.dtype, np.integer):
            raise ValidationError(f"direction must be labels {DIRECTIONS} or indices 0 .. 5")
        d = d.astype(np.int64)
        if np.any((d < 0) | (d >= len(DIRECTIONS))):
            raise ValidationError(f"direction indices must lie in 0 .. {len(DIRECTIONS) - 1}")
        if len(y) and y.dtype != bool:
            raise ValidationError(f"success must be True or False per trial, got dtype {y.dtype}")
        return c, d, y.astype(bool)

    # ------------------------------------------------------------------ contract
    def update(self, cluster: ArrayLike, direction: ArrayLike, success: ArrayLike) -> None:
        """Condition on trials (in place): one, or a batch of equal-length arrays.

        Parameters
        ----------
        cluster : int or (T,) array_like of int
            Cluster of the swept ellipse.
        direction : str, int or (T,) array_like
            Direction label (:data:`DIRECTIONS`) or index.
        success : bool or (T,) array_like of bool
            Outcome of the trial.
        """
        c, d, y = self._trials(cluster, direction, success)
        np.add.at(self._success, (c[y], d[y]), 1)
        np.add.at(self._failure, (c[~y], d[~y]), 1)

    def remove(self, cluster: ArrayLike, direction: ArrayLike, success: ArrayLike) -> None:
        """Exactly undo :meth:`update` with the same trials."""
        c, d, y = self._trials(cluster, direction, success)
        s, f = self._success.copy(), self._failure.copy()
        np.subtract.at(s, (c[y], d[y]), 1)
        np.subtract.at(f, (c[~y], d[~y]), 1)
        if np.any(s < 0) or np.any(f < 0):
            raise ValidationError("cannot remove trials that were never added to the posterior")
        self._success, self._failure = s, f

    def merge(self, other: EllipseRobustness) -> EllipseRobustness:
        """A new posterior conditioned on the trials of both (same clusters and prior)."""
        self._check_same_kind(other)
        if (other.n_clusters, other.alpha0, other.beta0) != (
            self.n_clusters,
            self.alpha0,
            self.beta0,
        ):
            raise ValidationError(
                "cannot merge robustness posteriors with different clusters or priors: "
                f"({self.n_clusters}, {self.alpha0}, {self.beta0}) vs "
                f"({other.n_clusters}, {other.alpha0}, {other.beta0})"
            )
        out = EllipseRobustness(self.n_clusters, self.alpha0, self.beta0)
        out._success = self._success + other._success
        out._failure = self._failure + other._failure
        return out

    def conditioned_on(self, other: EllipseRobustness) -> EllipseRobustness:
        """A new posterior with this one's prior, conditioned on the trials of both (``other``'s
        prior is not counted): the shipped model's posterior updated by a knowledge base's trials."""
        self._check_same_kind(other)
        if other.n_clusters != self.n_clusters:
            raise ValidationError(
                f"the trials count {other.n_clusters} clusters, this posterior {self.n_clusters}"
            )
        out = EllipseRobustness(self.n_clusters, self.alpha0, self.beta0)
        out._success = self._success + other._success
        out._failure = self._failure + other._failure
        return out

    def get(self) -> dict[str, FloatArray]:
        """The posterior: ``{"alpha": (C, 6), "beta": (C, 6), "mean": (C, 6)}``."""
        return {"alpha": self.alpha, "beta": self.beta, "mean": self.mean}

    # ------------------------------------------------------------------ reading
    @property
    def successes(self) -> IntArray:
        """(C, 6) successful trials per cluster and direction."""
        return self._success.copy()

    @property
    def failures(self) -> IntArray:
        """(C, 6) failed trials per cluster and direction."""
        return self._failure.copy()

    @property
    def n_trials(self) -> IntArray:
        """(C, 6) trials per cluster and direction."""
        return self._success + self._failure

    @property
    def alpha(self) -> FloatArray:
        """(C, 6) posterior Beta ``alpha0 + successes``."""
        return self.alpha0 + self._success

    @property
    def beta(self) -> FloatArray:
        """(C, 6) posterior Beta ``beta0 + failures``."""
        return self.beta0 + self._failure

    @property
    def mean(self) -> FloatArray:
        """(C, 6) ``p(g | m_i, c)``: the posterior mean ``alpha / (alpha + beta)``."""
        a, b = self.alpha, self.beta
        return a / (a + b)

    def interval(self, level: float = 0.95) -> tuple[FloatArray, FloatArray]:
        """Equal-tailed credible interval ``(low, high)``, each (C, 6), of every ``theta_ci``."""
        if not (isinstance(level, float | int) and 0.0 < float(level) < 1.0):
            raise ValidationError(f"level must be a probability in (0, 1), got {level!r}")
        q = (1.0 - float(level)) / 2.0
        from scipy import stats  # imported here: scipy.stats costs 0.4-0.7 s at start

        return stats.beta.ppf(q, self.alpha, self.beta), stats.beta.ppf(
            1 - q, self.alpha, self.beta
        )

    def grasp_probability(self, direction_weights: ArrayLike | None = None) -> FloatArray:
        """(C,) ``p(g | c) = sum_i p(g | m_i, c) p(m_i | c)``, eq. (12)-(16) on the posterior means."""
        return marginal_over_directions(self.mean, direction_weights)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable snapshot (prior and counts; exact)."""
        return {
            "kind": "ellipse_robustness",
            "directions": list(DIRECTIONS),
            "n_clusters": self.n_clusters,
            "alpha0": self.alpha0,
            "beta0": self.beta0,
            "successes": self._success.tolist(),
            "failures": self._failure.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EllipseRobustness:
        """Restore a snapshot of :meth:`to_dict`."""
        if not isinstance(data, Mapping) or data.get("kind") != "ellipse_robustness":
            kind = data.get("kind") if isinstance(data, Mapping) else type(data).__name__
            raise ValidationError(f"not an ellipse-robustness snapshot (kind={kind!r})")
        if list(data.get("directions", [])) != list(DIRECTIONS):
            raise ValidationError(
                f"the snapshot's directions {data.get('directions')} differ from {DIRECTIONS}"
            )
        out = cls(int(data["n_clusters"]), float(data["alpha0"]), float(data["beta0"]))
        s = np.asarray(data["successes"], dtype=np.int64)
        f = np.asarray(data["failures"], dtype=np.int64)
        shape = (out.n_clusters, len(DIRECTIONS))
        if s.shape != shape or f.shape != shape:
            raise ShapeError(f"expected counts of shape {shape}, got {s.shape} and {f.shape}")
        if np.any(s < 0) or np.any(f < 0):
            raise ValidationError("trial counts must be non-negative")
        out._success, out._failure = s, f
        return out

    # ------------------------------------------------------------------ Pyro model
    def model(
        self,
        cluster: torch.Tensor | None = None,
        direction: torch.Tensor | None = None,
        success: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The generative model as a Pyro program (float64).

        Parameters
        ----------
        cluster, direction : (T,) int64 tensors, optional
            Cluster and direction index of each trial; None: no trials (the prior alone).
        success : (T,) float64 tensor of 0 and 1, optional
            Observed outcomes; None samples them.

        Returns
        -------
        (..., C, 6) tensor
            ``theta`` (sample site ``"theta"``; the trials are site ``"trial"`` in plate
            ``"trials"``).
        """
        import pyro
        import pyro.distributions as dist
        import torch
        from pyro.ops.indexing import Vindex

        a0 = torch.full((self.n_clusters, len(DIRECTIONS)), self.alpha0, dtype=torch.float64)
        b0 = torch.full_like(a0, self.beta0)
        theta = pyro.sample("theta", dist.Beta(a0, b0).to_event(2))
        if cluster is None or direction is None:
            return theta
        with pyro.plate("trials", len(cluster), dim=-1):
            p = Vindex(theta)[..., cluster, direction]  # batch dims broadcast with the trials
            pyro.sample("trial", dist.Bernoulli(probs=p), obs=success)
        return theta

    def __repr__(self) -> str:
        return f"EllipseRobustness(n_clusters={self.n_clusters}, trials={int(self.n_trials.sum())})"
