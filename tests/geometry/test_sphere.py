"""S^2 maths: vMF normalisers and densities against closed forms and scipy, Wood sampling by KS tests."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from scipy import integrate, stats

from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry import sphere

MU = torch.tensor([0.3, -0.5, 0.8], dtype=torch.float64) / math.sqrt(0.98)


def _closed_log_c(k: float) -> float:
    return math.log(k / (4.0 * math.pi * math.sinh(k)))


@pytest.mark.parametrize("kappa", [1e-3, 0.1, 1.0, 7.5, 50.0, 300.0])
def test_normalizer_matches_closed_form(kappa: float) -> None:
    got = float(sphere.log_vmf_normalizer(kappa))
    assert got == pytest.approx(_closed_log_c(kappa), abs=1e-12)


def test_normalizer_limits_are_stable() -> None:
    # kappa -> 0: the uniform density 1 / (4 pi); large kappa: log k - k - log(2 pi) exactly
    assert float(sphere.log_vmf_normalizer(0.0)) == pytest.approx(-math.log(4 * math.pi), abs=1e-15)
    assert float(sphere.log_vmf_normalizer(1e-9)) == pytest.approx(-math.log(4 * math.pi), abs=1e-8)
    for k in (1e4, 1e8):
        got = float(sphere.log_vmf_normalizer(k))
        assert math.isfinite(got)
        assert got == pytest.approx(math.log(k) - k - math.log(2 * math.pi), rel=1e-14)


@pytest.mark.parametrize("kappa", [0.5, 10.0, 300.0])
def test_log_vmf_prob_matches_scipy(kappa: float) -> None:
    x = sphere.sample_uniform_sphere(200, seed=0)
    ref = stats.vonmises_fisher(MU.numpy(), kappa).logpdf(x.numpy())
    np.testing.assert_allclose(sphere.log_vmf_prob(x, MU, kappa).numpy(), ref, atol=1e-9)


@pytest.mark.parametrize("kappa", [0.0, 0.5, 10.0, 300.0])
def test_axial_density_is_the_antipodal_mixture(kappa: float) -> None:
    x = sphere.sample_uniform_sphere(200, seed=1)
    a = sphere.log_vmf_prob(x, MU, kappa)
    b = sphere.log_vmf_prob(x, -MU, kappa)
    ref = torch.logaddexp(a, b) - math.log(2.0)
    np.testing.assert_allclose(
        sphere.log_axial_vmf_prob(x, MU, kappa).numpy(), ref.numpy(), atol=1e-12
    )


def test_axial_density_is_even_and_finite_for_huge_kappa() -> None:
    x = sphere.sample_uniform_sphere(500, seed=2)
    for kappa in (3.0, 1e3, 1e7):
        lp = sphere.log_axial_vmf_prob(x, MU, kappa)
        assert torch.equal(lp, sphere.log_axial_vmf_prob(-x, MU, kappa))  # bit-identical
        assert torch.isfinite(lp).all()
    # near the mode, the antipodal half is negligible: log(0.5) + plain vMF
    mode = sphere.log_axial_vmf_prob(MU, MU, 1e7)
    assert float(mode) == pytest.approx(
        float(sphere.log_vmf_prob(MU, MU, 1e7)) - math.log(2), abs=1e-9
    )


@pytest.mark.parametrize("kappa", [0.0, 2.0, 40.0, 2000.0])
def test_densities_integrate_to_one_by_quadrature(kappa: float) -> None:
    # The area element of S^2 about mu is 2 pi dt (t = cosine to mu); exact 1-D quadrature.
    def dens(t: float, axial: bool) -> float:
        x = t * MU + math.sqrt(max(0.0, 1.0 - t * t)) * sphere.tangent_basis(MU)[0]
        fn = sphere.log_axial_vmf_prob if axial else sphere.log_vmf_prob
        return 2.0 * math.pi * math.exp(float(fn(x, MU, kappa)))

    for axial in (False, True):
        # split off the peaks (width ~ 1 / kappa in t) so that quad resolves them
        pts = [-1.0, 1.0] if kappa < 20 else [-1.0, -1.0 + 20 / kappa, 1.0 - 20 / kappa, 1.0]
        total = sum(
            integrate.quad(dens, a, b, args=(axial,), epsabs=1e-12, limit=200)[0]
            for a, b in itertools.pairwise(pts)
        )
        assert total == pytest.approx(1.0, abs=1e-8)


def test_cdfs_at_the_ends_and_uniform_limit() -> None:
    t = torch.linspace(-1.0, 1.0, 11, dtype=torch.float64)
    for k in (0.3, 25.0, 1e5):
        f = sphere.vmf_cos_cdf(t, k)
        g = sphere.axial_vmf_cos_cdf(t, k)
        assert float(f[0]) == pytest.approx(0.0, abs=1e-15) and float(f[-1]) == pytest.approx(1.0)
        assert float(g[0]) == pytest.approx(0.0, abs=1e-15) and float(g[-1]) == pytest.approx(1.0)
        assert torch.all(f.diff() >= 0) and torch.all(g.diff() >= 0)
        assert float(g[5]) == pytest.approx(0.5)
    np.testing.assert_allclose(sphere.vmf_cos_cdf(t, 0.0).numpy(), (t.numpy() + 1) / 2, atol=1e-15)
    np.testing.assert_allclose(
        sphere.axial_vmf_cos_cdf(t, 0.0).numpy(), (t.numpy() + 1) / 2, atol=1e-15
    )


@pytest.mark.parametrize("kappa", [0.0, 0.5, 10.0, 1000.0])
def test_wood_sampler_cosine_and_azimuth_fit(kappa: float) -> None:
    # Fixed seed; a correct sampler gives KS p-values well above 1e-3 (and this seed does).
    x = sphere.sample_vmf(MU, kappa, 20000, seed=3)
    assert x.shape == (20000, 3)
    assert torch.allclose(torch.linalg.vector_norm(x, dim=-1), torch.ones(20000, dtype=x.dtype))
    t = (x @ MU).numpy()
    p = stats.kstest(t, lambda v: sphere.vmf_cos_cdf(torch.as_tensor(v), kappa).numpy()).pvalue
    assert p > 1e-3
    e1, e2 = sphere.tangent_basis(MU)
    phi = np.mod(np.arctan2((x @ e2).numpy(), (x @ e1).numpy()), 2 * np.pi)
    assert stats.kstest(phi, stats.uniform(0, 2 * np.pi).cdf).pvalue > 1e-3


def test_wood_sampler_agrees_with_scipy_sampler() -> None:
    kappa = 15.0
    ours = (sphere.sample_vmf(MU, kappa, 5000, seed=4) @ MU).numpy()
    ref = stats.vonmises_fisher(MU.numpy(), kappa).rvs(5000, random_state=5) @ MU.numpy()
    assert stats.ks_2samp(ours, ref).pvalue > 1e-3


def test_axial_sampler_fits_its_cdf_and_is_balanced() -> None:
    kappa = 30.0
    x = sphere.sample_axial_vmf(MU, kappa, 20000, seed=6)
    t = (x @ MU).numpy()
    assert stats.binomtest(int((t < 0).sum()), t.size, 0.5).pvalue > 1e-3
    p = stats.kstest(
        t, lambda v: sphere.axial_vmf_cos_cdf(torch.as_tensor(v), kappa).numpy()
    ).pvalue
    assert p > 1e-3


def test_sampler_broadcasts_batches_and_is_reproducible() -> None:
    mu = sphere.sample_uniform_sphere((4, 1), seed=7)
    kappa = torch.tensor([1.0, 10.0, 100.0], dtype=torch.float64)
    x = sphere.sample_vmf(mu, kappa, (2,), seed=8)
    assert x.shape == (2, 4, 3, 3)
    assert torch.equal(x, sphere.sample_vmf(mu, kappa, (2,), seed=8))
    assert not torch.equal(x, sphere.sample_vmf(mu, kappa, (2,), seed=9))
    g = torch.Generator().manual_seed(8)
    assert torch.equal(x, sphere.sample_vmf(mu, kappa, (2,), generator=g))


def test_tangent_basis_is_right_handed_everywhere() -> None:
    n = torch.cat(
        [
            sphere.sample_uniform_sphere(2000, seed=10),
            torch.tensor(
                [[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0], [0, 1e-13, -1.0]], dtype=torch.float64
            ),
        ]
    )
    n = n / torch.linalg.vector_norm(n, dim=-1, keepdim=True)
    u, v = sphere.tangent_basis(n)
    frame = torch.stack([u, v, n], dim=-1)
    eye = torch.eye(3, dtype=torch.float64).expand(n.shape[0], 3, 3)
    assert torch.allclose(frame.transpose(-1, -2) @ frame, eye, atol=1e-12)
    assert torch.allclose(torch.linalg.det(frame), torch.ones(n.shape[0], dtype=torch.float64))


def test_bandwidth_mapping() -> None:
    assert float(sphere.concentration_from_ori_h(0.1)) == pytest.approx(100.0)
    h = torch.tensor([0.01, 0.2, 1.5], dtype=torch.float64)
    assert torch.allclose(sphere.ori_h_from_concentration(sphere.concentration_from_ori_h(h)), h)


def test_validate_unit_vectors_errors_name_the_problem() -> None:
    with pytest.raises(ShapeError, match=r"actual shape = \(5, 2\)"):
        sphere.validate_unit_vectors(np.ones((5, 2)), "normals")
    with pytest.raises(ValidationError, match="NaN"):
        sphere.validate_unit_vectors(np.array([[np.nan, 0.0, 1.0]]), "normals")
    with pytest.raises(ValidationError, match="unit vectors"):
        sphere.validate_unit_vectors(np.array([[0.0, 0.0, 1.1]]), "normals")
    ok = sphere.validate_unit_vectors(np.array([[0.0, 0.0, 1.0]]), "normals")
    assert ok.dtype == torch.float64


def test_generator_arguments_are_checked() -> None:
    with pytest.raises(ValidationError, match="not both"):
        sphere.make_generator(1, torch.Generator())
    with pytest.raises(ValidationError, match="non-negative integer"):
        sphere.make_generator(-1)
    with pytest.raises(ValidationError, match="non-negative integer"):
        sphere.make_generator(1.5)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="numeric"):
        sphere.as_tensor("abc", "mu")
