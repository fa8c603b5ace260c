"""Maths on the unit sphere S^2: von Mises-Fisher densities (plain and axial), their CDFs and sampling.

Functions take and return ``torch`` tensors (numpy arrays are accepted and converted, keeping float64),
broadcast over leading dimensions and keep everything in log space. The vMF density on S^2 is

    vMF(x; mu, kappa) = C(kappa) exp(kappa mu.x),    C(kappa) = kappa / (4 pi sinh kappa),

and the *axial* vMF used for surface normals (a normal and its opposite are the same surface, Hjelm et al. 2014
sec. IV-C, "two antipodal von Mises-Fisher distributions") is the even mixture

    0.5 vMF(x; mu, kappa) + 0.5 vMF(x; -mu, kappa) = C(kappa) cosh(kappa mu.x).

Both are evaluated in a form that neither overflows nor loses precision for large kappa (no
``exp(kappa)`` or ``sinh(kappa)`` is ever formed) and that tends to the uniform density 1 / (4 pi) as
kappa -> 0. Sampling uses Wood's (1994) algorithm, which on S^2 needs no rejection step: the cosine to
the mean direction has the closed-form inverse CDF ``t = 1 + log(u + (1 - u) exp(-2 kappa)) / kappa``.

Bandwidths follow nuklei: an orientation bandwidth ``ori_h`` (rad) maps to the concentration
``kappa = 1 / ori_h**2`` (:func:`concentration_from_ori_h`). For small angles the vMF is then a
Gaussian in the tangent plane with standard deviation ``ori_h`` along each tangent axis.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numpy.typing import ArrayLike

from gxprob.errors import ShapeError, ValidationError

__all__ = [
    "UNIT_NORM_ATOL",
    "as_tensor",
    "axial_vmf_cos_cdf",
    "concentration_from_ori_h",
    "log_axial_vmf_prob",
    "log_vmf_normalizer",
    "log_vmf_prob",
    "make_generator",
    "ori_h_from_concentration",
    "sample_axial_vmf",
    "sample_uniform_sphere",
    "sample_vmf",
    "tangent_basis",
    "validate_unit_vectors",
    "vmf_cos_cdf",
]

UNIT_NORM_ATOL = 1e-6
"""Largest deviation ``| |n| - 1 |`` accepted for a unit vector at a public boundary."""

_LOG_4PI = math.log(4.0 * math.pi)
_SMALL_X = 1e-6  # below this, log(x / (1 - exp(-x))) is replaced by its series x / 2


def as_tensor(
    x: ArrayLike | torch.Tensor, name: str, dtype: torch.dtype | None = None
) -> torch.Tensor:
    """Convert ``x`` to a floating tensor (float64 for numpy input) or raise :class:`ValidationError`."""
    if isinstance(x, torch.Tensor):
        t = x
    else:
        try:
            t = torch.as_tensor(np.asarray(x, dtype=np.float64))
        except (TypeError, ValueError) as exc:
            raise ValidationError(
                f"{name} must be a numeric array, got {type(x).__name__}"
            ) from exc
    if dtype is not None:
        t = t.to(dtype)
    elif not t.is_floating_point():
        t = t.to(torch.get_default_dtype())
    return t


def validate_unit_vectors(
    x: ArrayLike | torch.Tensor, name: str, *, atol: float = UNIT_NORM_ATOL
) -> torch.Tensor:
    """Check that ``x`` holds finite unit vectors of shape ``(..., 3)`` and return it as a tensor.

    Raises
    ------
    ShapeError
        The last dimension is not 3.
    ValidationError
        NaN or inf, or a norm further than ``atol`` from 1.
    """
    t = as_tensor(x, name)
    if t.ndim < 1 or t.shape[-1] != 3:
        raise ShapeError(
            f"expected {name} to have rightmost dim 3, actual shape = {tuple(t.shape)}"
        )
    if not bool(torch.isfinite(t).all()):
        raise ValidationError(f"{name} contains NaN or inf; give finite unit vectors")
    err = (torch.linalg.vector_norm(t, dim=-1) - 1.0).abs()
    if err.numel() and float(err.max()) > atol:
        raise ValidationError(
            f"{name} must be unit vectors (max | |n| - 1 | = {float(err.max()):.3g} > {atol:g}); "
            "normalise them first, e.g. n / np.linalg.norm(n, axis=-1, keepdims=True)"
        )
    return t


def concentration_from_ori_h(ori_h: ArrayLike | torch.Tensor) -> torch.Tensor:
    """vMF concentration ``kappa = 1 / ori_h**2`` of an orientation bandwidth ``ori_h`` (rad)."""
    h = as_tensor(ori_h, "ori_h")
    return 1.0 / (h * h)


def ori_h_from_concentration(kappa: ArrayLike | torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`concentration_from_ori_h`: ``ori_h = 1 / sqrt(kappa)`` (rad)."""
    k = as_tensor(kappa, "kappa")
    return torch.rsqrt(k)


def _log_x_over_one_minus_exp(x: torch.Tensor) -> torch.Tensor:
    """``log(x / (1 - exp(-x)))`` for ``x >= 0``, stable at 0 (series ``x / 2``) and for large x."""
    small = x < _SMALL_X
    safe = torch.where(small, torch.ones_like(x), x)
    return torch.where(small, 0.5 * x, torch.log(safe) - torch.log(-torch.expm1(-safe)))


def log_vmf_normalizer(kappa: ArrayLike | torch.Tensor) -> torch.Tensor:
    """``log C(kappa)`` with ``C(kappa) = kappa / (4 pi sinh kappa)``, the vMF constant on S^2.

    The same constant normalises the axial vMF ``C(kappa) cosh(kappa mu.x)``. Evaluated as
    ``log(2 kappa / (1 - exp(-2 kappa))) - kappa - log(4 pi)``: exact for large kappa (where
    ``sinh`` overflows) and equal to ``-log(4 pi)`` at kappa = 0.

    Parameters
    ----------
    kappa : (...) array_like
        Concentrations, ``>= 0``.

    Returns
    -------
    (...) tensor
    """
    k = as_tensor(kappa, "kappa")
    return _log_x_over_one_minus_exp(2.0 * k) - k - _LOG_4PI


def log_vmf_prob(x: torch.Tensor, mu: torch.Tensor, kappa: torch.Tensor | float) -> torch.Tensor:
    """Log density of vMF(mu, kappa) at unit vectors ``x`` (w.r.t. the area measure on S^2).

    Parameters
    ----------
    x, mu : (..., 3) tensors
        Unit vectors (not checked here; see :func:`validate_unit_vectors`).
    kappa : (...) tensor or float
        Concentrations, ``>= 0``.

    Returns
    -------
    (...) tensor, broadcast over ``x``, ``mu`` and ``kappa``.
    """
    k = torch.as_tensor(kappa, dtype=x.dtype)
    t = (x * mu).sum(-1)
    # log C + kappa t = log(2 kappa / (1 - exp(-2 kappa))) - log(4 pi) - kappa (1 - t)
    return _log_x_over_one_minus_exp(2.0 * k) - _LOG_4PI - k * (1.0 - t)


def log_axial_vmf_prob(
    x: torch.Tensor, mu: torch.Tensor, kappa: torch.Tensor | float
) -> torch.Tensor:
    """Log density of the axial vMF ``0.5 vMF(x; mu, kappa) + 0.5 vMF(x; -mu, kappa)``.

    Equal to ``log C(kappa) + log cosh(kappa mu.x)``, evaluated as
    ``log(2k / (1 - e^{-2k})) - log(8 pi) - k (1 - |t|) + log1p(e^{-2k|t|})`` with ``t = mu.x``:
    even in ``x`` (``x`` and ``-x`` give bit-identical values) and stable for any ``kappa >= 0``.

    Parameters
    ----------
    x, mu : (..., 3) tensors
        Unit vectors.
    kappa : (...) tensor or float
        Concentrations, ``>= 0``.

    Returns
    -------
    (...) tensor
    """
    k = torch.as_tensor(kappa, dtype=x.dtype)
    a = (x * mu).sum(-1).abs()
    return (
        _log_x_over_one_minus_exp(2.0 * k)
        - (_LOG_4PI + math.log(2.0))
        - k * (1.0 - a)
        + torch.log1p(torch.exp(-2.0 * k * a))
    )


def vmf_cos_cdf(t: ArrayLike | torch.Tensor, kappa: ArrayLike | torch.Tensor) -> torch.Tensor:
    """CDF of the cosine ``t = mu.x`` to the mean direction under vMF(mu, kappa) on S^2.

    ``F(t) = (exp(kappa t) - exp(-kappa)) / (exp(kappa) - exp(-kappa))`` on [-1, 1], evaluated as
    ``exp(kappa (t - 1)) (1 - exp(-kappa (t + 1))) / (1 - exp(-2 kappa))``; ``(t + 1) / 2`` at kappa 0.
    """
    t = as_tensor(t, "t").clamp(-1.0, 1.0)
    k = torch.as_tensor(as_tensor(kappa, "kappa"), dtype=t.dtype)
    small = k < _SMALL_X
    ks = torch.where(small, torch.ones_like(k), k)
    exact = torch.exp(ks * (t - 1.0)) * -torch.expm1(-ks * (t + 1.0)) / -torch.expm1(-2.0 * ks)
    return torch.where(small, 0.5 * (t + 1.0), exact)


def axial_vmf_cos_cdf(t: ArrayLike | torch.Tensor, kappa: ArrayLike | torch.Tensor) -> torch.Tensor:
    """CDF of ``t = mu.x`` under the axial vMF, whose density in t is ``kappa cosh(kappa t) / (2 sinh kappa)``.

    ``G(t) = 1/2 + sign(t) sinh(kappa |t|) / (2 sinh kappa)``, evaluated without ``sinh`` overflow.
    """
    t = as_tensor(t, "t").clamp(-1.0, 1.0)
    k = torch.as_tensor(as_tensor(kappa, "kappa"), dtype=t.dtype)
    a = t.abs()
    small = k < _SMALL_X
    ks = torch.where(small, torch.ones_like(k), k)
    # sinh(k a) / sinh(k) = exp(k (a - 1)) (1 - exp(-2 k a)) / (1 - exp(-2 k))
    ratio = torch.exp(ks * (a - 1.0)) * torch.expm1(-2.0 * ks * a) / torch.expm1(-2.0 * ks)
    ratio = torch.where(small, a, ratio)
    return 0.5 + 0.5 * torch.sign(t) * ratio


def make_generator(
    seed: int | None = None, generator: torch.Generator | None = None
) -> torch.Generator:
    """A ``torch.Generator`` from a seed, or the given generator (not both).

    ``seed=None`` and ``generator=None`` give a freshly, non-deterministically seeded generator.
    """
    if generator is not None:
        if seed is not None:
            raise ValidationError("give either seed or generator, not both")
        if not isinstance(generator, torch.Generator):
            raise ValidationError(
                f"generator must be a torch.Generator, got {type(generator).__name__}"
            )
        return generator
    g = torch.Generator()
    if seed is None:
        g.seed()
    else:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValidationError(f"seed must be a non-negative integer, got {seed!r}")
        g.manual_seed(int(seed))
    return g


def tangent_basis(n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Two unit vectors ``(u, v)`` with ``(u, v, n)`` a right-handed orthonormal frame.

    Branch-free construction of Duff et al. (2017), continuous except on the half-plane where
    ``n_z`` changes sign; exact to rounding for every unit ``n`` (no near-parallel reference vector).

    Parameters
    ----------
    n : (..., 3) tensor
        Unit vectors.

    Returns
    -------
    u, v : (..., 3) tensors
    """
    x, y, z = n.unbind(-1)
    sign = torch.where(z >= 0.0, torch.ones_like(z), -torch.ones_like(z))
    a = -1.0 / (sign + z)
    b = x * y * a
    u = torch.stack([1.0 + sign * x * x * a, sign * b, -sign * x], dim=-1)
    v = torch.stack([b, sign + y * y * a, -y], dim=-1)
    return u, v


def _sample_shape(sample_shape: tuple[int, ...] | torch.Size | int) -> torch.Size:
    if isinstance(sample_shape, int):
        return torch.Size((sample_shape,))
    return torch.Size(sample_shape)


def sample_vmf(
    mu: ArrayLike | torch.Tensor,
    kappa: ArrayLike | torch.Tensor,
    sample_shape: tuple[int, ...] | torch.Size | int = (),
    *,
    seed: int | None = None,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Draw from vMF(mu, kappa) on S^2 by Wood's algorithm (exact inverse CDF of the cosine).

    Parameters
    ----------
    mu : (..., 3) array_like
        Mean directions (unit vectors).
    kappa : (...) array_like
        Concentrations, ``>= 0``; broadcast against ``mu[..., 0]``.
    sample_shape : tuple of int
        Leading shape of the draw.
    seed, generator
        Seed of a fresh ``torch.Generator``, or a generator to draw from.

    Returns
    -------
    (*sample_shape, *batch, 3) tensor of unit vectors, ``batch = broadcast(mu[..., 0], kappa)``.
    """
    mu_t = as_tensor(mu, "mu")
    k = torch.as_tensor(as_tensor(kappa, "kappa"), dtype=mu_t.dtype)
    g = make_generator(seed, generator)
    batch = torch.broadcast_shapes(mu_t.shape[:-1], k.shape)
    shape = _sample_shape(sample_shape) + batch
    mu_b = mu_t.expand(*batch, 3)
    k_b = k.expand(batch)
    u = torch.rand(shape, generator=g, dtype=mu_t.dtype)
    phi = (2.0 * math.pi) * torch.rand(shape, generator=g, dtype=mu_t.dtype)
    # t = 1 + log(u + (1 - u) exp(-2k)) / k  = 1 + log1p((1 - u) expm1(-2k)) / k; 2u - 1 at k = 0
    small = k_b < _SMALL_X
    ks = torch.where(small, torch.ones_like(k_b), k_b)
    t = 1.0 + torch.log1p((1.0 - u) * torch.expm1(-2.0 * ks)) / ks
    t = torch.where(small, 2.0 * u - 1.0, t).clamp(-1.0, 1.0)
    r = torch.sqrt((1.0 - t) * (1.0 + t))
    e1, e2 = tangent_basis(mu_b)
    out = (
        t[..., None] * mu_b
        + (r * torch.cos(phi))[..., None] * e1
        + (r * torch.sin(phi))[..., None] * e2
    )
    return out / torch.linalg.vector_norm(out, dim=-1, keepdim=True)


def sample_axial_vmf(
    mu: ArrayLike | torch.Tensor,
    kappa: ArrayLike | torch.Tensor,
    sample_shape: tuple[int, ...] | torch.Size | int = (),
    *,
    seed: int | None = None,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Draw from the axial vMF ``0.5 vMF(mu, kappa) + 0.5 vMF(-mu, kappa)`` (shapes as :func:`sample_vmf`)."""
    g = make_generator(seed, generator)
    x = sample_vmf(mu, kappa, sample_shape, generator=g)
    flip = torch.rand(x.shape[:-1], generator=g, dtype=x.dtype) < 0.5
    return torch.where(flip[..., None], -x, x)


def sample_uniform_sphere(
    sample_shape: tuple[int, ...] | torch.Size | int,
    *,
    seed: int | None = None,
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float64,
) -> torch.Tensor:
    """Uniform unit vectors of shape ``(*sample_shape, 3)`` (normalised Gaussians)."""
    g = make_generator(seed, generator)
    z = torch.randn((*_sample_shape(sample_shape), 3), generator=g, dtype=dtype)
    return z / torch.linalg.vector_norm(z, dim=-1, keepdim=True)
