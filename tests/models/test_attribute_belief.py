"""AttributeBelief: Normal-Normal posterior over latent attributes, updated view by view."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gxprob.errors import ShapeError, ValidationError
from gxprob.models.attribute_belief import AttributeBelief


@pytest.fixture
def attrs(make_attribute):
    return [
        make_attribute("elongation", 2, noise=0.02),
        make_attribute("size", 1, low=0.0, high=5.0, noise=0.1),
    ]


def _views(rng: np.random.Generator, n: int) -> list[dict[str, np.ndarray]]:
    return [
        {"elongation": rng.uniform(0.1, 0.9, 2), "size": rng.uniform(1.0, 3.0, 1)} for _ in range(n)
    ]


def _batch(views, name, m0, s0, noise):
    """The posterior written out from all views at once."""
    z = np.array([v[name] for v in views])
    precision = 1 / s0**2 + len(z) / noise**2
    mean = (m0 / s0**2 + z.sum(0) / noise**2) / precision
    return mean, np.full_like(mean, precision**-0.5)


def test_prior_is_range_midpoint_and_width(attrs):
    post = AttributeBelief(attrs).get()
    np.testing.assert_array_equal(post["elongation"][0], [0.5, 0.5])
    np.testing.assert_array_equal(post["elongation"][1], [1.0, 1.0])
    np.testing.assert_array_equal(post["size"][0], [2.5])
    np.testing.assert_array_equal(post["size"][1], [5.0])


def test_one_view_by_hand(attrs):
    b = AttributeBelief(attrs)
    b.update({"elongation": [0.34, 0.19], "size": [2.75]})
    # precision 1/1 + 1/0.02^2 = 2501; mean = (0.5 + 0.34 * 2500) / 2501
    mean, std = b.get()["elongation"]
    np.testing.assert_allclose(mean, [(0.5 + 850.0) / 2501, (0.5 + 475.0) / 2501], rtol=1e-12)
    np.testing.assert_allclose(std, [2501**-0.5] * 2, rtol=1e-12)
    assert b.n_views == 1
    np.testing.assert_allclose(b.mean["size"], [(2.5 / 25 + 275.0) / (1 / 25 + 100)], rtol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_shuffled_updates_equal_batch(attrs, seed):
    rng = np.random.default_rng(seed)
    views = _views(rng, 25)
    b = AttributeBelief(attrs)
    for i in rng.permutation(len(views)):
        b.update(views[i])
    for name, m0, s0, noise in (("elongation", 0.5, 1.0, 0.02), ("size", 2.5, 5.0, 0.1)):
        mean, std = _batch(views, name, m0, s0, noise)
        np.testing.assert_allclose(b.get()[name][0], mean, atol=1e-6)
        np.testing.assert_allclose(b.get()[name][1], std, atol=1e-6)
    assert b.n_views == 25


def test_merge_of_halves_equals_whole_and_is_pure(attrs):
    views = _views(np.random.default_rng(3), 10)
    whole, left, right = AttributeBelief(attrs), AttributeBelief(attrs), AttributeBelief(attrs)
    for i, v in enumerate(views):
        whole.update(v)
        (left if i < 4 else right).update(v)
    before = left.to_dict()
    merged = left.merge(right)
    assert left.to_dict() == before
    assert merged.n_views == 10
    for name in ("elongation", "size"):
        np.testing.assert_allclose(merged.get()[name][0], whole.get()[name][0], atol=1e-12)
        np.testing.assert_allclose(merged.get()[name][1], whole.get()[name][1], atol=1e-12)


def test_remove_undoes_update(attrs):
    views = _views(np.random.default_rng(4), 6)
    b = AttributeBelief(attrs)
    for v in views[:5]:
        b.update(v)
    ref = b.get()
    b.update(views[5])
    b.remove(views[5])
    for name in ref:
        np.testing.assert_allclose(b.get()[name][0], ref[name][0], atol=1e-12)
    for v in views[:5]:
        b.remove(v)
    assert b.to_dict() == AttributeBelief(attrs).to_dict()  # back to the prior exactly
    with pytest.raises(ValidationError, match="no views"):
        b.remove(views[0])


def test_json_round_trip_is_exact(attrs):
    b = AttributeBelief(attrs)
    for v in _views(np.random.default_rng(5), 7):
        b.update(v)
    c = AttributeBelief.from_dict(json.loads(json.dumps(b.to_dict())), attrs)
    assert c.n_views == 7
    for name in ("elongation", "size"):
        np.testing.assert_array_equal(c.get()[name][0], b.get()[name][0])
        np.testing.assert_array_equal(c.get()[name][1], b.get()[name][1])


def test_from_dict_with_other_attributes_is_an_error(attrs, make_attribute):
    data = AttributeBelief(attrs).to_dict()
    other = [make_attribute("elongation", 2, noise=0.05), attrs[1]]
    with pytest.raises(ValidationError, match="rebuild"):
        AttributeBelief.from_dict(data, other)
    with pytest.raises(ValidationError, match="snapshot"):
        AttributeBelief.from_dict({"kind": "other"}, attrs)
    with pytest.raises(ValidationError, match="different attributes"):
        AttributeBelief(attrs).merge(AttributeBelief(other))


def test_bad_measurements(attrs, make_attribute):
    b = AttributeBelief(attrs)
    with pytest.raises(ValidationError, match="misses attributes"):
        b.update({"elongation": [0.3, 0.2]})
    with pytest.raises(ShapeError, match=r"actual shape = \(3,\)"):
        b.update({"elongation": [0.3, 0.2, 0.1], "size": [1.0]})
    with pytest.raises(ValidationError, match="not finite"):
        b.update({"elongation": [np.nan, 0.2], "size": [1.0]})
    with pytest.raises(ValidationError, match="dict"):
        b.update([0.3, 0.2])  # type: ignore[arg-type]
    assert b.n_views == 0  # nothing changed by the failed calls
    with pytest.raises(ValidationError, match="bounded range"):
        AttributeBelief([make_attribute("x", 1, high=np.inf)])
    with pytest.raises(ValidationError, match="at least one attribute"):
        AttributeBelief([])


def test_closed_form_matches_pyro_model_by_importance_sampling(make_attribute, importance):
    # Broad noise and two views, so that the prior proposal reaches the likelihood (ESS ~ 5000).
    attrs = [make_attribute("elongation", 2, noise=0.3), make_attribute("size", 1, noise=0.3)]
    b = AttributeBelief(attrs)
    rng = np.random.default_rng(6)
    views = [
        {"elongation": rng.normal([0.4, 0.2], 0.3), "size": rng.normal([0.6], 0.3)}
        for _ in range(2)
    ]
    for v in views:
        b.update(v)
    obs = {k: torch.tensor(np.array([v[k] for v in views])) for k in ("elongation", "size")}
    P = 200_000
    w, trace, _ = importance(b.model, obs, num_samples=P, seed=0)
    ess = float(1.0 / (w**2).sum())
    assert ess > 2000
    for name, d in (("elongation", 2), ("size", 1)):
        z = trace.nodes[name]["value"].reshape(P, d)
        mean = (w[:, None] * z).sum(0).numpy()
        std = ((w[:, None] * (z - torch.as_tensor(mean)) ** 2).sum(0)).sqrt().numpy()
        cf_mean, cf_std = b.get()[name]
        # Tolerance: 5 Monte Carlo standard errors of a weighted mean (std / sqrt(ESS)).
        np.testing.assert_allclose(mean, cf_mean, atol=5 * cf_std.max() / np.sqrt(ess))
        np.testing.assert_allclose(std, cf_std, rtol=0.05)


def test_the_specs_cache_gives_the_specs_of_the_attributes_once_per_set(attrs):
    from gxprob.models.base import cached_specs, specs_from_attributes

    specs, forms = cached_specs(attrs)
    assert specs == specs_from_attributes(attrs)
    assert forms == [s.to_dict() for s in specs]
    assert cached_specs(list(attrs)) is cached_specs(tuple(attrs))  # one entry per set
    other = cached_specs(attrs[:1])
    assert other[0] == specs_from_attributes(attrs[:1]) and other is not cached_specs(attrs)
