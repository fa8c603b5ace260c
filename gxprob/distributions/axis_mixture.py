"""A mixture of normals truncated to [0, 1]: the task-constraint density along the main axis.

Hjelm et al. 2014, eq. (3): ``t(y) = sum_n pi_n N(y | mu_n, sigma_n)``, here with every component
renormalised on the unit interval (the main axis, normalised to unit length) so that ``t``
integrates to one on [0, 1]::

    t(y) = sum_n pi_n N(y | mu_n, sigma_n) / Z_n,
    Z_n = Phi((1 - mu_n) / sigma_n) - Phi(-mu_n / sigma_n)
"""

from __future__ import annotations

import math

import torch
from pyro.distributions import TorchDistribution, constraints
from torch.distributions.utils import broadcast_all

from gxprob.errors import ShapeError

__all__ = ["TruncatedNormalMixture"]

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def _ndtr(x: torch.Tensor) -> torch.Tensor:
    """Standard normal CDF, accurate in the lower tail (``torch.special.ndtr`` is not below -5)."""
    return 0.5 * torch.special.erfc(-x / math.sqrt(2.0))


def _log_interval_mass(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``log(Phi(b) - Phi(a))`` for ``a < b``, stable in both tails (flips when ``a > 0``)."""
    flip = a > 0
    lo = torch.where(flip, -b, a)
    hi = torch.where(flip, -a, b)
    log_hi = torch.special.log_ndtr(hi)
    log_lo = torch.special.log_ndtr(lo)
    return log_hi + torch.log1p(-torch.exp(log_lo - log_hi))


class TruncatedNormalMixture(TorchDistribution):
    """Mixture of K normals, each truncated to and renormalised on [0, 1].

    Parameters
    ----------
    weights : (..., K) tensor
        Mixture weights on the simplex.
    loc : (..., K) tensor
        Component locations (the untruncated means).
    scale : (..., K) tensor or float
        Component standard deviations (> 0).
    validate_args : bool, optional
        Check the parameters and, in :meth:`log_prob`, that values lie in [0, 1]. Without
        validation a value outside [0, 1] has log density ``-inf``.

    Notes
    -----
    ``batch_shape`` is the broadcast shape of the parameters without their last dimension;
    ``event_shape`` is ``()``.
    """

    arg_constraints = {
        "weights": constraints.simplex,
        "loc": constraints.real,
        "scale": constraints.positive,
    }
    support = constraints.unit_interval
    has_rsample = False

    def __init__(
        self,
        weights: torch.Tensor,
        loc: torch.Tensor,
        scale: torch.Tensor | float,
        validate_args: bool | None = None,
    ) -> None:
        weights, loc, scale = broadcast_all(weights, loc, scale)
        if loc.dim() < 1 or loc.shape[-1] < 1:
            raise ShapeError(
                f"Expected weights, loc and scale with a rightmost component dim K >= 1, "
                f"actual shape = {tuple(loc.shape)}"
            )
        self.weights, self.loc, self.scale = weights, loc, scale
        super().__init__(batch_shape=loc.shape[:-1], validate_args=validate_args)

    @property
    def num_components(self) -> int:
        """K."""
        return int(self.loc.shape[-1])

    def expand(self, batch_shape: torch.Size, _instance=None) -> TruncatedNormalMixture:
        new = self._get_checked_instance(TruncatedNormalMixture, _instance)
        shape = torch.Size((*batch_shape, self.num_components))
        new.weights = self.weights.expand(shape)
        new.loc = self.loc.expand(shape)
        new.scale = self.scale.expand(shape)
        super(TruncatedNormalMixture, new).__init__(torch.Size(batch_shape), validate_args=False)
        new._validate_args = self._validate_args
        return new

    # ------------------------------------------------------------------ component quantities
    def _bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        return (0.0 - self.loc) / self.scale, (1.0 - self.loc) / self.scale

    def _log_z(self) -> torch.Tensor:
        a, b = self._bounds()
        return _log_interval_mass(a, b)

    def component_log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Log density of each truncated component: ``value (...) -> (..., K)``, -inf off [0, 1]."""
        value = torch.as_tensor(value, dtype=self.loc.dtype, device=self.loc.device).unsqueeze(-1)
        z = (value - self.loc) / self.scale
        lp = -0.5 * z * z - _LOG_SQRT_2PI - torch.log(self.scale) - self._log_z()
        inside = (value >= 0.0) & (value <= 1.0)
        return torch.where(inside, lp, torch.full_like(lp, -math.inf))

    # ------------------------------------------------------------------ distribution API
    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """Log density ``log t(y)``: ``value (sample_shape + batch_shape) -> same shape``."""
        if self._validate_args:
            self._validate_sample(torch.as_tensor(value, dtype=self.loc.dtype))
        return torch.logsumexp(torch.log(self.weights) + self.component_log_prob(value), dim=-1)

    def cdf(self, value: torch.Tensor) -> torch.Tensor:
        """Cumulative distribution function (0 below the support, 1 above)."""
        value = torch.as_tensor(value, dtype=self.loc.dtype).clamp(0.0, 1.0).unsqueeze(-1)
        a, _ = self._bounds()
        zv = (value - self.loc) / self.scale
        ndtr = _ndtr
        flip = a > 0  # Phi(zv) - Phi(a) = Phi(-a) - Phi(-zv), accurate in the upper tail
        num = torch.where(flip, ndtr(-a) - ndtr(-zv), ndtr(zv) - ndtr(a))
        comp = num / torch.exp(self._log_z())
        return (self.weights * comp.clamp(0.0, 1.0)).sum(-1).clamp(0.0, 1.0)

    def sample(
        self, sample_shape: tuple[int, ...] = (), generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Draw values in [0, 1] by inverse-CDF sampling (pass a seeded ``generator``)."""
        shape = self._extended_shape(torch.Size(sample_shape))
        opts = {"dtype": self.loc.dtype, "device": self.loc.device, "generator": generator}
        with torch.no_grad():
            cum = torch.cumsum(self.weights, dim=-1).expand((*shape, self.num_components))
            u_comp = torch.rand(shape, **opts) * cum[..., -1]
            idx = torch.searchsorted(cum.contiguous(), u_comp.unsqueeze(-1), right=True)
            idx = idx.clamp(max=self.num_components - 1)
            full = (*shape, self.num_components)
            loc = self.loc.expand(full).gather(-1, idx).squeeze(-1)
            scale = self.scale.expand(full).gather(-1, idx).squeeze(-1)
            a, b = (0.0 - loc) / scale, (1.0 - loc) / scale
            flip = a > 0  # sample the mirrored component, for accuracy in the upper tail
            lo, hi = torch.where(flip, -b, a), torch.where(flip, -a, b)
            p_lo, p_hi = _ndtr(lo), _ndtr(hi)
            u = torch.rand(shape, **opts)
            z = torch.special.ndtri((p_lo + u * (p_hi - p_lo)).clamp(1e-300, 1.0 - 1e-16))
            z = torch.where(flip, -z, z)
            return (loc + scale * z).clamp(0.0, 1.0)

    def _component_moments(self) -> tuple[torch.Tensor, torch.Tensor]:
        a, b = self._bounds()
        log_z = self._log_z()
        pa = torch.exp(-0.5 * a * a - _LOG_SQRT_2PI - log_z)  # phi(a) / Z
        pb = torch.exp(-0.5 * b * b - _LOG_SQRT_2PI - log_z)
        mean = self.loc + self.scale * (pa - pb)
        var = self.scale**2 * (1.0 + a * pa - b * pb - (pa - pb) ** 2)
        return mean, var

    @property
    def mean(self) -> torch.Tensor:
        """Mixture mean, ``batch_shape``."""
        m, _ = self._component_moments()
        return (self.weights * m).sum(-1)

    @property
    def variance(self) -> torch.Tensor:
        """Mixture variance, ``batch_shape``."""
        m, v = self._component_moments()
        mean = (self.weights * m).sum(-1)
        return (self.weights * (v + m * m)).sum(-1) - mean * mean
