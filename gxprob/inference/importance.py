"""Self-normalised importance sampling in log space (the planner's engine, Hjelm et al. 2014 sec. IV-D).

Follows Pyro's ``LogWeightsMixin`` (``pyro/infer/importance.py``): a sampler keeps the log weights
``log w_k = log f(x_k) - log q(x_k)`` of its draws and derives from them

* the log normaliser ``log Z = log mean_k w_k`` (an unbiased estimate of ``Z = int f`` for ``mean``),
* the normalised weights ``w_k / sum_j w_j``,
* the effective sample size ``ESS = (sum_k w_k)^2 / sum_k w_k^2`` (Kish),
* systematic resampling with a seed.

Every computation is a log-sum-exp over the whole array: no loop over samples. A log weight of
``-inf`` is a rejected draw (zero target); when every weight is ``-inf`` the normaliser is ``-inf``,
the ESS 0, and normalising or resampling raises :class:`~gxprob.errors.ValidationError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import logsumexp

from gxprob.errors import ShapeError, ValidationError

__all__ = [
    "LogWeights",
    "effective_sample_size",
    "log_normalizer",
    "normalized_weights",
    "systematic_resample",
]

FloatArray = NDArray[np.float64]


def _as_log_weights(log_weights: ArrayLike) -> FloatArray:
    lw = np.asarray(log_weights, dtype=np.float64)
    if lw.ndim != 1:
        raise ShapeError(f"expected log weights of shape (K,), actual shape = {lw.shape}")
    if np.any(np.isnan(lw)) or np.any(lw == np.inf):
        raise ValidationError("log weights contain NaN or +inf; a rejected draw is -inf")
    return lw


def log_normalizer(log_weights: ArrayLike) -> float:
    """``log((1 / K) sum_k exp(log w_k))``: the log of the importance-sampling estimate of Z.

    Parameters
    ----------
    log_weights : (K,) array_like

    Returns
    -------
    float
        ``-inf`` when every draw was rejected or ``K == 0``.
    """
    lw = _as_log_weights(log_weights)
    if lw.size == 0 or not np.any(np.isfinite(lw)):
        return -np.inf
    return float(logsumexp(lw) - np.log(lw.size))


def normalized_weights(log_weights: ArrayLike) -> FloatArray:
    """``(K,)`` weights ``w_k / sum_j w_j``, summing to one.

    Raises
    ------
    ValidationError
        Every draw has zero weight (nothing to normalise).
    """
    lw = _as_log_weights(log_weights)
    if lw.size == 0 or not np.any(np.isfinite(lw)):
        raise ValidationError(
            "every importance weight is zero (all draws rejected); widen the proposal or check "
            "that the target is not zero everywhere"
        )
    w = np.exp(lw - lw.max())
    return w / w.sum()


def effective_sample_size(log_weights: ArrayLike) -> float:
    """Kish's ``(sum w)^2 / sum w^2`` in ``[0, K]``; 0 when every weight is zero."""
    lw = _as_log_weights(log_weights)
    if lw.size == 0 or not np.any(np.isfinite(lw)):
        return 0.0
    return float(np.exp(2.0 * logsumexp(lw) - logsumexp(2.0 * lw)))


def systematic_resample(
    log_weights: ArrayLike, n: int, seed: int | None = None
) -> NDArray[np.int64]:
    """``(n,)`` indices drawn by systematic resampling (one uniform offset, ``n`` even strata).

    Unbiased: the expected count of index ``k`` is ``n w_k``; the count differs from it by less
    than one.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ValidationError(f"n must be a non-negative integer, got {n!r}")
    w = normalized_weights(log_weights)
    rng = np.random.default_rng(seed)
    u = (rng.random() + np.arange(int(n))) / max(int(n), 1)
    cdf = np.cumsum(w)
    cdf[-1] = 1.0
    return np.searchsorted(cdf, u, side="right").astype(np.int64)


@dataclass(frozen=True)
class LogWeights:
    """The log weights of one importance-sampling run and what follows from them.

    Attributes
    ----------
    values : (K,) float64
        ``log f(x_k) - log q(x_k)``; ``-inf`` for rejected draws.
    """

    values: FloatArray

    def __post_init__(self) -> None:
        lw = _as_log_weights(self.values).copy()
        lw.setflags(write=False)
        object.__setattr__(self, "values", lw)

    def __len__(self) -> int:
        return int(self.values.size)

    @property
    def log_normalizer(self) -> float:
        """See :func:`log_normalizer`."""
        return log_normalizer(self.values)

    @property
    def normalized(self) -> FloatArray:
        """See :func:`normalized_weights`."""
        return normalized_weights(self.values)

    def get_ESS(self) -> float:  # noqa: N802 - Pyro's name
        """Effective sample size (Pyro's ``LogWeightsMixin.get_ESS``)."""
        return effective_sample_size(self.values)

    @property
    def ess(self) -> float:
        return self.get_ESS()

    @property
    def ess_fraction(self) -> float:
        """ESS / K in [0, 1]."""
        return self.get_ESS() / max(len(self), 1)

    def resample(self, n: int, seed: int | None = None) -> NDArray[np.int64]:
        """See :func:`systematic_resample`."""
        return systematic_resample(self.values, n, seed)
