"""Ellipse robustness clusters: Beta-Bernoulli posteriors of p(g | m_i, c) updated trial by trial."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from scipy import stats

from gxprob.decomposition.robustness import DIRECTIONS as PLANNER_DIRECTIONS
from gxprob.errors import ShapeError, ValidationError
from gxprob.models.ellipse_robustness import DIRECTIONS, EllipseRobustness


def _trials(n: int, seed: int, n_clusters: int = 3):
    rng = np.random.default_rng(seed)
    truth = rng.uniform(0.1, 0.9, (n_clusters, 6))
    c = rng.integers(0, n_clusters, n)
    d = rng.integers(0, 6, n)
    y = rng.random(n) < truth[c, d]
    return truth, c, d, y


def test_directions_match_the_planner():
    assert DIRECTIONS == PLANNER_DIRECTIONS


def test_hand_computed_posterior_and_eq_12_16():
    rob = EllipseRobustness(2)
    rob.update(0, "+x", True)
    rob.update(0, "+x", True)
    rob.update(0, "+x", False)
    rob.update(1, "-z", False)
    # Beta(1 + 2, 1 + 1) -> mean 3/5; Beta(1, 2) -> 1/3; untouched cells stay at the prior mean 1/2
    assert rob.mean[0, 0] == pytest.approx(0.6)
    assert rob.mean[1, 5] == pytest.approx(1.0 / 3.0)
    assert rob.mean[0, 1] == pytest.approx(0.5)
    # eq. (12)-(16): p(g | c) = (1/6) sum_i p(g | m_i, c)
    np.testing.assert_allclose(
        rob.grasp_probability(), [(0.6 + 5 * 0.5) / 6, (5 * 0.5 + 1 / 3) / 6]
    )
    lo, hi = rob.interval(0.95)
    assert lo[0, 0] == pytest.approx(stats.beta.ppf(0.025, 3, 2))
    assert hi[0, 0] == pytest.approx(stats.beta.ppf(0.975, 3, 2))


def test_one_trial_at_a_time_equals_a_batch_update_in_any_order():
    _, c, d, y = _trials(500, seed=1)
    one = EllipseRobustness(3)
    for ci, di, yi in zip(c, d, y, strict=True):
        one.update(int(ci), int(di), bool(yi))
    batch = EllipseRobustness(3)
    batch.update(c, d, y)
    shuffled = EllipseRobustness(3)
    order = np.random.default_rng(2).permutation(len(c))
    shuffled.update(c[order], np.array(DIRECTIONS)[d[order]], y[order])  # labels, too
    for other in (batch, shuffled):
        np.testing.assert_array_equal(one.successes, other.successes)
        np.testing.assert_array_equal(one.failures, other.failures)
        np.testing.assert_array_equal(one.mean, other.mean)


def test_merge_remove_and_round_trip():
    _, c, d, y = _trials(200, seed=3)
    a, b, whole = EllipseRobustness(3), EllipseRobustness(3), EllipseRobustness(3)
    a.update(c[:120], d[:120], y[:120])
    b.update(c[120:], d[120:], y[120:])
    whole.update(c, d, y)
    merged = a.merge(b)
    np.testing.assert_array_equal(merged.mean, whole.mean)
    assert int(a.n_trials.sum()) == 120  # merge is pure
    whole.remove(c[120:], d[120:], y[120:])
    np.testing.assert_array_equal(whole.successes, a.successes)
    back = EllipseRobustness.from_dict(json.loads(json.dumps(merged.to_dict())))
    np.testing.assert_array_equal(back.alpha, merged.alpha)
    np.testing.assert_array_equal(back.beta, merged.beta)


def test_posterior_mean_lies_in_the_95_interval_of_the_empirical_rate():
    truth, c, d, y = _trials(6000, seed=4, n_clusters=2)
    rob = EllipseRobustness(2)
    rob.update(c, d, y)
    n, k = rob.n_trials, rob.successes
    assert n.min() >= 300
    # Clopper-Pearson 95 % interval of the empirical rate k / n of every cluster and direction
    lo = stats.beta.ppf(0.025, k, n - k + 1)
    hi = stats.beta.ppf(0.975, k + 1, n - k)
    assert np.all((rob.mean >= lo) & (rob.mean <= hi))
    # and the truth is in the posterior's 95 % credible interval for at least 10 of the 12 cells
    # (each misses with probability 0.05: 3 or more misses has probability 0.02)
    plo, phi = rob.interval(0.95)
    assert np.sum((truth >= plo) & (truth <= phi)) >= 10


def test_closed_form_matches_the_pyro_model_by_importance_sampling(importance):
    _, c, d, y = _trials(12, seed=5, n_clusters=1)
    rob = EllipseRobustness(1, alpha0=2.0, beta0=2.0)
    rob.update(c, d, y)
    P = 100_000
    w, trace, _ = importance(
        rob.model,
        torch.as_tensor(c),
        torch.as_tensor(d),
        torch.as_tensor(y, dtype=torch.float64),
        num_samples=P,
        seed=0,
    )
    ess = float(1.0 / (w**2).sum())
    assert ess > 1000
    theta = trace.nodes["theta"]["value"].reshape(P, 1, 6)
    mean = (w[:, None, None] * theta).sum(0).numpy()
    std = np.sqrt(rob.alpha * rob.beta / ((rob.alpha + rob.beta) ** 2 * (rob.alpha + rob.beta + 1)))
    # Tolerance: 5 Monte Carlo standard errors of a weighted mean (posterior std / sqrt(ESS)).
    np.testing.assert_allclose(mean, rob.mean, atol=5 * std.max() / np.sqrt(ess))


def test_bad_input_is_a_typed_error():
    rob = EllipseRobustness(2)
    with pytest.raises(ValidationError, match=r"0 \.\. 1"):
        rob.update(2, "+x", True)
    with pytest.raises(ValidationError, match="unknown directions"):
        rob.update(0, "up", True)
    with pytest.raises(ValidationError, match="True or False"):
        rob.update(0, 0, 1)
    with pytest.raises(ShapeError, match="one entry per trial"):
        rob.update([0, 1], [0], [True, False])
    with pytest.raises(ValidationError, match="never added"):
        rob.remove(0, 0, True)
    with pytest.raises(ValidationError, match="different clusters"):
        rob.merge(EllipseRobustness(3))
    with pytest.raises(ValidationError, match="positive integer"):
        EllipseRobustness(0)
    with pytest.raises(ValidationError, match="not an ellipse-robustness"):
        EllipseRobustness.from_dict({"kind": "other"})
