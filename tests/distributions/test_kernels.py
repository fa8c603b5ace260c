"""Surface-point kernels: a registry of kernels run through generic tests (as Pyro's distribution tests
do): shapes, support, normalisation by Monte Carlo, samples against log_prob, axial symmetry; then
the paper's formulas against scipy, validation errors and Pyro integration."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pyro
import pyro.distributions as dist
import pytest
import torch
from scipy import stats

from gxprob.distributions.kernels import R3Kernel, R3xS2PKernel, S2PKernel
from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry import sphere

F64 = torch.float64
ORI = torch.tensor([0.3, -0.5, 0.8], dtype=F64) / math.sqrt(0.98)
LOC = torch.tensor([0.1, -0.2, 0.3], dtype=F64)

CASES: dict[str, Callable[[], torch.distributions.Distribution]] = {
    "r3": lambda: R3Kernel(LOC, 0.01),
    "s2p-wide": lambda: S2PKernel(ORI, 0.8),
    "s2p-tight": lambda: S2PKernel(ORI, 0.02),
    "r3xs2p-wide": lambda: R3xS2PKernel(LOC, ORI, 0.02, 0.6),
    "r3xs2p-tight": lambda: R3xS2PKernel(LOC, ORI, 0.002, 0.05),
}
BATCHED: dict[str, Callable[[], torch.distributions.Distribution]] = {
    "r3": lambda: R3Kernel(LOC.expand(4, 3), torch.tensor([0.01, 0.02, 0.03, 0.04], dtype=F64)),
    "s2p": lambda: S2PKernel(sphere.sample_uniform_sphere(4, seed=0), 0.3),
    "r3xs2p": lambda: R3xS2PKernel(
        LOC.expand(2, 1, 3),
        sphere.sample_uniform_sphere(3, seed=1),
        0.01,
        torch.tensor([0.1, 0.2, 0.3]),
    ),
}


def _has_pos(d: object) -> bool:
    return isinstance(d, R3Kernel | R3xS2PKernel)


def _has_ori(d: object) -> bool:
    return isinstance(d, S2PKernel | R3xS2PKernel)


def _parts(d: object) -> tuple[R3Kernel | None, S2PKernel | None]:
    if isinstance(d, R3xS2PKernel):
        return d.position, d.orientation
    return (d if isinstance(d, R3Kernel) else None), (d if isinstance(d, S2PKernel) else None)


# -- generic tests over the registry ---------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(BATCHED) + sorted(CASES))
def test_shapes_and_support(name: str) -> None:
    d = (BATCHED.get(name) or CASES[name])()
    x = d.sample((5,), seed=0)
    assert x.shape == (5, *d.batch_shape, *d.event_shape)
    assert d.log_prob(x).shape == (5, *d.batch_shape)
    assert bool(d.support.check(x).all())
    assert torch.isfinite(d.log_prob(x)).all()


@pytest.mark.parametrize("name", sorted(CASES))
def test_normalisation_by_importance_sampling(name: str) -> None:
    # Proposal: Gaussian with 1.5 x the position bandwidth times an axial vMF with half the
    # concentration (both wider than the kernel, so the weights are bounded). Tolerance: 1%, with
    # the standard error asserted below 0.3% so that the 1% band is over 3 standard errors.
    d = CASES[name]()
    n = 400_000
    g = torch.Generator().manual_seed(11)
    log_w = torch.zeros(n, dtype=F64)
    value = []
    pos, ori = _parts(d)
    if pos is not None:
        tau = 1.5 * float(pos.loc_h)
        x = pos.loc + tau * torch.randn(n, 3, generator=g, dtype=F64)
        log_w -= torch.from_numpy(
            stats.multivariate_normal(pos.loc.numpy(), tau**2).logpdf(x.numpy())
        )
        value.append(x)
    if ori is not None:
        k_q = 0.5 * float(ori.concentration)
        v = sphere.sample_axial_vmf(ori.ori, k_q, n, generator=g)
        log_w -= sphere.log_axial_vmf_prob(v, ori.ori, k_q)
        value.append(v)
    w = torch.exp(d.log_prob(torch.cat(value, dim=-1)) + log_w)
    est, se = float(w.mean()), float(w.std() / math.sqrt(n))
    assert se < 0.003
    assert est == pytest.approx(1.0, abs=0.01)


def test_normalisation_by_uniform_box_times_sphere() -> None:
    # Plain Monte Carlo over the box loc +- 4 loc_h (it holds all but 2e-4 of the Gaussian mass)
    # times the whole sphere, 2M draws. Tolerance 1%; the standard error is asserted below 0.33%.
    d = CASES["r3xs2p-wide"]()
    half = 4.0 * float(d.loc_h)
    g = torch.Generator().manual_seed(12)
    chunks = []
    for _ in range(4):
        x = d.loc + half * (2.0 * torch.rand(500_000, 3, generator=g, dtype=F64) - 1.0)
        v = sphere.sample_uniform_sphere(500_000, generator=g)
        chunks.append(torch.exp(d.log_prob(torch.cat([x, v], dim=-1))))
    f = torch.cat(chunks) * (2 * half) ** 3 * 4 * math.pi
    est, se = float(f.mean()), float(f.std() / math.sqrt(f.numel()))
    assert se < 0.0033
    assert est == pytest.approx(1.0, abs=0.01)


def _radial_cdf_from_log_prob(pos: R3Kernel) -> Callable[[np.ndarray], np.ndarray]:
    """CDF of |x - loc| integrated from the kernel's own log_prob: int 4 pi s^2 p(loc + s e) ds."""
    h = float(pos.loc_h)
    s = np.linspace(0.0, 8.0 * h, 4001)
    pts = pos.loc + torch.from_numpy(s)[:, None] * torch.tensor([0.6, 0.0, 0.8], dtype=F64)
    dens = 4 * np.pi * s**2 * np.exp(pos.log_prob(pts).numpy())
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(s))])
    return lambda r: np.interp(r, s, cdf)


def _cos_cdf_from_log_prob(ori: S2PKernel) -> Callable[[np.ndarray], np.ndarray]:
    """CDF of t = ori.n integrated from the kernel's own log_prob: int 2 pi p(n(t)) dt."""
    k = float(ori.concentration)
    # a grid dense near the peaks at t = +-1 (width ~ 1 / kappa)
    u = np.concatenate([np.geomspace(1e-9, 2.0, 6000), [2.0]])
    t = np.unique(np.concatenate([-1.0 + u, 1.0 - u]))
    t = t[(t >= -1.0) & (t <= 1.0)]
    e1 = sphere.tangent_basis(ori.ori)[0]
    tt = torch.from_numpy(t)
    n = tt[:, None] * ori.ori + torch.sqrt((1 - tt * tt).clamp_min(0))[:, None] * e1
    dens = 2 * np.pi * np.exp(ori.log_prob(n / n.norm(dim=-1, keepdim=True)).numpy())
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(t))])
    assert cdf[-1] == pytest.approx(1.0, abs=1e-3 + 1e-6 * k)
    return lambda v: np.interp(v, t, cdf / cdf[-1])


@pytest.mark.parametrize("name", sorted(CASES))
def test_samples_agree_with_log_prob(name: str) -> None:
    # Goodness of fit of 20k draws (fixed seed) against distributions derived from log_prob:
    # KS on the radius and on the (absolute) cosine to the axis, and a chi-square test of the squared
    # Mahalanobis distance in 10 equiprobable chi2(3) bins. A correct sampler gives p > 1e-3.
    d = CASES[name]()
    x = d.sample((20000,), seed=13)
    pos, ori = _parts(d)
    if pos is not None:
        p = x[..., :3]
        r = (p - pos.loc).norm(dim=-1).numpy()
        assert stats.kstest(r, _radial_cdf_from_log_prob(pos)).pvalue > 1e-3
        m2 = r**2 / float(pos.loc_h) ** 2
        edges = stats.chi2(3).ppf(np.linspace(0, 1, 11))
        counts = np.histogram(m2, bins=edges)[0]
        assert stats.chisquare(counts).pvalue > 1e-3
    if ori is not None:
        t = (x[..., -3:] @ ori.ori).numpy()
        cdf = _cos_cdf_from_log_prob(ori)
        assert stats.kstest(t, cdf).pvalue > 1e-3
        # |t| folds the two antipodal halves together: a sharper test of the concentration
        assert stats.kstest(np.abs(t), lambda a: cdf(a) - cdf(-a)).pvalue > 1e-3


@pytest.mark.parametrize("name", [n for n in sorted(CASES) if n != "r3"])
def test_axial_kernel_is_symmetric_in_n_and_minus_n(name: str) -> None:
    d = CASES[name]()
    v = d.sample((1000,), seed=14)
    flipped = v.clone()
    flipped[..., -3:] = -flipped[..., -3:]
    assert torch.equal(d.log_prob(v), d.log_prob(flipped))


# -- the formulas against scipy ----------------------------------------------------------------
def test_position_kernel_is_the_isotropic_gaussian() -> None:
    d = R3Kernel(LOC, 0.01)
    x = d.sample((100,), seed=15)
    ref = stats.multivariate_normal(LOC.numpy(), 0.01**2).logpdf(x.numpy())
    np.testing.assert_allclose(d.log_prob(x).numpy(), ref, atol=1e-10)


def test_axial_kernel_is_two_antipodal_vmfs_with_kappa_from_ori_h() -> None:
    ori_h = 0.2  # kappa = 1 / ori_h^2 = 25
    d = S2PKernel(ORI, ori_h)
    assert float(d.concentration) == pytest.approx(25.0)
    n = sphere.sample_uniform_sphere(300, seed=16).numpy()
    a = stats.vonmises_fisher(ORI.numpy(), 25.0).pdf(n)
    b = stats.vonmises_fisher(-ORI.numpy(), 25.0).pdf(n)
    np.testing.assert_allclose(
        d.log_prob(torch.from_numpy(n)).numpy(), np.log(0.5 * a + 0.5 * b), atol=1e-10
    )


def test_surface_kernel_is_the_product() -> None:
    d = R3xS2PKernel(LOC, ORI, 0.01, 0.3)
    v = d.sample((50,), seed=17)
    prod = R3Kernel(LOC, 0.01).log_prob(v[:, :3]) + S2PKernel(ORI, 0.3).log_prob(v[:, 3:])
    assert torch.allclose(d.log_prob(v), prod, atol=1e-12)
    p, n = R3xS2PKernel.split(v)
    assert torch.equal(R3xS2PKernel.join(p, n), v)


def test_huge_concentration_stays_finite() -> None:
    d = R3xS2PKernel(LOC, ORI, 0.001, 1e-4)  # kappa = 1e8
    v = R3xS2PKernel.join(LOC, sphere.sample_uniform_sphere(100, seed=18))
    assert torch.isfinite(d.log_prob(v)).all()
    assert torch.isfinite(d.sample((10,), seed=1)).all()


# -- validation ----------------------------------------------------------------------------------
def test_bad_parameters_raise_typed_errors() -> None:
    with pytest.raises(ShapeError, match=r"actual shape = \(4, 2\)"):
        R3Kernel(torch.zeros(4, 2), 0.01)
    with pytest.raises(ShapeError, match=r"actual shape = \(2,\)"):
        S2PKernel(torch.tensor([0.0, 1.0]), 0.1)
    with pytest.raises(ShapeError, match="do not broadcast"):
        R3xS2PKernel(torch.zeros(4, 3), sphere.sample_uniform_sphere(3, seed=0), 0.01, 0.1)
    with pytest.raises(ValidationError, match="NaN"):
        R3Kernel(torch.tensor([np.nan, 0.0, 0.0]), 0.01)
    with pytest.raises(ValidationError, match="unit vectors"):
        S2PKernel(torch.tensor([0.0, 0.0, 2.0]), 0.1)
    for bad in (0.0, -0.1, float("nan"), float("inf")):
        with pytest.raises(ValidationError, match="positive"):
            R3xS2PKernel(LOC, ORI, bad, 0.1)
        with pytest.raises(ValidationError, match="positive"):
            R3xS2PKernel(LOC, ORI, 0.01, bad)
    with pytest.raises(ValidationError, match="numeric"):
        R3Kernel("origin", 0.01)


def test_bad_values_raise_typed_errors_and_validation_can_be_skipped() -> None:
    d = R3xS2PKernel(LOC, ORI, 0.01, 0.1)
    with pytest.raises(ShapeError, match=r"rightmost dim 6, actual shape = \(5, 3\)"):
        d.log_prob(torch.zeros(5, 3))
    with pytest.raises(ValidationError, match="NaN"):
        d.log_prob(torch.full((2, 6), float("nan")))
    with pytest.raises(ValidationError, match="unit vectors"):
        d.log_prob(torch.tensor([[0, 0, 0, 0, 0, 3.0]]))
    with pytest.raises(ShapeError, match="batch_shape"):
        R3Kernel(LOC.expand(4, 3), 0.01).log_prob(torch.zeros(3, 3))
    fast = R3xS2PKernel(LOC, ORI, 0.01, 0.1, validate_args=False)
    assert fast.log_prob(torch.tensor([[0, 0, 0, 0, 0, 3.0]])).shape == (1,)


def test_seeds_generators_and_dtypes() -> None:
    d = R3xS2PKernel(LOC, ORI, 0.01, 0.1)
    assert torch.equal(d.sample((7,), seed=3), d.sample((7,), seed=3))
    assert not torch.equal(d.sample((7,), seed=3), d.sample((7,), seed=4))
    assert torch.equal(
        d.sample((7,), seed=3), d.sample((7,), generator=torch.Generator().manual_seed(3))
    )
    k32 = R3xS2PKernel(LOC.float(), ORI.float(), 0.01, 0.1)  # scalars follow the tensors' dtype
    assert k32.loc.dtype == torch.float32 and k32.sample((2,), seed=0).dtype == torch.float32
    assert R3Kernel([0.0, 0.0, 0.0], 0.01).loc.dtype == F64  # lists and numpy are float64


def test_position_kernel_is_reparameterised() -> None:
    loc = LOC.clone().requires_grad_(True)
    x = R3Kernel(loc, 0.01).rsample((3,), seed=0)
    x.sum().backward()
    assert torch.allclose(loc.grad, torch.full((3,), 3.0, dtype=F64))


def test_pyro_sample_plates_expand_and_mixtures() -> None:
    base = R3xS2PKernel(LOC, ORI, 0.01, 0.2)

    def model() -> torch.Tensor:
        with pyro.plate("points", 6):
            return pyro.sample("x", base)

    pyro.set_rng_seed(0)
    trace = pyro.poutine.trace(model).get_trace()
    value = trace.nodes["x"]["value"]
    assert value.shape == (6, 6)
    assert torch.allclose(trace.log_prob_sum(), base.log_prob(value).sum())
    wide = base.expand((2, 3))
    assert wide.batch_shape == (2, 3) and wide.log_prob(value[:3]).shape == (2, 3)
    kernels = R3xS2PKernel(LOC.expand(4, 3), sphere.sample_uniform_sphere(4, seed=2), 0.01, 0.2)
    mix = dist.MixtureSameFamily(dist.Categorical(torch.ones(4, dtype=F64)), kernels)
    v = mix.sample((5,))
    ref = torch.logsumexp(kernels.log_prob(v[:, None, :]), dim=-1) - math.log(4)
    assert torch.allclose(mix.log_prob(v), ref)
