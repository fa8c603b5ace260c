"""The elevation of a grasp plane and the prior ``p(phi | g)`` of eq. (9) (the graspability paper, sec. 4).

The elevation ``phi`` of a plane is its angle to the horizontal plane, ``arccos |w . up|`` in
[0, pi/2] for the plane normal ``w``: 0 for a horizontal section (a side grasp of an upright
object), pi/2 for a vertical one. A grasp's plane contains its closing axis and its approach, so its
normal is the grasp frame's y axis: ``plane_elevation(grasp.pose[:3, 1])`` is the elevation of a
trial grasp, and :meth:`ElevationPrior.from_elevations` turns the elevations of successful trials
into the prior that :func:`~gxprob.decomposition.ellipses.fit_ellipses` uses.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ShapeError, ValidationError

__all__ = ["UP", "ElevationPrior", "PriorLike", "plane_elevation", "prior_values"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

UP = np.array([0.0, 0.0, 1.0])
"""World up, against gravity."""


def plane_elevation(normals: ArrayLike, up: ArrayLike = UP) -> FloatArray:
    """Elevation ``phi`` of planes with unit normals ``(..., 3)``: ``arccos |w . up|`` in [0, pi/2]."""
    w = np.asarray(normals, dtype=np.float64)
    if w.shape[-1:] != (3,):
        raise ShapeError(f"expected plane normals of shape (..., 3), actual shape = {w.shape}")
    norm = np.linalg.norm(w, axis=-1)
    if not np.all(np.isfinite(w)) or np.any(norm < 1e-12):
        raise ValidationError("plane normals must be finite non-zero vectors")
    u = np.asarray(up, dtype=np.float64)
    cos = np.abs(np.einsum("...k,k->...", w, u / np.linalg.norm(u))) / norm
    return np.arccos(np.clip(cos, 0.0, 1.0))


@dataclass(frozen=True, eq=False)
class ElevationPrior:
    """``p(phi | g)``: probability of each of B equal bins of the plane elevation over [0, pi/2].

    ``prior(phi)`` returns the probability of the bin that holds ``phi`` (the value eq. (9) adds).
    Training builds it with :meth:`from_elevations` from the planes of successful trial grasps.

    Attributes
    ----------
    probabilities : (B,) float64
        Non-negative, summing to 1.
    """

    probabilities: FloatArray = field(default_factory=lambda: np.full(9, 1.0 / 9.0))

    def __post_init__(self) -> None:
        p = np.asarray(self.probabilities, dtype=np.float64)
        if p.ndim != 1 or p.size == 0:
            raise ShapeError(f"expected bin probabilities of shape (B,), actual shape = {p.shape}")
        if not np.all(np.isfinite(p)) or np.any(p < 0.0) or abs(p.sum() - 1.0) > 1e-6:
            raise ValidationError(
                f"elevation-prior bins must be non-negative and sum to 1, got sum {p.sum():.6g}; "
                "normalise the counts (ElevationPrior.from_elevations does)"
            )
        p = p.copy()
        p.setflags(write=False)
        object.__setattr__(self, "probabilities", p)

    @classmethod
    def uniform(cls, n_bins: int = 9) -> ElevationPrior:
        """Every elevation equally likely (the untrained default)."""
        if isinstance(n_bins, bool) or not isinstance(n_bins, int) or n_bins < 1:
            raise ValidationError(f"n_bins must be a positive integer, got {n_bins!r}")
        return cls(np.full(n_bins, 1.0 / n_bins))

    @classmethod
    def from_elevations(
        cls, elevations: ArrayLike, n_bins: int = 9, pseudo_count: float = 1.0
    ) -> ElevationPrior:
        """Histogram of plane elevations (rad) of successful grasps, plus ``pseudo_count`` per bin."""
        phi = np.asarray(elevations, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(phi)) or np.any(phi < 0.0) or np.any(phi > math.pi / 2 + 1e-9):
            raise ValidationError("elevations must be finite angles in [0, pi/2] rad")
        if not (math.isfinite(pseudo_count) and pseudo_count >= 0.0):
            raise ValidationError(f"pseudo_count must be >= 0, got {pseudo_count!r}")
        base = cls.uniform(n_bins)
        counts = np.bincount(base.bin(phi), minlength=n_bins) + float(pseudo_count)
        if counts.sum() <= 0.0:
            raise ValidationError("no elevation and no pseudo count: nothing to build a prior from")
        return cls(counts / counts.sum())

    @property
    def edges(self) -> FloatArray:
        """(B + 1,) bin edges (rad)."""
        return np.linspace(0.0, math.pi / 2.0, len(self.probabilities) + 1)

    def bin(self, phi: ArrayLike) -> IntArray:
        """Bin index of each elevation (``pi/2`` falls in the last bin)."""
        x = np.asarray(phi, dtype=np.float64)
        b = np.floor(x / (math.pi / 2.0) * len(self.probabilities)).astype(np.int64)
        return np.clip(b, 0, len(self.probabilities) - 1)

    def __call__(self, phi: ArrayLike) -> FloatArray:
        return self.probabilities[self.bin(phi)]


PriorLike = ElevationPrior | Callable[[FloatArray], ArrayLike] | ArrayLike | None


def prior_values(prior: PriorLike, phi: FloatArray) -> FloatArray:
    """``p(phi | g)`` at elevations ``phi`` from a prior given as an :class:`ElevationPrior`, its bin
    probabilities (B,), a callable, or None (uniform); checked to be probabilities of ``phi``'s shape."""
    if prior is None:
        prior = ElevationPrior.uniform()
    elif not isinstance(prior, ElevationPrior) and not callable(prior):
        prior = ElevationPrior(np.asarray(prior, dtype=np.float64))
    out = np.asarray(prior(phi), dtype=np.float64)
    if out.shape != phi.shape or not np.all(np.isfinite(out)) or np.any((out < 0) | (out > 1)):
        raise ValidationError(
            f"the elevation prior must map elevations of shape {phi.shape} to probabilities in "
            f"[0, 1] of the same shape, got shape {out.shape}"
        )
    return out
