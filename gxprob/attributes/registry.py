"""The attribute registry: attribute functions A_k : PointCloud -> X_k (Hjelm et al. 2014, eq. 1).

Each :class:`Attribute` is a named feature-extraction function with its dimension, range, distance
and the noise and spread figures the probabilistic models need. Attributes are registered once at
import of their module (``gxprob.attributes.shape`` registers the built-in ones).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import ValidationError

if TYPE_CHECKING:
    from gxprob.geometry.frame import ObjectFrame
    from gxprob.geometry.pointcloud import PointCloud
    from gxprob.hand import GripperSpec

__all__ = ["Attribute", "defaults", "euclidean", "get", "names", "register", "registered"]

FloatArray = NDArray[np.float64]
AttributeFn = Callable[["PointCloud", "ObjectFrame", "GripperSpec"], FloatArray]


def euclidean(a: FloatArray, b: FloatArray) -> FloatArray:
    """Euclidean distance over the last axis, broadcasting: ``(..., d), (..., d) -> (...)``."""
    return np.linalg.norm(
        np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64), axis=-1
    )


@dataclass(frozen=True)
class Attribute:
    """One attribute function A_k and what the models need to know about it.

    Attributes
    ----------
    name : str
        Registry key, e.g. ``"elongation"``.
    dim : int
        Length of the attribute vector.
    fn : callable
        ``fn(cloud, frame, gripper) -> (dim,) float64``.
    low, high : (dim,) float64
        Range of the attribute (values are clipped into it).
    noise : (dim,) float64
        Standard deviation of one view's measurement around the object's latent value; the
        attribute belief uses it as the measurement noise.
    scale : (dim,) float64
        Typical spread of the attribute among objects of one class; the affordance model's class
        densities use it.
    distance : callable
        ``distance(a (..., dim), b (..., dim)) -> (...)``; the induction rule compares these.
    epsilon : float
        Distance below which a positive example counts as coinciding with a negative one
        (the epsilon-irrelevance of Hjelm et al. 2014, sec. III-B).
    negative_scale : (dim,) float64, optional
        Spread of the not-afforded examples when the attribute is relevant. Default: ``scale``
        (the paper's hypothesis: the negatives form a class of their own). An attribute whose
        afforded objects share a value while the others take any (a one-sided property) sets it
        to about ``population_std``.
    population_mean, population_std : (dim,) float64, optional
        Mean and spread of the attribute over household objects in general (not one class); the
        affordance model's "irrelevant" hypothesis and its prior on class means use them.
        Default: the centre of the range and the std of a uniform distribution on it.
    optional : bool
        Registered but not measured by default: a knowledge base measures it only when its
        ``attributes`` name it, and :func:`defaults` leaves it out.
    doc : str
        What it measures.
    """

    name: str
    dim: int
    fn: AttributeFn = field(repr=False)
    low: tuple[float, ...]
    high: tuple[float, ...]
    noise: tuple[float, ...]
    scale: tuple[float, ...]
    epsilon: float
    population_mean: tuple[float, ...] | None = None
    population_std: tuple[float, ...] | None = None
    negative_scale: tuple[float, ...] | None = None
    optional: bool = False
    doc: str = ""
    distance: Callable[[FloatArray, FloatArray], FloatArray] = field(default=euclidean, repr=False)

    def __post_init__(self) -> None:
        for key in ("low", "high", "noise", "scale"):
            if len(getattr(self, key)) != self.dim:
                raise ValidationError(
                    f"attribute {self.name!r}: {key} must have {self.dim} entries"
                )
        if self.population_mean is None:
            mid = tuple((lo + hi) / 2.0 for lo, hi in zip(self.low, self.high, strict=True))
            object.__setattr__(self, "population_mean", mid)
        if self.population_std is None:
            spread = tuple(
                (hi - lo) / 12.0**0.5 for lo, hi in zip(self.low, self.high, strict=True)
            )
            object.__setattr__(self, "population_std", spread)
        if self.negative_scale is None:
            object.__setattr__(self, "negative_scale", tuple(self.scale))
        for key in ("population_mean", "population_std", "negative_scale"):
            if len(getattr(self, key)) != self.dim:
                raise ValidationError(
                    f"attribute {self.name!r}: {key} must have {self.dim} entries"
                )
        if (
            any(
                s <= 0
                for s in (*self.noise, *self.scale, *self.population_std, *self.negative_scale)
            )
            or self.epsilon < 0
        ):
            raise ValidationError(
                f"attribute {self.name!r}: noise, scale, negative_scale and population_std must be "
                "> 0, epsilon >= 0"
            )

    def __call__(self, cloud: PointCloud, frame: ObjectFrame, gripper: GripperSpec) -> FloatArray:
        value = np.asarray(self.fn(cloud, frame, gripper), dtype=np.float64).reshape(-1)
        if value.shape != (self.dim,):
            raise ValidationError(
                f"attribute {self.name!r} returned shape {value.shape}, not ({self.dim},)"
            )
        return np.clip(value, self.low, self.high)


_REGISTRY: dict[str, Attribute] = {}
_BUILTINS_LOADED = False


_BUILTIN_MODULES = ("gxprob.attributes.shape", "gxprob.attributes.surface")


def register(attribute: Attribute, *, replace: bool = False) -> Attribute:
    """Add an attribute to the registry; re-registering a name needs ``replace=True``."""
    if attribute.fn.__module__ not in _BUILTIN_MODULES:
        _ensure_builtins()  # built-ins first, so that registration order is stable
    if attribute.name in _REGISTRY and not replace:
        raise ValidationError(
            f"attribute {attribute.name!r} is already registered; pass replace=True"
        )
    _REGISTRY[attribute.name] = attribute
    return attribute


def _ensure_builtins() -> None:
    global _BUILTINS_LOADED
    if not _BUILTINS_LOADED:
        _BUILTINS_LOADED = True
        # importing them registers the built-in attributes, then the optional developability
        import gxprob.attributes.shape
        import gxprob.attributes.surface  # noqa: F401


def get(name: str) -> Attribute:
    """The registered attribute ``name``; an unknown name raises ValidationError listing the known ones."""
    _ensure_builtins()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValidationError(
            f"unknown attribute {name!r}; registered: {sorted(_REGISTRY)}"
        ) from None


def names() -> list[str]:
    """Names of the registered attributes, in registration order."""
    _ensure_builtins()
    return list(_REGISTRY)


def defaults() -> list[str]:
    """Names of the registered attributes that are not optional: what a new knowledge base measures
    when its ``attributes`` are not given (the paper's elongation, roundness and size, then any
    attribute a user registered)."""
    _ensure_builtins()
    return [n for n, a in _REGISTRY.items() if not a.optional]


def registered(selection: Iterable[str] | None = None) -> list[Attribute]:
    """The attributes named in ``selection`` (all registered ones when None), in that order."""
    return [get(n) for n in (names() if selection is None else selection)]
