"""TruncatedNormalMixture: a Pyro distribution on [0, 1] (Hjelm et al. 2014, eq. 3, truncated)."""

from __future__ import annotations

import numpy as np
import pyro
import pytest
import torch
from pyro import poutine
from pyro.distributions import constraints
from scipy import integrate, stats

from gxprob.distributions import TruncatedNormalMixture
from gxprob.errors import ShapeError

F64 = torch.float64


def t(x):
    return torch.tensor(x, dtype=F64)


def scipy_mixture_pdf(y, w, loc, scale):
    w = np.asarray(w) / np.sum(w)
    return sum(
        wi * stats.truncnorm.pdf(y, -m / s, (1 - m) / s, loc=m, scale=s)
        for wi, m, s in zip(w, loc, scale, strict=True)
    )


# Cases include components outside [0, 1], where a naive Phi(b) - Phi(a) cancels to zero.
CASES = [
    ([0.3, 0.7], [0.2, 0.95], [0.051, 0.051]),
    ([1.0], [0.5], [0.3]),
    ([0.2, 0.3, 0.5], [-0.4, 1.6, 0.0], [0.05, 0.08, 0.02]),
]


@pytest.mark.parametrize(("w", "loc", "scale"), CASES)
def test_log_prob_matches_scipy_and_normalises(w, loc, scale):
    d = TruncatedNormalMixture(t(w), t(loc), t(scale))
    y = np.linspace(0, 1, 401)
    np.testing.assert_allclose(
        d.log_prob(t(y)).exp().numpy(), scipy_mixture_pdf(y, w, loc, scale), rtol=1e-8
    )
    pdf = lambda v: float(d.log_prob(t(v)).exp())  # noqa: E731
    total, _ = integrate.quad(pdf, 0, 1, points=[min(max(m, 0), 1) for m in loc], limit=200)
    assert total == pytest.approx(1.0, abs=1e-6)
    mean, _ = integrate.quad(lambda v: v * pdf(v), 0, 1, points=[0.0, 0.95, 1.0], limit=200)
    second, _ = integrate.quad(lambda v: v * v * pdf(v), 0, 1, points=[0.0, 0.95, 1.0], limit=200)
    assert float(d.mean) == pytest.approx(mean, abs=1e-7)
    assert float(d.variance) == pytest.approx(second - mean**2, abs=1e-7)
    cdf_half, _ = integrate.quad(pdf, 0, 0.5, limit=200)
    assert float(d.cdf(t(0.5))) == pytest.approx(cdf_half, abs=1e-7)


@pytest.mark.parametrize(("w", "loc", "scale"), CASES)
def test_samples_follow_the_cdf(w, loc, scale):
    d = TruncatedNormalMixture(t(w), t(loc), t(scale))
    g = torch.Generator().manual_seed(0)
    y = d.sample((20_000,), generator=g)
    assert y.shape == (20_000,) and y.dtype == F64
    assert float(y.min()) >= 0.0 and float(y.max()) <= 1.0
    p = stats.kstest(y.numpy(), lambda v: d.cdf(t(v)).numpy()).pvalue
    assert p > 0.01  # fixed seed; a wrong component choice or tail gives p < 1e-10 at this n


def test_declares_domain_and_validates():
    assert TruncatedNormalMixture.support is constraints.unit_interval
    assert set(TruncatedNormalMixture.arg_constraints) == {"weights", "loc", "scale"}
    d = TruncatedNormalMixture(t([0.5, 0.5]), t([0.2, 0.8]), 0.05, validate_args=True)
    with pytest.raises(ValueError, match="support"):
        d.log_prob(t([1.2]))
    with pytest.raises(ValueError):
        TruncatedNormalMixture(t([0.5, 0.6]), t([0.2, 0.8]), 0.05, validate_args=True)
    with pytest.raises(ValueError):
        TruncatedNormalMixture(t([0.5, 0.5]), t([0.2, 0.8]), -0.05, validate_args=True)
    with pytest.raises(ShapeError, match="actual shape"):
        TruncatedNormalMixture(t([]), t([]), 0.05)
    lax = TruncatedNormalMixture(t([0.5, 0.5]), t([0.2, 0.8]), 0.05, validate_args=False)
    assert torch.all(torch.isneginf(lax.log_prob(t([-0.1, 1.1]))))


def test_batch_shapes_expand_and_pyro_plates():
    loc = t([[0.2, 0.8], [0.5, 0.6], [0.1, 0.9]])  # batch (3,), K = 2
    d = TruncatedNormalMixture(t([0.25, 0.75]), loc, 0.05)
    assert d.batch_shape == (3,) and d.event_shape == ()
    assert d.sample((4,)).shape == (4, 3)
    assert d.log_prob(t([0.3])).shape == (3,)
    e = d.expand((2, 3))
    assert e.batch_shape == (2, 3) and e.sample().shape == (2, 3)
    np.testing.assert_allclose(e.log_prob(t(0.3)).numpy()[1], d.log_prob(t(0.3)).numpy())

    def model():
        with pyro.plate("grasps", 5):
            return pyro.sample("y", TruncatedNormalMixture(t([0.5, 0.5]), t([0.2, 0.8]), 0.05))

    trace = poutine.trace(model).get_trace()
    assert trace.nodes["y"]["value"].shape == (5,)
    assert torch.isfinite(trace.log_prob_sum())
