"""The streaming-posterior contract of gxprob's models and the Normal-Normal statistics they share.

Every incremental posterior follows ``pyro/ops/streaming.py``: :meth:`StreamingPosterior.update`
mutates and does not depend on the order of updates, :meth:`~StreamingPosterior.merge` is pure and
returns a new object, :meth:`~StreamingPosterior.get` returns the posterior. gxprob adds an exact
downdate, :meth:`~StreamingPosterior.remove`, and a JSON-serialisable
:meth:`~StreamingPosterior.to_dict` whose :meth:`~StreamingPosterior.from_dict` round trip is
exact (Python floats survive JSON exactly).

The conjugate maths of a Gaussian with known noise and a Gaussian prior on its mean (per dimension,
independent) lives here once: :class:`NormalStats` holds the sufficient statistics
``(n, sum x, sum x^2)`` and the functions below turn them into a posterior, a log marginal
likelihood and a log predictive density.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.attributes.registry import Attribute
from gxprob.errors import ShapeError, ValidationError

__all__ = [
    "AttributeSpec",
    "Key",
    "NormalStats",
    "StreamingPosterior",
    "as_values",
    "cached_specs",
    "check_key",
    "check_label",
    "check_specs",
    "normal_log_marginal",
    "normal_log_predictive",
    "normal_posterior",
    "specs_from_attributes",
]

FloatArray = NDArray[np.float64]
Values = dict[str, FloatArray]

_LOG_2PI = math.log(2.0 * math.pi)


def _floats(x: Iterable[float]) -> list[float]:
    return [float(v) for v in x]


@dataclass(frozen=True)
class AttributeSpec:
    """The numbers of one :class:`~gxprob.attributes.registry.Attribute` that the models use.

    Attributes
    ----------
    name : str
    dim : int
    low, high : (dim,) float64
        Finite range of the attribute.
    noise : (dim,) float64
        Standard deviation of one view's measurement.
    scale : (dim,) float64
        Spread of the attribute within one class of objects.
    epsilon : float
        Coincidence distance of the induction rule.
    population_mean, population_std : (dim,) float64
        Mean and spread of the attribute over household objects in general.
    negative_scale : (dim,) float64
        Spread of the not-afforded class (``scale`` unless the attribute says otherwise).
    """

    name: str
    dim: int
    low: tuple[float, ...]
    high: tuple[float, ...]
    noise: tuple[float, ...]
    scale: tuple[float, ...]
    epsilon: float
    population_mean: tuple[float, ...]
    population_std: tuple[float, ...]
    negative_scale: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not self.negative_scale:
            object.__setattr__(self, "negative_scale", tuple(self.scale))

    @classmethod
    def from_attribute(cls, attribute: Attribute) -> AttributeSpec:
        """The spec of ``attribute``; a range that is not finite and increasing is an error."""
        if not isinstance(attribute, Attribute):
            raise ValidationError(
                f"expected a gxprob.attributes.Attribute, got {type(attribute).__name__}; "
                "pass registered attributes (gxprob.attributes.registered(gxprob.attributes.defaults()))"
            )
        low = np.asarray(attribute.low, dtype=np.float64)
        high = np.asarray(attribute.high, dtype=np.float64)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise ValidationError(
                f"attribute {attribute.name!r} needs a finite range with high > low for its prior, "
                f"got low={attribute.low}, high={attribute.high}; give it a bounded range"
            )
        return cls(
            name=attribute.name,
            dim=int(attribute.dim),
            low=tuple(_floats(attribute.low)),
            high=tuple(_floats(attribute.high)),
            noise=tuple(_floats(attribute.noise)),
            scale=tuple(_floats(attribute.scale)),
            epsilon=float(attribute.epsilon),
            population_mean=tuple(_floats(attribute.population_mean)),
            population_std=tuple(_floats(attribute.population_std)),
            negative_scale=tuple(_floats(attribute.negative_scale)),
        )

    @property
    def midpoint(self) -> FloatArray:
        """(dim,) centre of the range."""
        return (np.asarray(self.low) + np.asarray(self.high)) / 2.0

    @property
    def width(self) -> FloatArray:
        """(dim,) width of the range."""
        return np.asarray(self.high) - np.asarray(self.low)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (``negative_scale`` only where it differs from ``scale``, so
        that the snapshots of attributes without it read as before)."""
        out = {
            "name": self.name,
            "dim": self.dim,
            "low": list(self.low),
            "high": list(self.high),
            "noise": list(self.noise),
            "scale": list(self.scale),
            "epsilon": self.epsilon,
            "population_mean": list(self.population_mean),
            "population_std": list(self.population_std),
        }
        if tuple(self.negative_scale) != tuple(self.scale):
            out["negative_scale"] = list(self.negative_scale)
        return out


def specs_from_attributes(attributes: Sequence[Attribute]) -> tuple[AttributeSpec, ...]:
    """Specs of a non-empty list of attributes with distinct names."""
    attributes = list(attributes)
    if not attributes:
        raise ValidationError(
            "a model needs at least one attribute; pass "
            "gxprob.attributes.registered(gxprob.attributes.defaults())"
        )
    specs = tuple(AttributeSpec.from_attribute(a) for a in attributes)
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ValidationError(f"attribute names must be distinct, got {names}")
    return specs


_SPECS: dict[tuple[Attribute, ...], tuple[tuple[AttributeSpec, ...], list[dict[str, Any]]]] = {}


def cached_specs(
    attributes: Sequence[Attribute],
) -> tuple[tuple[AttributeSpec, ...], list[dict[str, Any]]]:
    """The specs of ``attributes`` and their JSON forms, computed once per set of attributes (a
    knowledge base restores one model per task and one belief per object at open); callers do
    not mutate them."""
    key = tuple(attributes)
    try:
        found = _SPECS.get(key)
    except TypeError:  # an attribute with an unhashable field: no cache
        specs = specs_from_attributes(key)
        return specs, [s.to_dict() for s in specs]
    if found is None:
        specs = specs_from_attributes(key)
        found = _SPECS[key] = (specs, [s.to_dict() for s in specs])
        if len(_SPECS) > 64:
            _SPECS.pop(next(iter(_SPECS)))
    return found


def check_specs(
    stored: Sequence[Mapping[str, Any]], specs: Sequence[AttributeSpec], what: str
) -> None:
    """Raise unless a snapshot's stored attribute specs equal the given attributes' specs."""
    given = [s.to_dict() for s in specs]
    if list(stored) != given:
        raise ValidationError(
            f"the {what} snapshot was made with attributes {list(stored)}, which differ from "
            f"the given {given}; pass the same attributes or rebuild the posterior from the log"
        )


def as_values(x: Mapping[str, ArrayLike], specs: Sequence[AttributeSpec], what: str) -> Values:
    """Validate attribute values ``{name: (dim,) array}``; keys beyond ``specs`` are ignored.

    Raises
    ------
    ValidationError
        ``x`` is not a mapping, misses an attribute, or holds NaN or inf.
    ShapeError
        A value does not have the attribute's dimension.
    """
    if not isinstance(x, Mapping):
        raise ValidationError(
            f"{what} must be a dict attribute name -> (dim,) array, got {type(x).__name__}"
        )
    missing = [s.name for s in specs if s.name not in x]
    if missing:
        raise ValidationError(
            f"{what} misses attributes {missing} (has {sorted(x)}); "
            "measure every attribute of the model"
        )
    out: Values = {}
    for s in specs:
        try:
            v = np.asarray(x[s.name], dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ValidationError(f"{what}[{s.name!r}] must be numeric, got {x[s.name]!r}") from exc
        if v.shape != (s.dim,):
            raise ShapeError(
                f"expected {what}[{s.name!r}] of shape ({s.dim},), "
                f"actual shape = {np.shape(x[s.name])}"
            )
        if not np.all(np.isfinite(v)):
            raise ValidationError(
                f"{what}[{s.name!r}] = {v.tolist()} is not finite; re-measure the object"
            )
        out[s.name] = v
    return out


class NormalStats:
    """Sufficient statistics ``(n, sum x, sum x^2)`` of ``(d,)`` vectors, updated in O(1).

    Parameters
    ----------
    dim : int
        Length of the vectors.
    """

    __slots__ = ("dim", "n", "s1", "s2")

    def __init__(self, dim: int) -> None:
        self.dim = int(dim)
        self.n = 0
        self.s1 = np.zeros(self.dim)
        self.s2 = np.zeros(self.dim)

    def add(self, x: FloatArray) -> None:
        """Add one (d,) vector."""
        self.n += 1
        self.s1 += x
        self.s2 += x * x

    def sub(self, x: FloatArray) -> None:
        """Remove one (d,) vector that was added before (exact downdate up to rounding)."""
        if self.n <= 0:
            raise ValidationError("cannot remove a value from empty statistics; it was never added")
        self.n -= 1
        if self.n == 0:  # reset exactly, so rounding never survives an empty state
            self.s1[:] = 0.0
            self.s2[:] = 0.0
        else:
            self.s1 -= x
            self.s2 -= x * x

    def __add__(self, other: NormalStats) -> NormalStats:
        out = NormalStats(self.dim)
        out.n = self.n + other.n
        out.s1 = self.s1 + other.s1
        out.s2 = self.s2 + other.s2
        return out

    def copy(self) -> NormalStats:
        """An independent copy."""
        return self + NormalStats(self.dim)

    @property
    def mean(self) -> FloatArray:
        """(d,) sample mean (zeros when empty)."""
        return self.s1 / max(self.n, 1)

    @property
    def scatter(self) -> FloatArray:
        """(d,) within-sample sum of squared deviations ``sum (x - mean)^2`` (>= 0)."""
        if self.n == 0:
            return np.zeros(self.dim)
        return np.maximum(self.s2 - self.s1 * self.s1 / self.n, 0.0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (exact)."""
        return {"n": self.n, "s1": _floats(self.s1), "s2": _floats(self.s2)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], dim: int) -> NormalStats:
        """Inverse of :meth:`to_dict`."""
        out = cls(dim)
        out.n = int(data["n"])
        out.s1 = np.asarray(data["s1"], dtype=np.float64).reshape(dim)
        out.s2 = np.asarray(data["s2"], dtype=np.float64).reshape(dim)
        if out.n < 0:
            raise ValidationError(f"statistics count must be >= 0, got {out.n}")
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, NormalStats):
            return NotImplemented
        return (
            self.n == other.n
            and np.array_equal(self.s1, other.s1)
            and np.array_equal(self.s2, other.s2)
        )

    def __repr__(self) -> str:
        return f"NormalStats(n={self.n}, mean={self.mean.tolist()})"


def normal_posterior(
    stats: NormalStats, prior_mean: FloatArray, prior_std: FloatArray, noise: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Posterior of mu from ``x_i ~ N(mu, noise^2)``, ``mu ~ N(prior_mean, prior_std^2)``, per dim.

    Returns
    -------
    mean, std : (d,) float64
        ``precision = 1/prior_std^2 + n/noise^2``, ``mean = (prior_mean/prior_std^2 + sum x/noise^2)
        / precision``, ``std = precision^(-1/2)``.
    """
    lam0 = 1.0 / np.square(prior_std)
    lam = 1.0 / np.square(noise)
    lam_n = lam0 + stats.n * lam
    mean = (lam0 * prior_mean + lam * stats.s1) / lam_n
    return mean, 1.0 / np.sqrt(lam_n)


def normal_log_marginal(
    stats: NormalStats, prior_mean: FloatArray, prior_std: FloatArray, noise: FloatArray
) -> float:
    """Log marginal likelihood ``log p(x_1..n)`` with mu integrated out, summed over dims.

    Per dimension, with ``t = noise``, ``s0 = prior_std``, ``W = sum (x_i - xbar)^2``::

        log p = -n/2 log(2 pi t^2) - W / (2 t^2) + 1/2 log(t^2 / (t^2 + n s0^2))
                - n (xbar - m0)^2 / (2 (t^2 + n s0^2))

    (zero for ``n = 0``).
    """
    n = stats.n
    if n == 0:
        return 0.0
    t2 = np.square(noise)
    v = t2 + n * np.square(prior_std)
    dev = stats.mean - prior_mean
    per_dim = (
        -0.5 * n * (_LOG_2PI + np.log(t2))
        - stats.scatter / (2.0 * t2)
        + 0.5 * np.log(t2 / v)
        - n * dev * dev / (2.0 * v)
    )
    return float(np.sum(per_dim))


def normal_log_predictive(
    x: FloatArray,
    stats: NormalStats,
    prior_mean: FloatArray,
    prior_std: FloatArray,
    noise: FloatArray,
) -> FloatArray:
    """Log posterior predictive density of new points ``x (..., d)``, summed over dims: ``(...)``.

    ``x_new ~ N(mean_n, noise^2 + std_n^2)`` with ``mean_n, std_n`` from :func:`normal_posterior`.
    """
    mean, std = normal_posterior(stats, prior_mean, prior_std, noise)
    var = np.square(noise) + np.square(std)
    z = np.asarray(x, dtype=np.float64) - mean
    return np.sum(-0.5 * (_LOG_2PI + np.log(var)) - z * z / (2.0 * var), axis=-1)


class StreamingPosterior(ABC):
    """Incremental posterior: ``update``, ``remove`` mutate; ``merge`` is pure; ``get`` reads."""

    @abstractmethod
    def update(self, *args: Any, **kwargs: Any) -> None:
        """Condition on one more observation (in place); the order of updates does not matter."""

    @abstractmethod
    def remove(self, *args: Any, **kwargs: Any) -> Any:
        """Exactly undo an earlier :meth:`update` (in place)."""

    @abstractmethod
    def merge(self, other: Self) -> Self:
        """A new posterior conditioned on the observations of both ``self`` and ``other``."""

    @abstractmethod
    def get(self) -> Any:
        """The current posterior."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable snapshot; :meth:`from_dict` restores it exactly."""

    @classmethod
    @abstractmethod
    def from_dict(cls, data: Mapping[str, Any], *args: Any, **kwargs: Any) -> Self:
        """Restore a snapshot made by :meth:`to_dict`."""

    def _check_same_kind(self, other: object) -> None:
        if not isinstance(other, type(self)):
            raise ValidationError(
                f"cannot merge a {type(self).__name__} with a {type(other).__name__}; "
                "merge posteriors of the same kind"
            )


#: Key of a stored example (an object id or name).
Key = str | int


def check_key(key: Any) -> Key:
    if isinstance(key, bool) or not isinstance(key, str | int) or key == "":
        raise ValidationError(f"an example key must be a non-empty str or an int, got {key!r}")
    return key


def check_label(afforded: Any) -> bool:
    if not isinstance(afforded, bool | np.bool_):
        raise ValidationError(f"afforded must be True or False, got {afforded!r}")
    return bool(afforded)
