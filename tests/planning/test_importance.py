"""Self-normalised importance sampling (gxprob.inference.importance) against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.errors import ShapeError, ValidationError
from gxprob.inference.importance import (
    LogWeights,
    effective_sample_size,
    log_normalizer,
    normalized_weights,
    systematic_resample,
)


def test_hand_computed_values() -> None:
    w = np.array([1.0, 2.0, 3.0, 0.0])
    lw = np.array([0.0, math.log(2.0), math.log(3.0), -np.inf])
    assert log_normalizer(lw) == pytest.approx(math.log(6.0 / 4.0))
    np.testing.assert_allclose(normalized_weights(lw), w / 6.0)
    assert effective_sample_size(lw) == pytest.approx(36.0 / 14.0)
    assert LogWeights(lw).ess_fraction == pytest.approx(36.0 / 14.0 / 4.0)


def test_equal_weights_have_full_ess_and_huge_offsets_do_not_overflow() -> None:
    lw = np.full(100, 800.0)
    assert effective_sample_size(lw) == pytest.approx(100.0)
    assert log_normalizer(lw) == pytest.approx(800.0)


def test_is_estimate_of_a_gaussian_normaliser() -> None:
    # target exp(-x^2 / 2) (Z = sqrt(2 pi)), proposal N(0, 2^2); 20k draws: relative sd ~ 0.5%,
    # the 3% tolerance is 6 sd.
    rng = np.random.default_rng(0)
    x = 2.0 * rng.standard_normal(20_000)
    lq = -0.5 * (x / 2.0) ** 2 - math.log(2.0 * math.sqrt(2.0 * math.pi))
    lw = -0.5 * x * x - lq
    assert math.exp(log_normalizer(lw)) == pytest.approx(math.sqrt(2.0 * math.pi), rel=0.03)
    # the ESS fraction of this pair is 1 / E_q[w^2] * Z^2 = sqrt(7) / 4 ~ 0.66 (closed form)
    assert LogWeights(lw).ess_fraction == pytest.approx(math.sqrt(7.0) / 4.0, abs=0.03)


def test_systematic_resampling_counts_are_within_one_of_n_w() -> None:
    w = np.array([0.1, 0.2, 0.3, 0.4])
    idx = systematic_resample(np.log(w), 1000, seed=3)
    counts = np.bincount(idx, minlength=4)
    assert np.all(np.abs(counts - 1000 * w) < 1.0 + 1e-9)
    np.testing.assert_array_equal(idx, systematic_resample(np.log(w), 1000, seed=3))


def test_rejected_draws_and_bad_input() -> None:
    lw = np.array([-np.inf, -np.inf])
    assert log_normalizer(lw) == -np.inf
    assert effective_sample_size(lw) == 0.0
    with pytest.raises(ValidationError, match="all draws rejected"):
        normalized_weights(lw)
    with pytest.raises(ValidationError, match="NaN"):
        LogWeights(np.array([0.0, np.nan]))
    with pytest.raises(ShapeError, match="shape"):
        log_normalizer(np.zeros((2, 2)))
