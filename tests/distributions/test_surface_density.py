"""SurfaceDensity: the truncated kernel sum against a k-d tree reference, truncation error, the
normalisation over R^3 x S^2, sampling against the density, the prepared-state contract,
transformed(), from_cloud() and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import stats
from scipy.spatial import cKDTree
from scipy.special import logsumexp

from gxprob.distributions.kernels import R3xS2PKernel
from gxprob.distributions.surface_density import (
    DEFAULT_CUT,
    DensityNotPreparedError,
    SurfaceDensity,
)
from gxprob.errors import CloudError, GxprobError, PoseError, ShapeError, ValidationError
from gxprob.geometry import se3, sphere
from gxprob.geometry.pointcloud import PointCloud

F64 = torch.float64


def cylinder(n: int, seed: int = 0, radius: float = 0.03, height: float = 0.12):
    """Points on the side of an upright cylinder and their outward normals, (n, 3) each."""
    rng = np.random.default_rng(seed)
    z, th = rng.uniform(0.0, height, n), rng.uniform(0.0, 2 * np.pi, n)
    normals = np.c_[np.cos(th), np.sin(th), np.zeros(n)]
    return np.c_[radius * normals[:, :2], z], normals


def density(n: int = 3000, *, loc_h: float = 0.004, ori_h: float = 0.3, seed: int = 0, **kw):
    p, nrm = cylinder(n, seed)
    w = np.random.default_rng(seed + 1).uniform(0.2, 1.0, n)
    return SurfaceDensity(p, nrm, loc_h, ori_h, w, dtype=F64, **kw)


def reference_truncated(d: SurfaceDensity, x: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The truncated sum of Hjelm et al.'s kernels over cKDTree ball neighbours, in plain numpy."""
    h, k, w = d.loc_h, d.concentration, d.weights
    log_c = math.log(k / (4 * math.pi * math.sinh(k)))  # moderate kappa only
    out = np.full(x.shape[0], -np.inf)
    for i, nb in enumerate(cKDTree(d.locations).query_ball_point(x, d.radius)):
        if not nb:
            continue
        nb = np.asarray(nb)
        d2 = ((d.locations[nb] - x[i]) ** 2).sum(1)
        t = d.normals[nb] @ n[i]
        log_pos = -1.5 * math.log(2 * math.pi * h * h) - d2 / (2 * h * h)
        log_ori = log_c + np.log(0.5 * np.exp(k * t) + 0.5 * np.exp(-k * t))
        out[i] = logsumexp(np.log(w[nb]) + log_pos + log_ori)
    return out


def queries(d: SurfaceDensity, m: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    return d.sample(m, seed=seed)


# -- evaluation --------------------------------------------------------------------------------
def test_truncated_log_prob_is_the_kernel_sum_over_the_ball() -> None:
    d = density().prepare()
    x, n = queries(d, 1500, seed=1)
    far = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.06]])  # outside every kernel's reach
    x, n = np.r_[x, far], np.r_[n, [[0, 0, 1.0], [1.0, 0, 0]]]
    got, ref = d.log_prob(x, n), reference_truncated(d, x, n)
    assert np.array_equal(np.isinf(got), np.isinf(ref)) and np.isinf(got[-2:]).all()
    fin = np.isfinite(ref)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=0, atol=1e-10)


def near_surface(d: SurfaceDensity, m: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Fresh points of the cylinder moved up to +-loc_h along the normal, normals tilted by ~ori_h."""
    p, n = cylinder(m, seed=seed)
    rng = np.random.default_rng(seed)
    x = p + rng.uniform(-d.loc_h, d.loc_h, (m, 1)) * n
    q = sphere.sample_vmf(torch.from_numpy(n), d.concentration, seed=seed).numpy()
    return x, q


@pytest.mark.parametrize(("cut", "tol"), [(3.0, 0.03), (5.0, 1e-5)])
def test_truncation_error_against_the_untruncated_sum(cut: float, tol: float) -> None:
    # A query at distance delta <= loc_h from a densely sampled surface, with the surface's normal,
    # loses about exp(-(cut^2 - (delta / loc_h)^2) / 2) of its value to the cut: <= 1.8% at cut 3,
    # <= 6e-6 at cut 5 (tolerances 0.03 and 1e-5 in log density, with sampling noise).
    d = density(cut=cut).prepare()
    x, tilted = near_surface(d, 2000, seed=2)
    true = cylinder(2000, seed=2)[1]
    err = d.log_prob_dense(x, true) - d.log_prob(x, true)
    assert np.all(err >= -1e-12)  # truncation only removes mass
    assert float(err.max()) < tol
    # A tilted normal prefers kernels further round the curved surface, which the cut may drop:
    # measured 99th percentile 0.042 and max 0.106 at cut 3 (loc_h 4 mm, ori_h 0.3, 3 cm radius).
    err = d.log_prob_dense(x, tilted) - d.log_prob(x, tilted)
    assert np.percentile(err, 99) < (0.05 if cut == 3.0 else 1e-4)
    assert float(err.max()) < (0.15 if cut == 3.0 else 1e-3)


def test_dense_sum_is_the_weighted_mixture_of_kernels() -> None:
    d = density(400)
    x, n = queries(d, 300, seed=3)
    mix = d.as_distribution().log_prob(R3xS2PKernel.join(torch.from_numpy(x), torch.from_numpy(n)))
    np.testing.assert_allclose(d.log_prob_dense(x, n), mix.numpy(), atol=1e-10)
    per_kernel = d.kernels().log_prob(
        R3xS2PKernel.join(torch.from_numpy(x), torch.from_numpy(n))[:, None]
    )
    manual = logsumexp(per_kernel.numpy() + np.log(d.weights), axis=1)
    np.testing.assert_allclose(d.log_prob_dense(x, n), manual, atol=1e-10)


def test_density_integrates_to_one_over_r3_x_s2() -> None:
    # Importance sampling from a wider density on the same kernels (1.5 x loc_h, half the vMF
    # concentration), whose weights q / q_wide are bounded; 200k draws. Tolerance 1%, standard error
    # asserted below 0.3%. With cut 5 the truncation drops P(chi2_3 > 25) = 1.5e-5 of the mass.
    rng = np.random.default_rng(4)
    p = rng.uniform(0.0, 0.02, (40, 3))
    nrm = sphere.sample_uniform_sphere(40, seed=5).numpy()
    w = rng.uniform(0.5, 1.0, 40)
    d = SurfaceDensity(p, nrm, 0.005, 0.5, w, cut=5.0, dtype=F64).prepare()
    wide = SurfaceDensity(p, nrm, 1.5 * 0.005, 0.5 * math.sqrt(2.0), w, dtype=F64)
    x, v = wide.sample(200_000, seed=6)
    ratio = np.exp(d.log_prob(x, v) - wide.log_prob_dense(x, v))
    est, se = float(ratio.mean()), float(ratio.std() / math.sqrt(ratio.size))
    assert se < 0.003
    assert est == pytest.approx(1.0, abs=0.01)
    assert float(
        np.exp(d.log_prob_dense(x, v) - wide.log_prob_dense(x, v)).mean()
    ) == pytest.approx(1.0, abs=0.01)


def test_samples_agree_with_the_density() -> None:
    # Chi-square of the sample counts in 20 slabs along z against the exact slab masses
    # sum_j w_j (Phi((b - z_j)/h) - Phi((a - z_j)/h)); KS of each draw's offset from its kernel
    # (N(0, h^2 I) per axis) and of |cos| to its kernel normal (axial vMF). Fixed seed, p > 1e-3.
    d = density(500)
    x, n, idx = d.sample(40_000, seed=6, return_index=True)
    z, h = d.locations[:, 2], d.loc_h
    edges = np.r_[-np.inf, np.linspace(z.min() - 2 * h, z.max() + 2 * h, 19), np.inf]
    mass = (
        d.weights[:, None] * np.diff(stats.norm.cdf((edges[None, :] - z[:, None]) / h), axis=1)
    ).sum(0)
    counts = np.histogram(x[:, 2], bins=edges)[0]
    assert stats.chisquare(counts, mass * counts.sum()).pvalue > 1e-3
    off = (x - d.locations[idx]) / h
    for axis in range(3):
        assert stats.kstest(off[:, axis], "norm").pvalue > 1e-3
    a = np.abs(np.einsum("ij,ij->i", n, d.normals[idx]))
    k = d.concentration
    assert (
        stats.kstest(
            a, lambda v: 2 * sphere.axial_vmf_cos_cdf(torch.as_tensor(v), k).numpy() - 1
        ).pvalue
        > 1e-3
    )
    share = np.bincount(idx, minlength=len(d)) / idx.size  # kernels picked by weight
    assert np.abs(share - d.weights).max() < 5 * math.sqrt(d.weights.max() / idx.size)


def test_float32_evaluation_is_close_to_float64() -> None:
    d64 = density().prepare()
    d32 = SurfaceDensity(d64.locations, d64.normals, d64.loc_h, d64.ori_h, d64.weights).prepare()
    assert d32.dtype == torch.float32
    x, n = queries(d64, 2000, seed=7)
    a, b = d64.log_prob(x, n), d32.log_prob(x, n)
    fin = np.isfinite(a)
    assert np.array_equal(fin, np.isfinite(b))
    assert np.abs(a[fin] - b[fin]).max() < 1e-4


def test_very_concentrated_kernels_use_the_shifted_sum() -> None:
    # kappa = 4e4: a normal at 90 degrees has log density ~ -4e4, far below exp()'s range; the
    # row-max shifted sum keeps it finite and exact (cut 8: truncation below 1e-13).
    d = density(800, ori_h=0.005, cut=8.0).prepare()
    assert d._index.shift
    x, _ = near_surface(d, 200, seed=8)
    n = np.tile([0.0, 0.0, 1.0], (200, 1))  # orthogonal to every kernel normal
    got = d.log_prob(x, n)
    assert np.isfinite(got).all() and np.all(got < -1e4)
    np.testing.assert_allclose(got, d.log_prob_dense(x, n), rtol=1e-12)
    assert not density(100).prepare()._index.shift  # moderate kappa: no shift needed


def test_far_apart_clusters_coarsen_the_grid_and_stay_exact() -> None:
    a, na = cylinder(300, seed=9)
    p = np.r_[a, a + np.array([200.0, 0.0, 0.0])]  # 200 m apart with 3 mm kernels: too many cells
    d = SurfaceDensity(p, np.r_[na, na], 0.001, 0.3, dtype=F64).prepare()
    x, n = queries(d, 600, seed=10)
    np.testing.assert_allclose(d.log_prob(x, n), reference_truncated(d, x, n), atol=1e-10)


@pytest.mark.parametrize("cells_per_radius", [0.7, 1.0, 3.0])
def test_grid_resolution_changes_speed_not_values(cells_per_radius: float) -> None:
    ref = density(1500).prepare()
    d = density(1500).prepare(cells_per_radius=cells_per_radius)
    x, n = queries(ref, 800, seed=22)
    np.testing.assert_allclose(d.log_prob(x, n), ref.log_prob(x, n), atol=1e-12)
    with pytest.raises(ValidationError, match="cells_per_radius"):
        density(10).prepare(cells_per_radius=0.0)


def test_query_shapes() -> None:
    d = density(200).prepare()
    x, n = queries(d, 12, seed=11)
    assert d.log_prob(x.reshape(3, 4, 3), n.reshape(3, 4, 3)).shape == (3, 4)
    assert d.log_prob(np.zeros((0, 3)), np.zeros((0, 3))).shape == (0,)
    assert np.allclose(d.log_prob(torch.from_numpy(x), torch.from_numpy(n)), d.log_prob(x, n))
    huge = np.array([[1e30, -1e30, 0.0], [np.inf, 0.0, 0.0]])  # no overflow warnings, just -inf
    assert np.isneginf(d.log_prob(huge, n[:2], validate=False)).all()


def test_zero_weight_kernels_do_not_count() -> None:
    p, n = cylinder(300, seed=12)
    w = np.ones(300)
    w[:100] = 0.0
    full = SurfaceDensity(p, n, 0.004, 0.3, w, dtype=F64).prepare()
    part = SurfaceDensity(p[100:], n[100:], 0.004, 0.3, dtype=F64).prepare()
    x, q = queries(part, 500, seed=13)
    np.testing.assert_allclose(full.log_prob(x, q), part.log_prob(x, q), atol=1e-12)


# -- the prepared state --------------------------------------------------------------------------
def test_prepared_state_contract() -> None:
    d = density(300)
    x, n = queries(d, 50, seed=14)
    assert not d.is_prepared and d.version == 0
    with pytest.raises(DensityNotPreparedError, match="never prepared") as info:
        d.log_prob(x, n)
    assert isinstance(info.value, GxprobError) and isinstance(info.value, RuntimeError)
    assert d.prepare() is d and d.is_prepared
    index = d._index
    assert d.prepare()._index is index  # idempotent while unchanged
    before = d.log_prob(x, n)

    d.set_weights(np.linspace(1.0, 2.0, len(d)))
    assert d.version == 1 and not d.is_prepared
    with pytest.raises(DensityNotPreparedError, match="changed since prepare"):
        d.log_prob(x, n)
    assert not np.allclose(d.prepare().log_prob(x, n), before)

    extra_p, extra_n = cylinder(20, seed=15)
    d.append(extra_p + np.array([0.0, 0.0, 0.5]), extra_n)  # far above the others
    assert d.version == 2 and len(d) == 320 and not d.is_prepared
    with pytest.raises(DensityNotPreparedError):
        d.log_prob(x, n)
    top = np.array([[0.03, 0.0, 0.56]]), np.array([[1.0, 0.0, 0.0]])
    assert np.isfinite(d.prepare().log_prob(*top)).all()
    np.testing.assert_allclose(d.log_prob(x, n), reference_truncated(d, x, n), atol=1e-10)
    d.log_prob_dense(x, n)  # the brute-force reference needs no prepared state
    d.sample(5, seed=0)


def test_views_are_read_only() -> None:
    d = density(50)
    for arr in (d.locations, d.normals):
        with pytest.raises(ValueError, match="read-only"):
            arr[0, 0] = 1.0
    assert d.weights.sum() == pytest.approx(1.0)


# -- transformed ---------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_transformed_equals_the_original_at_inverse_queries(dtype: torch.dtype) -> None:
    base = density(1000)
    d = SurfaceDensity(
        base.locations, base.normals, 0.004, 0.3, base.weights, dtype=dtype
    ).prepare()
    T = se3.matrix_from_rotation_translation(
        se3.rotation_about_axis([0.2, -1.0, 0.4], 2.1), [0.5, -0.3, 1.2]
    )
    moved = d.transformed(T)
    assert moved.is_prepared and len(moved) == len(d)
    x, n = queries(d, 1000, seed=16)
    got = moved.log_prob(se3.apply(T, x), se3.rotate(T, n))
    ref = d.log_prob(x, n)
    fin = np.isfinite(ref)
    assert fin.sum() > 900
    assert np.array_equal(np.isfinite(got), fin)
    np.testing.assert_allclose(got[fin], ref[fin], atol=1e-9 if dtype == torch.float64 else 2e-4)
    assert not density(10).transformed(T).is_prepared  # unprepared stays unprepared
    with pytest.raises(PoseError):
        d.transformed(np.eye(4) * 2.0)
    with pytest.raises(ShapeError, match="one"):
        d.transformed(np.stack([np.eye(4)] * 2))


# -- from_cloud ----------------------------------------------------------------------------------
def test_from_cloud_uses_points_and_normals() -> None:
    p, n = cylinder(500, seed=17)
    cloud = PointCloud(p, normals=n)
    d = SurfaceDensity.from_cloud(cloud, 0.004, 0.3, weights=np.ones(500) * 3.0).prepare()
    assert len(d) == 500 and d.cut == DEFAULT_CUT
    np.testing.assert_array_equal(d.locations, p)
    assert np.isfinite(d.log_prob(p[:10], n[:10])).all()


def test_from_cloud_with_estimated_normals() -> None:
    p, n = cylinder(2000, seed=18)
    cloud = PointCloud(p, viewpoint=[1.0, 0.0, 0.06]).estimate_normals()
    d = SurfaceDensity.from_cloud(cloud, 0.004, 0.3).prepare()
    # estimated normals are axial-equivalent to the true ones: the density is high at (p, n)
    assert np.median(np.abs(np.einsum("ij,ij->i", d.normals, n))) > 0.99
    assert np.isfinite(d.log_prob(p[:100], n[:100])).all()


def test_from_cloud_without_normals_says_to_estimate_them() -> None:
    p, _ = cylinder(100, seed=19)
    with pytest.raises(CloudError, match="estimate normals"):
        SurfaceDensity.from_cloud(PointCloud(p), 0.004, 0.3)
    with pytest.raises(ValidationError, match="PointCloud"):
        SurfaceDensity.from_cloud(p, 0.004, 0.3)  # type: ignore[arg-type]


# -- bad input -----------------------------------------------------------------------------------
def test_bad_construction_raises_typed_errors() -> None:
    p, n = cylinder(10, seed=20)
    with pytest.raises(ShapeError, match=r"actual shape = \(10, 2\)"):
        SurfaceDensity(p[:, :2], n, 0.004, 0.3)
    with pytest.raises(ShapeError, match="must match"):
        SurfaceDensity(p, n[:5], 0.004, 0.3)
    with pytest.raises(ValidationError, match="NaN"):
        SurfaceDensity(np.r_[p[:9], [[np.nan, 0, 0]]], n, 0.004, 0.3)
    with pytest.raises(ValidationError, match="unit vectors"):
        SurfaceDensity(p, 2.0 * n, 0.004, 0.3)
    with pytest.raises(CloudError, match="at least one kernel"):
        SurfaceDensity(np.zeros((0, 3)), np.zeros((0, 3)), 0.004, 0.3)
    for bad in (0.0, -1.0, float("nan"), "wide"):
        with pytest.raises(ValidationError, match="loc_h"):
            SurfaceDensity(p, n, bad, 0.3)  # type: ignore[arg-type]
        with pytest.raises(ValidationError, match="ori_h"):
            SurfaceDensity(p, n, 0.004, bad)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="cut"):
        SurfaceDensity(p, n, 0.004, 0.3, cut=0.0)
    with pytest.raises(ShapeError, match=r"\(10,\)"):
        SurfaceDensity(p, n, 0.004, 0.3, np.ones(9))
    with pytest.raises(ValidationError, match="non-negative"):
        SurfaceDensity(p, n, 0.004, 0.3, -np.ones(10))
    with pytest.raises(ValidationError, match="sum to zero"):
        SurfaceDensity(p, n, 0.004, 0.3, np.zeros(10))
    with pytest.raises(ValidationError, match="dtype"):
        SurfaceDensity(p, n, 0.004, 0.3, dtype=torch.int64)
    d = SurfaceDensity(p, n, 0.004, 0.3)
    with pytest.raises(ValidationError, match="sum to zero"):
        d.set_weights(np.zeros(10))
    assert d.version == 0  # a rejected mutation changes nothing
    with pytest.raises(ShapeError, match="must match"):
        d.append(p, n[:3])


def test_bad_queries_raise_typed_errors() -> None:
    d = density(100).prepare()
    x, n = queries(d, 5, seed=21)
    with pytest.raises(ShapeError, match=r"\(5, 2\)"):
        d.log_prob(x[:, :2], n[:, :2])
    with pytest.raises(ShapeError, match=r"\(5, 3\), \(4, 3\)"):
        d.log_prob(x, n[:4])
    with pytest.raises(ValidationError, match="NaN"):
        d.log_prob(np.r_[x[:4], [[np.nan, 0, 0]]], n)
    with pytest.raises(ValidationError, match="unit vectors"):
        d.log_prob(x, 1.5 * n)
    with pytest.raises(ValidationError, match="unit vectors"):
        d.log_prob_dense(x, 1.5 * n)
    with pytest.raises(ValidationError, match="numeric"):
        d.log_prob("here", n)  # type: ignore[arg-type]
    for bad in (-1, 2.5, True):
        with pytest.raises(ValidationError, match="non-negative integer"):
            d.sample(bad)  # type: ignore[arg-type]


def test_sampling_is_seeded_and_shaped() -> None:
    d = density(100)
    a, b = d.sample(64, seed=3), d.sample(64, seed=3)
    assert a[0].shape == (64, 3) and a[1].shape == (64, 3)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], d.sample(64, seed=4)[0])
    assert np.allclose(np.linalg.norm(a[1], axis=1), 1.0)
    assert d.sample(0, seed=0)[0].shape == (0, 3)
