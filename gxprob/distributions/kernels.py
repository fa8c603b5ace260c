"""Surface-point kernels as Pyro distributions, named by their domain as in nuklei.

* :class:`R3Kernel` - isotropic Gaussian on R^3: position ``loc`` (m), bandwidth ``loc_h`` (m, the
  standard deviation along each axis).
* :class:`S2PKernel` - axial orientation kernel on S^2 ("P" for projective: ``n`` and ``-n`` are the
  same surface), the two antipodal von Mises-Fisher distributions of Hjelm et al. 2014 sec. IV-C:
  ``0.5 vMF(n; ori, kappa) + 0.5 vMF(n; -ori, kappa)``, with ``kappa = 1 / ori_h**2`` (``ori_h`` in rad;
  see :func:`gxprob.geometry.sphere.concentration_from_ori_h`).
* :class:`R3xS2PKernel` - their product, the surface-point kernel. Its values are ``(..., 6)`` vectors
  ``[x, y, z, nx, ny, nz]``: a position and a unit normal (:meth:`R3xS2PKernel.join` builds them).

Densities are with respect to Lebesgue measure on R^3 times the area measure on S^2, so each kernel
integrates to one over its domain. Parameters broadcast to a common ``batch_shape``; values broadcast
against it on the left (``sample_shape + batch_shape + event_shape``), as in every torch distribution.

Validation follows ``validate_args`` (default: torch's global flag, on unless switched off): parameters
are checked at construction and values in :meth:`log_prob`, raising :class:`~gxprob.errors.ShapeError`
or :class:`~gxprob.errors.ValidationError` that name what was wrong. Hot paths pass
``validate_args=False``.
"""

from __future__ import annotations

import math

import torch
from pyro.distributions import TorchDistribution, constraints
from torch.distributions import Distribution

from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry import sphere

__all__ = ["R3Kernel", "R3xS2PKernel", "S2PKernel", "r3xs2"]

_LOG_2PI = math.log(2.0 * math.pi)
_SampleShape = torch.Size | tuple[int, ...]
_EMPTY = torch.Size()


class _R3xS2(constraints.Constraint):
    """Vectors ``(..., 6)``: a finite position and a unit normal (tolerance ``sphere.UNIT_NORM_ATOL``)."""

    event_dim = 1

    def check(self, value: torch.Tensor) -> torch.Tensor:
        finite = torch.isfinite(value).all(-1)
        norm = torch.linalg.vector_norm(value[..., 3:], dim=-1)
        return finite & ((norm - 1.0).abs() <= sphere.UNIT_NORM_ATOL)

    def __repr__(self) -> str:
        return "R3xS2"


r3xs2 = _R3xS2()
"""Support of :class:`R3xS2PKernel`: a position in R^3 and a unit normal, concatenated."""


def _resolve_validate(validate_args: bool | None) -> bool:
    return Distribution._validate_args if validate_args is None else bool(validate_args)


def _float_params(**named: object) -> tuple[list[torch.Tensor], torch.dtype]:
    """Tensors of the named parameters and their common dtype.

    Python scalars adopt the dtype of the array parameters (as in ``torch.distributions``); numpy and
    list input is float64.
    """
    tensors, dtype = [], None
    for name, x in named.items():
        t = sphere.as_tensor(x, name)  # type: ignore[arg-type]
        tensors.append(t)
        if not isinstance(x, int | float):
            dtype = t.dtype if dtype is None else torch.promote_types(dtype, t.dtype)
    return tensors, (torch.float64 if dtype is None else dtype)


def _batch_shape(**named: torch.Size) -> torch.Size:
    try:
        return torch.broadcast_shapes(*named.values())
    except RuntimeError as exc:
        got = ", ".join(f"{k} {tuple(v)}" for k, v in named.items())
        raise ShapeError(f"kernel parameters do not broadcast to one batch shape: {got}") from exc


def _check_shape3(t: torch.Tensor, name: str) -> None:
    if t.ndim < 1 or t.shape[-1] != 3:
        raise ShapeError(
            f"expected {name} to have rightmost dim 3, actual shape = {tuple(t.shape)}"
        )


def _check_vectors(t: torch.Tensor, name: str) -> None:
    _check_shape3(t, name)
    if not bool(torch.isfinite(t).all()):
        raise ValidationError(f"{name} contains NaN or inf; give finite values")


def _check_bandwidth(t: torch.Tensor, name: str, unit: str) -> None:
    if t.numel() == 0:
        return
    if not bool(torch.isfinite(t).all()) or bool((t <= 0.0).any()):
        raise ValidationError(
            f"{name} must be positive and finite ({unit}), got values in "
            f"[{float(t.min()):.4g}, {float(t.max()):.4g}]"
        )


def _check_value(value: torch.Tensor, width: int, batch_shape: torch.Size, what: str) -> None:
    if value.ndim < 1 or value.shape[-1] != width:
        raise ShapeError(
            f"expected {what} values to have rightmost dim {width}, actual shape = {tuple(value.shape)}"
        )
    try:
        torch.broadcast_shapes(value.shape[:-1], batch_shape)
    except RuntimeError as exc:
        raise ShapeError(
            f"{what} values of shape {tuple(value.shape)} do not broadcast against batch_shape "
            f"{tuple(batch_shape)}"
        ) from exc
    if not bool(torch.isfinite(value).all()):
        raise ValidationError(f"{what} values contain NaN or inf")


class R3Kernel(TorchDistribution):
    """Isotropic Gaussian position kernel ``N(x; loc, loc_h**2 I)`` on R^3.

    Parameters
    ----------
    loc : (..., 3) array_like
        Kernel centre (m).
    loc_h : (...) array_like or float
        Standard deviation along each axis (m), ``> 0``.
    validate_args : bool, optional
        Check parameters now and values in :meth:`log_prob` (default: torch's global flag).
    """

    arg_constraints = {"loc": constraints.real_vector, "loc_h": constraints.positive}
    support = constraints.real_vector
    has_rsample = True

    def __init__(self, loc: object, loc_h: object, validate_args: bool | None = None) -> None:
        (loc_t, h_t), dtype = _float_params(loc=loc, loc_h=loc_h)
        validate = _resolve_validate(validate_args)
        _check_shape3(loc_t, "loc")
        if validate:
            _check_vectors(loc_t, "loc")
            _check_bandwidth(h_t, "loc_h", "metres")
        batch = _batch_shape(loc=loc_t.shape[:-1], loc_h=h_t.shape)
        self.loc = loc_t.to(dtype).expand(*batch, 3)
        self.loc_h = h_t.to(dtype).expand(batch)
        super().__init__(batch, torch.Size((3,)), validate_args=False)
        self._validate_args = validate

    def expand(self, batch_shape: _SampleShape, _instance: R3Kernel | None = None) -> R3Kernel:
        new = self._get_checked_instance(R3Kernel, _instance)
        batch = torch.Size(batch_shape)
        new.loc = self.loc.expand(*batch, 3)
        new.loc_h = self.loc_h.expand(batch)
        super(R3Kernel, new).__init__(batch, self.event_shape, validate_args=False)
        new._validate_args = self._validate_args
        return new

    @property
    def mean(self) -> torch.Tensor:
        return self.loc

    @property
    def variance(self) -> torch.Tensor:
        return (self.loc_h**2)[..., None].expand(self.loc.shape)

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Log density at positions ``value`` ``(..., 3)``; returns the broadcast batch shape."""
        value = sphere.as_tensor(value, "value", self.loc.dtype)
        if self._validate_args:
            _check_value(value, 3, self.batch_shape, "R3Kernel")
        d2 = ((value - self.loc) ** 2).sum(-1)
        h = self.loc_h
        return -1.5 * _LOG_2PI - 3.0 * torch.log(h) - 0.5 * d2 / (h * h)

    def rsample(
        self,
        sample_shape: _SampleShape = _EMPTY,
        *,
        seed: int | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Reparameterised draw ``loc + loc_h * eps`` of shape ``sample_shape + batch_shape + (3,)``."""
        g = sphere.make_generator(seed, generator)
        shape = self._extended_shape(torch.Size(sample_shape))
        eps = torch.randn(shape, generator=g, dtype=self.loc.dtype)
        return self.loc + self.loc_h[..., None] * eps

    def sample(
        self,
        sample_shape: _SampleShape = _EMPTY,
        *,
        seed: int | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Draw of shape ``sample_shape + batch_shape + (3,)`` (no gradient)."""
        with torch.no_grad():
            return self.rsample(sample_shape, seed=seed, generator=generator)


class S2PKernel(TorchDistribution):
    """Axial orientation kernel on S^2: ``0.5 vMF(n; ori, kappa) + 0.5 vMF(n; -ori, kappa)``.

    The density is ``C(kappa) cosh(kappa ori.n)`` with ``C(kappa) = kappa / (4 pi sinh kappa)`` and
    ``kappa = 1 / ori_h**2``; it is even in ``n`` and evaluated stably for any concentration
    (:func:`gxprob.geometry.sphere.log_axial_vmf_prob`).

    Parameters
    ----------
    ori : (..., 3) array_like
        Kernel axis (unit vector; its sign does not matter).
    ori_h : (...) array_like or float
        Orientation bandwidth (rad), ``> 0``.
    validate_args : bool, optional
        Check parameters now and values in :meth:`log_prob` (default: torch's global flag).
    """

    arg_constraints = {"ori": constraints.sphere, "ori_h": constraints.positive}
    support = constraints.sphere
    has_rsample = False

    def __init__(self, ori: object, ori_h: object, validate_args: bool | None = None) -> None:
        (ori_t, h_t), dtype = _float_params(ori=ori, ori_h=ori_h)
        validate = _resolve_validate(validate_args)
        _check_shape3(ori_t, "ori")
        if validate:
            sphere.validate_unit_vectors(ori_t, "ori")
            _check_bandwidth(h_t, "ori_h", "radians")
        batch = _batch_shape(ori=ori_t.shape[:-1], ori_h=h_t.shape)
        self.ori = ori_t.to(dtype).expand(*batch, 3)
        self.ori_h = h_t.to(dtype).expand(batch)
        super().__init__(batch, torch.Size((3,)), validate_args=False)
        self._validate_args = validate

    def expand(self, batch_shape: _SampleShape, _instance: S2PKernel | None = None) -> S2PKernel:
        new = self._get_checked_instance(S2PKernel, _instance)
        batch = torch.Size(batch_shape)
        new.ori = self.ori.expand(*batch, 3)
        new.ori_h = self.ori_h.expand(batch)
        super(S2PKernel, new).__init__(batch, self.event_shape, validate_args=False)
        new._validate_args = self._validate_args
        return new

    @property
    def concentration(self) -> torch.Tensor:
        """vMF concentration ``kappa = 1 / ori_h**2``, shape ``batch_shape``."""
        return sphere.concentration_from_ori_h(self.ori_h)

    @property
    def mean(self) -> torch.Tensor:
        """The mean of an axial distribution is the zero vector (``n`` and ``-n`` cancel)."""
        return torch.zeros_like(self.ori)

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Log density at unit vectors ``value`` ``(..., 3)``; returns the broadcast batch shape."""
        value = sphere.as_tensor(value, "value", self.ori.dtype)
        if self._validate_args:
            _check_value(value, 3, self.batch_shape, "S2PKernel")
            sphere.validate_unit_vectors(value, "S2PKernel values")
        return sphere.log_axial_vmf_prob(value, self.ori, self.concentration)

    def sample(
        self,
        sample_shape: _SampleShape = _EMPTY,
        *,
        seed: int | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Unit vectors of shape ``sample_shape + batch_shape + (3,)`` (Wood's algorithm, random sign)."""
        with torch.no_grad():
            return sphere.sample_axial_vmf(
                self.ori,
                self.concentration,
                torch.Size(sample_shape),
                seed=seed,
                generator=generator,
            )


class R3xS2PKernel(TorchDistribution):
    """Surface-point kernel on R^3 x S^2: ``R3Kernel(loc, loc_h) * S2PKernel(ori, ori_h)``.

    Values are ``(..., 6)``: ``value[..., :3]`` the position (m), ``value[..., 3:]`` the unit normal.

    Parameters
    ----------
    loc : (..., 3) array_like
        Position of the kernel (m).
    ori : (..., 3) array_like
        Surface normal at the kernel (unit vector, sign irrelevant).
    loc_h : (...) array_like or float
        Position bandwidth (m), ``> 0``.
    ori_h : (...) array_like or float
        Orientation bandwidth (rad), ``> 0``; ``kappa = 1 / ori_h**2``.
    validate_args : bool, optional
        Check parameters now and values in :meth:`log_prob` (default: torch's global flag).
    """

    arg_constraints = {
        "loc": constraints.real_vector,
        "ori": constraints.sphere,
        "loc_h": constraints.positive,
        "ori_h": constraints.positive,
    }
    support = r3xs2
    has_rsample = False

    def __init__(
        self,
        loc: object,
        ori: object,
        loc_h: object,
        ori_h: object,
        validate_args: bool | None = None,
    ) -> None:
        validate = _resolve_validate(validate_args)
        (loc_t, ori_t, lh_t, oh_t), dtype = _float_params(
            loc=loc, ori=ori, loc_h=loc_h, ori_h=ori_h
        )
        _check_shape3(loc_t, "loc")
        _check_shape3(ori_t, "ori")
        if validate:
            _check_vectors(loc_t, "loc")
            sphere.validate_unit_vectors(ori_t, "ori")
            _check_bandwidth(lh_t, "loc_h", "metres")
            _check_bandwidth(oh_t, "ori_h", "radians")
        batch = _batch_shape(
            loc=loc_t.shape[:-1], ori=ori_t.shape[:-1], loc_h=lh_t.shape, ori_h=oh_t.shape
        )
        self.loc = loc_t.to(dtype).expand(*batch, 3)
        self.ori = ori_t.to(dtype).expand(*batch, 3)
        self.loc_h = lh_t.to(dtype).expand(batch)
        self.ori_h = oh_t.to(dtype).expand(batch)
        super().__init__(batch, torch.Size((6,)), validate_args=False)
        self._validate_args = validate

    def expand(
        self, batch_shape: _SampleShape, _instance: R3xS2PKernel | None = None
    ) -> R3xS2PKernel:
        new = self._get_checked_instance(R3xS2PKernel, _instance)
        batch = torch.Size(batch_shape)
        new.loc = self.loc.expand(*batch, 3)
        new.ori = self.ori.expand(*batch, 3)
        new.loc_h = self.loc_h.expand(batch)
        new.ori_h = self.ori_h.expand(batch)
        super(R3xS2PKernel, new).__init__(batch, self.event_shape, validate_args=False)
        new._validate_args = self._validate_args
        return new

    @staticmethod
    def join(points: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
        """Concatenate positions ``(..., 3)`` and normals ``(..., 3)`` into values ``(..., 6)``."""
        p, n = sphere.as_tensor(points, "points"), sphere.as_tensor(normals, "normals")
        if p.shape[-1:] != (3,) or n.shape[-1:] != (3,):
            raise ShapeError(
                f"expected points and normals of shape (..., 3), actual shapes = "
                f"{tuple(p.shape)}, {tuple(n.shape)}"
            )
        p, n = torch.broadcast_tensors(p, n.to(p.dtype))
        return torch.cat([p, n], dim=-1)

    @staticmethod
    def split(value: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Positions and normals ``(..., 3)`` of values ``(..., 6)`` (views, no copy)."""
        return value[..., :3], value[..., 3:]

    @property
    def concentration(self) -> torch.Tensor:
        """vMF concentration ``kappa = 1 / ori_h**2``, shape ``batch_shape``."""
        return sphere.concentration_from_ori_h(self.ori_h)

    @property
    def position(self) -> R3Kernel:
        """The position factor as an :class:`R3Kernel` (same batch shape)."""
        return R3Kernel(self.loc, self.loc_h, validate_args=False)

    @property
    def orientation(self) -> S2PKernel:
        """The orientation factor as an :class:`S2PKernel` (same batch shape)."""
        return S2PKernel(self.ori, self.ori_h, validate_args=False)

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Log density at ``value`` ``(..., 6)`` (position, unit normal); returns the batch shape."""
        value = sphere.as_tensor(value, "value", self.loc.dtype)
        if self._validate_args:
            _check_value(value, 6, self.batch_shape, "R3xS2PKernel")
            sphere.validate_unit_vectors(value[..., 3:], "R3xS2PKernel normals")
        x, n = value[..., :3], value[..., 3:]
        h = self.loc_h
        d2 = ((x - self.loc) ** 2).sum(-1)
        log_pos = -1.5 * _LOG_2PI - 3.0 * torch.log(h) - 0.5 * d2 / (h * h)
        return log_pos + sphere.log_axial_vmf_prob(n, self.ori, self.concentration)

    def sample(
        self,
        sample_shape: _SampleShape = _EMPTY,
        *,
        seed: int | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Draw values ``sample_shape + batch_shape + (6,)``: Gaussian position, axial-vMF normal."""
        g = sphere.make_generator(seed, generator)
        shape = torch.Size(sample_shape)
        with torch.no_grad():
            eps = torch.randn(
                (*self._extended_shape(shape)[:-1], 3), generator=g, dtype=self.loc.dtype
            )
            x = self.loc + self.loc_h[..., None] * eps
            n = sphere.sample_axial_vmf(self.ori, self.concentration, shape, generator=g)
        return torch.cat([x, n], dim=-1)
