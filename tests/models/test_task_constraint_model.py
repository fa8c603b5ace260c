"""Task constraints, eq. (3)-(5) of Hjelm et al. 2014: a truncated normal mixture on the main axis."""

from __future__ import annotations

import json
import math

import numpy as np
import pyro
import pytest
import torch
from pyro import poutine
from scipy import integrate, stats

from gxprob.errors import ValidationError
from gxprob.models.task_constraint import (
    COMPONENT_SIGMA,
    TaskConstraint,
    TaskConstraintModel,
)

# Fig. 3 and Fig. 5 of Hjelm et al. 2014: l_o / l_g and the demonstrated fractions per task.
RATIOS = {"mashed potato": 2.76, "spray": 2.75, "salt cylinder": 2.02, "salt cuboid": 1.93}
FIG5 = {
    "store": {"mashed potato": 0.21, "spray": 0.20, "salt cylinder": 0.29, "salt cuboid": 0.28},
    "pour": {"mashed potato": 0.80, "spray": 0.81, "salt cylinder": 0.66, "salt cuboid": 0.69},
    "shake": {"mashed potato": 0.51, "spray": 0.44, "salt cylinder": 0.46, "salt cuboid": 0.45},
}


def taught(task: str) -> TaskConstraintModel:
    m = TaskConstraintModel(task)
    for obj, f in FIG5[task].items():
        m.update(obj, f, RATIOS[obj])
    return m


def brute_density(y, fractions, ratios, sigma=0.10 / 1.96):
    """eq. (3)-(5) with scipy's truncated normal, weights l_n / l_g normalised."""
    w = np.asarray(ratios) / np.sum(ratios)
    out = np.zeros_like(np.asarray(y, dtype=float))
    for wi, f in zip(w, fractions, strict=True):
        out += wi * stats.truncnorm.pdf(y, (0 - f) / sigma, (1 - f) / sigma, loc=f, scale=sigma)
    return out


def test_sigma_puts_95_percent_within_ten_percent():
    assert pytest.approx(0.10 / 1.96) == COMPONENT_SIGMA
    assert stats.norm.cdf(0.10 / COMPONENT_SIGMA) - stats.norm.cdf(
        -0.10 / COMPONENT_SIGMA
    ) == pytest.approx(0.95, abs=1e-4)


def test_eq_4_5_against_a_hand_computed_mixture():
    m = TaskConstraintModel("t")
    m.update("a", 0.2, 2.0)
    m.update("b", 0.8, 1.0)
    tc = m.get()
    s = COMPONENT_SIGMA

    def ncdf(z):
        return 0.5 * (1 + math.erf(z / math.sqrt(2)))

    def comp(y, mu):  # N(y | mu, s) / (ncdf((1 - mu) / s) - ncdf(-mu / s))
        return (
            math.exp(-0.5 * ((y - mu) / s) ** 2)
            / (s * math.sqrt(2 * math.pi))
            / (ncdf((1 - mu) / s) - ncdf(-mu / s))
        )

    for y in (0.0, 0.2, 0.5, 0.75, 1.0):
        hand = 2 / 3 * comp(y, 0.2) + 1 / 3 * comp(y, 0.8)
        assert math.exp(tc.log_prob(np.array([y]))[0]) == pytest.approx(hand, rel=1e-10)
    assert tc.components == [(2 / 3, 0.2, s), (1 / 3, 0.8, s)]
    np.testing.assert_allclose(tc.weights, [2 / 3, 1 / 3], rtol=1e-15)


@pytest.mark.parametrize("seed", range(4))
def test_normalised_on_unit_interval(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 8))
    means = np.concatenate([rng.uniform(0, 1, k), [0.0, 1.0]])  # components at both ends too
    tc = TaskConstraint(rng.uniform(0.5, 3, k + 2), means)

    def pdf(y):
        return float(np.exp(tc.log_prob(np.array([y]))[0]))

    total, _ = integrate.quad(pdf, 0, 1, points=sorted(means), limit=200, epsabs=1e-12)
    assert total == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.isneginf(tc.log_prob(np.array([-0.01, 1.01]))))


def test_samples_agree_with_log_prob():
    tc = taught("pour").get()
    y = tc.sample(20_000, seed=0)
    assert y.shape == (20_000,) and y.min() >= 0 and y.max() <= 1
    # the CDF by integrating exp(log_prob) on a fine grid (independent of the sampler)
    grid = np.linspace(0, 1, 200_001)
    cdf = integrate.cumulative_trapezoid(np.exp(tc.log_prob(grid)), grid, initial=0.0)
    result = stats.kstest(y, lambda v: np.interp(v, grid, cdf))
    assert result.pvalue > 0.01  # fixed seed; a wrong sampler gives p < 1e-10 at this n
    np.testing.assert_array_equal(tc.sample(100, seed=3), tc.sample(100, seed=3))
    assert tc.mean == pytest.approx(
        float(np.trapezoid(grid * np.exp(tc.log_prob(grid)), grid)), abs=1e-6
    )


@pytest.mark.parametrize("task", ["store", "pour", "shake"])
def test_fig5_modes(task):
    m = taught(task)
    objects = list(FIG5[task])
    grid = np.linspace(0, 1, 100_001)
    dens = brute_density(grid, [FIG5[task][o] for o in objects], [RATIOS[o] for o in objects])
    brute = grid[np.argmax(dens)]
    mode = m.get().mode()
    # The acceptance asks for 0.03; grid + refinement lands within the brute-force grid step.
    assert abs(mode - brute) < 0.03
    assert abs(mode - brute) < 2e-5
    np.testing.assert_allclose(np.exp(m.get().log_prob(grid[::1000])), dens[::1000], rtol=1e-9)


@pytest.mark.parametrize(
    ("mu", "lo", "hi"), [(0.8, 0.1, 0.6), (0.2, 0.3, 0.9), (0.5, 0.2, 0.7), (0.0, 0.0, 0.4)]
)
def test_admissible_mode_of_one_component_is_the_clipped_mode(mu, lo, hi):
    m = TaskConstraintModel()
    m.update(0, mu, 1.5)
    tc = m.get()
    assert tc.mode() == pytest.approx(mu, abs=1e-7)
    assert tc.mode(admissible=(lo, hi)) == pytest.approx(min(max(mu, lo), hi), abs=1e-7)


def test_admissible_mode_of_a_mixture_is_the_restricted_argmax():
    tc = taught("shake").get()
    lo, hi = 0.05, 0.40
    grid = np.linspace(lo, hi, 200_001)
    assert tc.mode((lo, hi)) == pytest.approx(grid[np.argmax(tc.log_prob(grid))], abs=1e-5)
    assert tc.mode((0.3, 0.3)) == 0.3
    assert tc.mode((-1.0, 2.0)) == pytest.approx(tc.mode(), abs=1e-9)  # intersected with [0, 1]


@pytest.mark.parametrize("seed", range(3))
def test_streaming_contract(seed):
    rng = np.random.default_rng(seed)
    demos = {f"d{i}": (float(rng.uniform()), float(rng.uniform(0.5, 3))) for i in range(30)}
    batch = TaskConstraint([r for _, r in demos.values()], [f for f, _ in demos.values()])
    m = TaskConstraintModel()
    for k in rng.permutation(list(demos)):
        m.update(str(k), *demos[str(k)])
    y = np.linspace(0, 1, 501)
    np.testing.assert_allclose(m.get().log_prob(y), batch.log_prob(y), atol=1e-6)
    left, right = TaskConstraintModel(), TaskConstraintModel()
    for i, (k, v) in enumerate(demos.items()):
        (left if i < 12 else right).update(k, *v)
    merged = left.merge(right)
    assert len(left) == 12 and len(merged) == 30
    np.testing.assert_allclose(merged.get().log_prob(y), batch.log_prob(y), atol=1e-12)
    assert merged.get().components == m.get().components  # canonical order: any update order
    ref = m.get().log_prob(y)
    m.update("extra", 0.9, 2.0)
    assert m.remove("extra") == (0.9, 2.0)
    # equal parameters; the vectorised log-sum-exp may differ in the last bit between allocations
    np.testing.assert_allclose(m.get().log_prob(y), ref, rtol=1e-14)
    back = TaskConstraintModel.from_dict(json.loads(json.dumps(m.to_dict())))
    assert back.to_dict() == m.to_dict()
    assert back.get().components == m.get().components
    tc = TaskConstraint.from_dict(json.loads(json.dumps(m.get().to_dict())))
    assert tc.components == m.get().components
    np.testing.assert_allclose(tc.log_prob(y), ref, rtol=1e-14)


def test_update_supersedes_and_merge_conflicts():
    m = taught("pour")
    m.update("spray", 0.64, RATIOS["spray"])
    assert len(m) == 4 and (0.64 in m.get().means)
    other = TaskConstraintModel("pour")
    other.update("spray", 0.81, RATIOS["spray"])
    with pytest.raises(ValidationError, match="differs"):
        m.merge(other)


def test_weights_follow_the_dirichlet_of_the_pyro_model():
    """E[pi] under Dirichlet(alpha), alpha_n = l_n / l_g, is the normalised eq. (5)."""
    m = taught("pour")
    torch.manual_seed(0)
    n = 40_000
    with pyro.plate("particles", n, dim=-2):  # vectorised draws through the model's own sites
        trace = poutine.trace(m.model).get_trace()
    pi = trace.nodes["weights"]["value"].reshape(n, 4).numpy()
    alpha = m.concentration
    mean_w = alpha / alpha.sum()
    np.testing.assert_allclose(m.get().weights, mean_w, rtol=1e-12)
    # Tolerance: 5 standard errors of the Dirichlet marginal means, sd = sqrt(m(1-m)/(A+1)/n).
    se = np.sqrt(mean_w * (1 - mean_w) / (alpha.sum() + 1) / n)
    np.testing.assert_allclose(pi.mean(0), mean_w, atol=5 * se.max())
    # the constraint is the pi-average of the mixture (linear in pi), checked by Monte Carlo
    y = torch.linspace(0, 1, 101, dtype=torch.float64)
    tc = m.get()
    comp = tc.distribution.component_log_prob(y).exp().numpy()  # (101, K)
    mc = (torch.as_tensor(pi) @ torch.as_tensor(comp.T)).mean(0).numpy()  # same canonical order
    # Tolerance 2 %: the relative Monte Carlo error of a 40,000-draw average is below 0.5 %.
    np.testing.assert_allclose(mc, np.exp(tc.log_prob(y.numpy())), rtol=0.02)


def test_location_posterior_matches_pyro_model(importance):
    m = TaskConstraintModel("t", location_noise=0.05)
    m.update("low", 0.02, 2.0)  # near the end, where the truncation moves the mean off the mode
    m.update("mid", 0.5, 1.0)
    P = 1 << 16
    fractions = torch.tensor([0.02, 0.5], dtype=torch.float64)  # canonical order: by fraction
    w, trace, _ = importance(m.model, fractions, num_samples=P, seed=0)
    loc = trace.nodes["loc"]["value"].reshape(P, 2)
    ess = float(1 / (w**2).sum())
    for j, key in enumerate(("low", "mid")):
        mode, mean, std = m.location_posterior(key)
        assert mode == float(fractions[j])
        est = float((w * loc[:, j]).sum())
        est_sd = float((w * (loc[:, j] - est) ** 2).sum().sqrt())
        # Tolerance: 5 standard errors std / sqrt(ESS) (ESS ~ 1,200).
        assert est == pytest.approx(mean, abs=5 * std / math.sqrt(ess))
        assert est_sd == pytest.approx(std, rel=0.05)
    assert m.location_posterior("low")[1] > 0.02 + 0.01  # truncation pushes the mean inwards


def test_bad_input_and_empty_constraint():
    m = TaskConstraintModel("pour")
    for bad in (-0.01, 1.01, math.nan, math.inf, "x"):
        with pytest.raises(ValidationError, match="fraction"):
            m.update("a", bad, 2.0)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValidationError, match="length ratio"):
            m.update("a", 0.5, bad)
    with pytest.raises(ValidationError, match="key"):
        m.update(True, 0.5, 1.0)
    assert len(m) == 0
    tc = m.get()
    assert len(tc) == 0 and tc.components == []
    for call in (
        lambda: tc.log_prob(np.array([0.5])),
        tc.mode,
        lambda: tc.sample(3, seed=0),
        lambda: tc.mean,
    ):
        with pytest.raises(ValidationError, match="teach a demonstration"):
            call()
    with pytest.raises(ValidationError, match="no demonstration"):
        m.remove("a")
    m.update("a", 0.5, 1.0)
    with pytest.raises(ValidationError, match="lo <= hi"):
        m.get().mode((0.6, 0.4))
    with pytest.raises(ValidationError, match=r"does not meet \[0, 1\]"):
        m.get().mode((1.2, 1.5))
    with pytest.raises(ValidationError, match="NaN"):
        m.get().log_prob(np.array([np.nan]))
