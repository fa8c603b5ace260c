"""The normalised correlation of grasped parts (models.part_similarity) against a brute-force
kernel-pair sum, and its batched and symmetric properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import logsumexp

from gxprob.distributions.surface_density import SurfaceDensity
from gxprob.models.part_similarity import HALF_TURN, log_correlations, similarities


def _part(seed: int, n: int = 50, width: float = 0.04) -> SurfaceDensity:
    # two facing patches, like the faces a parallel jaw closes on (n <= 64: no subset is drawn)
    rng = np.random.default_rng(seed)
    side = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    p = np.column_stack([side * width / 2, rng.uniform(-0.01, 0.01, n), rng.uniform(-0.02, 0.0, n)])
    nrm = np.column_stack([side, np.zeros(n), np.zeros(n)])
    return SurfaceDensity(p, nrm, 0.004, 0.3)


def _brute_log_cc(a: SurfaceDensity, b: SurfaceDensity, R: np.ndarray) -> float:
    """log sum_j u_j a'(R q_j, R m_j): a's density with sqrt(2) bandwidths, exact (dense)."""
    conv = SurfaceDensity(
        a.locations, a.normals, math.hypot(a.loc_h, a.loc_h), math.hypot(a.ori_h, a.ori_h)
    )
    u = b.weights / b.weights.sum()
    values = conv.log_prob_dense(b.locations @ R.T, b.normals @ R.T)
    return float(logsumexp(values + np.log(u)))


def test_correlations_match_the_brute_force_sum() -> None:
    a, b, c = _part(0), _part(1), _part(2, width=0.045)
    got = log_correlations(a, [b, c])
    for k, other in enumerate((b, c)):
        for col, R in enumerate((np.eye(3), HALF_TURN)):
            # tolerance: the truncation at 3 bandwidths of the prepared density (about 1 %)
            assert got[k, col] == pytest.approx(_brute_log_cc(a, other, R), abs=0.03)
    # beyond the truncation radius of every kernel the correlation is zero (log: -inf)
    far = _part(5, width=0.12)
    assert np.all(np.isneginf(log_correlations(a, [far])))


def test_similarity_is_one_for_itself_high_for_alike_and_low_for_unlike() -> None:
    a, alike, unlike = _part(0), _part(3), _part(4, width=0.09)
    s = similarities(a, [a, alike, unlike])
    assert s[0] == pytest.approx(1.0, abs=1e-9)
    assert 0.5 < s[1] <= 1.0 and s[2] < 0.05 and np.all((s >= 0) & (s <= 1))
    # symmetric to Monte Carlo error (no subset here: exact up to the truncation)
    assert similarities(alike, [a])[0] == pytest.approx(s[1], abs=0.02)
    # one batch equals one call per prototype
    one_by_one = [similarities(a, [p])[0] for p in (a, alike, unlike)]
    np.testing.assert_allclose(s, one_by_one, rtol=1e-12)
