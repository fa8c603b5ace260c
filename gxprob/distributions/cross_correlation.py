"""The SE(3) cross-correlation of two surface densities: the gripper constraint f2 of Hjelm et al. 2014
(eq. 6-7), ``f2(x | i, O) = int p(x | i, w) q(w) dw`` with ``p(x | i, w) = P_i(x^-1 w)``, the
cross-correlation at the pose ``x`` of prototype ``i``'s surface density ``P_i`` (gripper frame)
with the object's surface density ``q``.

Both densities are kernel sums, so the integral is a sum over kernel pairs of integrals of products
of kernels, each in closed form: Gaussians convolve, ``int N(w; a, h1^2) N(w; b, h2^2) dw =
N(a; b, (h1^2 + h2^2) I)``, and for von Mises-Fisher kernels ``int vMF(n; m1, k1) vMF(n; m2, k2) dn =
C(k1) C(k2) / C(|k1 m1 + k2 m2|)`` with ``C(k) = k / (4 pi sinh k)``. Hence

    f2(x | i, O) = sum_l u_l q'(x v_l, R m_l),

the *convolved* object density ``q'`` (position bandwidth ``sqrt(h_q^2 + h_P^2)``, orientation
bandwidth ``sqrt(ori_q^2 + ori_P^2)``) summed at the prototype kernels ``(v_l, m_l, u_l)`` moved by
``x = (R, t)`` (:class:`CrossCorrelation`). The orientation factor of ``q'`` is the axial vMF of the
combined bandwidth, the large-concentration form of the exact product integral (within 3% where the
normals agree to 37 degrees at ``ori_h = 0.3``; :func:`log_f2_exact` is the exact pairwise sum).
:func:`log_f2_mc` is the paper's Monte Carlo estimate (eq. 11), ``mean_k P_i(x^-1 w_k)`` with
``w_k ~ q``; :func:`log_f2_is` the importance-sampling estimate that replaces it, which draws where
the integrand lives (the prototype moved to ``x``) and reports its effective sample size.

Used by the planner's target (:mod:`gxprob.planning.target`) and by the prototype dictionary's
similarity (:func:`gxprob.models.prototypes.similarity`).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from scipy.special import logsumexp

from gxprob.distributions.surface_density import SurfaceDensity
from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry import se3

__all__ = ["CrossCorrelation", "as_poses", "log_f2_exact", "log_f2_is", "log_f2_mc"]

FloatArray = NDArray[np.float64]


def as_poses(poses: ArrayLike) -> FloatArray:
    """Poses ``(4, 4)`` or ``(M, 4, 4)`` as a float64 batch ``(M, 4, 4)``."""
    T = np.asarray(poses, dtype=np.float64)
    if T.ndim == 2:
        T = T[None]
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ShapeError(f"expected poses of shape (M, 4, 4), actual shape = {T.shape}")
    return T


class CrossCorrelation:
    """``log f2(x | i, O)`` for batches of poses and prototype ids, by the convolved density.

    Parameters
    ----------
    density : SurfaceDensity
        The object's density ``q`` (world frame).
    parts : sequence of SurfaceDensity
        Prototype densities ``P_i`` (gripper frame); all share one pair of bandwidths.
    max_points : int
        Kernels of each prototype used for scoring (a seeded subset when it has more, reweighted).
    seed : int
        Seed of that subset.
    """

    def __init__(
        self,
        density: SurfaceDensity,
        parts: list[SurfaceDensity],
        *,
        max_points: int = 32,
        seed: int = 0,
    ) -> None:
        if not parts:
            raise ValidationError("no prototypes to score with; teach grasps first")
        hp, op = parts[0].loc_h, parts[0].ori_h
        self.loc_h = math.hypot(density.loc_h, hp)
        self.ori_h = math.hypot(density.ori_h, op)
        self.density = SurfaceDensity(
            density.locations, density.normals, self.loc_h, self.ori_h, density.weights
        ).prepare()
        rng = np.random.default_rng(seed)
        L = max(1, min(int(max_points), max(len(p) for p in parts)))
        self.points = np.zeros((len(parts), L, 3))
        self.normals = np.zeros((len(parts), L, 3))
        self.normals[..., 2] = 1.0
        self.log_u = np.full((len(parts), L), -np.inf)
        for i, p in enumerate(parts):  # one row per prototype (a handful), not per kernel
            w = p.weights
            idx = np.arange(len(p))
            if len(p) > L:
                idx = rng.choice(len(p), L, replace=False, p=w)
                w = np.full(L, 1.0 / L)
            else:
                w = w[idx]
            k = idx.shape[0]
            self.points[i, :k] = p.locations[idx]
            self.normals[i, :k] = p.normals[idx]
            with np.errstate(divide="ignore"):
                self.log_u[i, :k] = np.log(w / w.sum())

    def __call__(self, poses: ArrayLike, prototype: ArrayLike) -> FloatArray:
        """``(M,)`` log f2 for poses ``(M, 4, 4)`` (world frame) and prototype ids ``(M,)``."""
        T = as_poses(poses)
        ids = np.asarray(prototype, dtype=np.int64).reshape(-1)
        if ids.shape[0] != T.shape[0]:
            raise ShapeError(f"expected {T.shape[0]} prototype ids, got shape {ids.shape}")
        R, t = T[:, :3, :3], T[:, :3, 3]
        # take: the same rows as fancy indexing, faster
        v = np.einsum("mij,mlj->mli", R, self.points.take(ids, 0)) + t[:, None, :]
        n = np.einsum("mij,mlj->mli", R, self.normals.take(ids, 0))
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        lq = self.density.log_prob(v.reshape(-1, 3), n.reshape(-1, 3), validate=False)
        return logsumexp(lq.reshape(v.shape[:2]) + self.log_u[ids], axis=1)


def _log_axial_product(t: torch.Tensor, k1: float, k2: float) -> torch.Tensor:
    """``log int A(n; m1, k1) A(n; m2, k2) dn`` for ``t = m1 . m2`` (axial vMF kernels A)."""

    def log_c(k: torch.Tensor) -> torch.Tensor:  # log(k / (4 pi sinh k)), stable
        k = k.clamp_min(1e-12)
        return torch.log(k) - math.log(2.0 * math.pi) - k - torch.log1p(-torch.exp(-2.0 * k))

    kk1 = torch.tensor(k1, dtype=t.dtype)
    kk2 = torch.tensor(k2, dtype=t.dtype)
    terms = []
    for s in (1.0, -1.0):  # the two antipodal pairings
        r = torch.sqrt((k1 * k1 + k2 * k2 + 2.0 * k1 * k2 * s * t).clamp_min(0.0))
        terms.append(log_c(kk1) + log_c(kk2) - log_c(r))
    return torch.logsumexp(torch.stack(terms), 0) - math.log(2.0)


def log_f2_exact(part: SurfaceDensity, density: SurfaceDensity, poses: ArrayLike) -> FloatArray:
    """Exact eq. (6), the closed-form sum over all kernel pairs; ``(M,)`` for poses ``(M, 4, 4)``.

    Costs ``O(M K N)`` (K prototype, N object kernels): the reference for tests.
    """
    T = as_poses(poses)
    s2 = density.loc_h**2 + part.loc_h**2
    k1, k2 = density.concentration, part.concentration
    P = torch.tensor(density.locations)
    Nn = torch.tensor(density.normals)
    lw = torch.from_numpy(np.log(density.weights))
    lu = torch.from_numpy(np.log(part.weights))
    out = np.empty(T.shape[0])
    for m in range(T.shape[0]):  # reference implementation: one pose at a time bounds memory
        v = torch.from_numpy(se3.apply(T[m], part.locations, check=False))
        n = torch.from_numpy(se3.rotate(T[m], part.normals, check=False))
        d2 = torch.cdist(v, P).square()
        lg = -d2 / (2.0 * s2) - 1.5 * math.log(2.0 * math.pi * s2)
        lo = _log_axial_product((n @ Nn.T).clamp(-1.0, 1.0), k1, k2)
        out[m] = float(torch.logsumexp(lu[:, None] + lw[None, :] + lg + lo, dim=(0, 1)))
    return out


def log_f2_mc(
    part: SurfaceDensity, density: SurfaceDensity, poses: ArrayLike, n: int, seed: int = 0
) -> FloatArray:
    """The paper's Monte Carlo estimate of eq. (6) (eq. 11): ``log mean_k P_i(x^-1 w_k)``, ``w_k ~ q``.

    ``part`` is prepared here if it is not; ``(M,)`` for poses ``(M, 4, 4)``.
    """
    T = as_poses(poses)
    part.prepare()
    w, nw = density.sample(int(n), seed)
    Ti = se3.invert(T, check=False)
    y = np.einsum("mij,kj->mki", Ti[:, :3, :3], w) + Ti[:, None, :3, 3]
    ny = np.einsum("mij,kj->mki", Ti[:, :3, :3], nw)
    ny /= np.linalg.norm(ny, axis=-1, keepdims=True)
    lp = part.log_prob(y.reshape(-1, 3), ny.reshape(-1, 3), validate=False).reshape(y.shape[:2])
    return logsumexp(lp, axis=1) - math.log(int(n))


def log_f2_is(
    part: SurfaceDensity, density: SurfaceDensity, poses: ArrayLike, n: int, seed: int = 0
) -> tuple[FloatArray, FloatArray]:
    """Importance-sampling estimate of eq. (6) and its effective sample size, ``(M,)`` each.

    The proposal is the prototype density moved to the pose, ``w_k = x v_k`` with
    ``v_k ~ P_i``: it covers exactly the support of ``P_i(x^-1 w)``, so the weights are
    ``P_i(x^-1 w_k) q(w_k) / P_i(x^-1 w_k) = q(w_k)`` and ``f2 ~ mean_k q(w_k)``. The paper's
    estimate (:func:`log_f2_mc`) draws from the whole object instead, most of which lies outside
    the hand. The ESS ``(sum q)^2 / sum q^2`` is high where the prototype lies on the surface (a
    well-posed query) and falls towards 0 where the two barely overlap. ``density`` is prepared
    here if it is not.
    """
    T = as_poses(poses)
    density.prepare()
    v, m = part.sample(int(n), seed)
    w = np.einsum("mij,kj->mki", T[:, :3, :3], v) + T[:, None, :3, 3]
    nw = np.einsum("mij,kj->mki", T[:, :3, :3], m)
    lq = density.log_prob(w.reshape(-1, 3), nw.reshape(-1, 3), validate=False).reshape(w.shape[:2])
    log_f2 = logsumexp(lq, axis=1) - math.log(int(n))
    with np.errstate(invalid="ignore"):
        ess = np.exp(2.0 * logsumexp(lq, axis=1) - logsumexp(2.0 * lq, axis=1))
    return log_f2, np.nan_to_num(ess, nan=0.0)
