"""SurfaceDensity.log_prob evaluates its queries in blocks of similar candidate counts: a batch
mixing queries on the surface (many candidates), at its rim (few) and far away (none), in many
blocks, against the k-d tree reference and against its queries evaluated one block each."""

from __future__ import annotations

import numpy as np

from gxprob.distributions import cell_list
from tests.distributions.test_surface_density import density, reference_truncated


def test_blocks_of_mixed_candidate_counts_give_the_reference_sums(monkeypatch) -> None:
    d = density(3000).prepare()
    rng = np.random.default_rng(11)
    x, n = d.sample(3000, seed=12)
    rim = x[:600].copy()
    rim[:, 2] = rng.choice([-1.0, 1.0], 600) * 0.01 + np.where(rim[:, 2] > 0.06, 0.12, 0.0)
    far = rng.uniform(0.5, 1.0, (300, 3))  # beyond every kernel's reach
    q = np.concatenate([x, rim, far])
    nq = np.concatenate([n, n[:600], n[:300]])
    order = rng.permutation(q.shape[0])  # counts in no particular order
    q, nq = q[order], nq[order]
    monkeypatch.setattr(cell_list, "_PAIRS_PER_BLOCK", 1 << 12)  # dozens of blocks
    got = d.log_prob(q, nq)
    ref = reference_truncated(d, q, nq)
    assert np.array_equal(np.isinf(got), np.isinf(ref)) and np.isinf(got).sum() >= 300
    fin = np.isfinite(ref)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=0, atol=1e-10)
    # and each query alone gives the same value (float64: the blocks change rounding only)
    one = np.concatenate([d.log_prob(q[i : i + 1], nq[i : i + 1]) for i in range(0, 3900, 97)])
    np.testing.assert_allclose(one, got[0:3900:97], rtol=0, atol=1e-12)
