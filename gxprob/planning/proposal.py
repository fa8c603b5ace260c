"""The importance sampler's proposal kernels on SE(3) x prototype ids.

Each proposal is a centre ``c`` perturbed by an SE(3) Gaussian kernel ``K``: isotropic (``sigma_t``
on the position, ``sigma_r`` on the rotation vector) or, with ``anisotropic``, acting in the
centre's anchor (contact point) frame, wide along the surface and narrow along its normal. The
density of a round is the deterministic mixture ``(1 / M) sum_{m: i_m = i} K(x; c_m)`` of its
``M`` centres (:func:`log_proposal`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gxprob.geometry.se3 import exp_so3, inverse, log_so3
from gxprob.planning.config import ProposalConfig
from gxprob.planning.pose_kernels import (
    log_kernel,
    logsumexp_pairs,
    pair_distances,
    pair_traces,
    random_offsets,
    same_id_pairs,
)

__all__ = ["PAIRS_PER_BLOCK", "kernel_sds", "log_proposal", "perturb"]

FloatArray = NDArray[np.float64]

PAIRS_PER_BLOCK = 1 << 18
"""(pose, centre) entries per block of :func:`log_proposal`'s isotropic kernel: its pair arrays
(a dozen of float64 and int64, about 25 MB a block) stay bounded however many poses and centres
meet (a whole 2048 x 2048 round took about 230 MB at once)."""


def kernel_sds(config: ProposalConfig, st: float, sr: float) -> tuple[FloatArray, FloatArray]:
    """Per-axis kernel sds ``(3,)``, ``(3,)`` in the anchor frame (z = surface normal) for the
    round's scale ``(st, sr)``."""
    k = st / config.sigma_t
    return (
        np.array([st, st, config.sigma_normal * k]),
        np.array([config.sigma_tilt * k, config.sigma_tilt * k, sr]),
    )


def perturb(
    config: ProposalConfig,
    centres: FloatArray,
    st: float,
    sr: float,
    rng: np.random.Generator,
    anchors: FloatArray | None = None,
) -> FloatArray:
    """Draws ``(n, 4, 4)`` from the SE(3) kernel around each centre ``(n, 4, 4)``.

    Isotropic (no anchors, or ``anisotropic=False``): ``R exp(sr eps)`` and ``t + st eps``.
    Anisotropic: the perturbation ``E`` acts in the anchor (contact point) frame ``A``,
    ``x = c A E A^-1``: wide along the surface and about its normal, narrow along the normal
    and in tilt, matching the ridge the target follows over a surface.
    """
    n = centres.shape[0]
    if anchors is None or not config.anisotropic:
        out = centres.copy()
        out[:, :3, :3] = centres[:, :3, :3] @ exp_so3(sr * rng.standard_normal((n, 3)))
        out[:, :3, 3] += st * rng.standard_normal((n, 3))
        return out
    sig_t, sig_r = kernel_sds(config, st, sr)
    E = random_offsets(n, sig_t, sig_r, rng)
    return centres @ anchors @ E @ inverse(anchors)


def log_proposal(
    config: ProposalConfig,
    poses: FloatArray,
    ids: NDArray[np.int64],
    centres: FloatArray,
    cids: NDArray[np.int64],
    st: float,
    sr: float,
    anchors: FloatArray | None = None,
    block: int = PAIRS_PER_BLOCK,
) -> FloatArray:
    """Deterministic-mixture log density ``log (1/M) sum_{m: i_m = i} K(x; c_m)``, ``(N,)``, of
    poses ``(N, 4, 4)`` with ids ``(N,)`` under centres ``(M, 4, 4)`` with ids ``(M,)``.

    Only the (pose, centre) pairs of one prototype are evaluated
    (:func:`~gxprob.planning.pose_kernels.same_id_pairs`). The isotropic kernel takes the poses
    in blocks of about ``block`` (pose, centre) entries, which bound the pair arrays; every
    pose's density is computed as without blocks, to the bit (the traces come from one matrix
    product, :func:`~gxprob.planning.pose_kernels.pair_traces`).
    """
    if anchors is not None and config.anisotropic:
        n, m = same_id_pairs(ids, cids)
        lk = _anchored_log_kernel(config, poses, centres, st, sr, anchors)[n, m]
        shape = (poses.shape[0], centres.shape[0])
        return logsumexp_pairs(lk, n, m, shape) - math.log(centres.shape[0])
    traces = pair_traces(poses, centres)
    out = np.empty(poses.shape[0])
    rows = max(1, int(block) // max(centres.shape[0], 1))
    for a in range(0, poses.shape[0], rows):  # each block: its poses' pairs, their sums
        b = min(poses.shape[0], a + rows)
        n, m = same_id_pairs(ids[a:b], cids)
        angle, d2 = pair_distances(poses[a:b], centres, n, m, traces[a:b])
        lk = log_kernel(angle, d2, st, sr)
        out[a:b] = logsumexp_pairs(lk, n, m, (b - a, centres.shape[0]))
    return out - math.log(centres.shape[0])


def _anchored_log_kernel(
    config: ProposalConfig,
    poses: FloatArray,
    centres: FloatArray,
    st: float,
    sr: float,
    anchors: FloatArray,
) -> FloatArray:
    """The anisotropic kernel's log density at every (pose, centre) pair, ``(N, M)``."""
    sig_t, sig_r = kernel_sds(config, st, sr)
    W = inverse(centres @ anchors)  # (M, 4, 4)
    Rw, tw, Ra, ta = W[:, :3, :3], W[:, :3, 3], anchors[:, :3, :3], anchors[:, :3, 3]
    const = -np.log(sig_t).sum() - np.log(sig_r).sum() - 3.0 * math.log(2.0 * math.pi)
    dense = np.empty((poses.shape[0], centres.shape[0]))
    rows = max(1, (1 << 18) // max(centres.shape[0], 1))
    for a in range(0, poses.shape[0], rows):  # blocks of poses bound the (n, M, 3, 3) arrays
        Rx, tx = poses[a : a + rows, :3, :3], poses[a : a + rows, :3, 3]
        R = np.einsum("mij,njk,mkl->nmil", Rw, Rx, Ra, optimize=True)
        t = np.einsum("mij,nmj->nmi", Rw, np.einsum("nij,mj->nmi", Rx, ta) + tx[:, None])
        t += tw[None]
        w, th = log_so3(R)
        lj = 2.0 * np.log(np.sinc(th / (2.0 * math.pi)))
        dense[a : a + rows] = (
            -0.5 * ((t / sig_t) ** 2).sum(-1) - 0.5 * ((w / sig_r) ** 2).sum(-1) + const - lj
        )
    return dense
