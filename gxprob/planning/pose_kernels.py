"""The planner's kernels on poses, vectorised over batches of ``(N, 4, 4)`` poses: frames at
surface points, the Gaussian kernel on SE(3) that perturbs proposals (its log density, the pairs
of poses and centres it is evaluated on, their distances, random offsets), and non-maximum
suppression of poses modulo the hand's half turn about its approach axis.

The SE(3) primitives they use (inverse, exp and log of SO(3), rotation angle, rotations about z)
live in :mod:`gxprob.geometry.se3`; this module was ``gxprob.planning.se3_kernel``, and its old
name and the primitives' old places here are kept for one release with a DeprecationWarning."""

from __future__ import annotations

import math

import numpy as np
import torch
from numpy.typing import NDArray

from gxprob._compat import moved_names
from gxprob.geometry import se3, sphere

__all__ = [
    "log_kernel",
    "logsumexp0",
    "logsumexp_pairs",
    "nms",
    "pair_distances",
    "pair_traces",
    "point_frames",
    "random_offsets",
    "same_id_pairs",
]

_MOVED_TO_SE3 = ("as_pose_batch", "exp_so3", "inverse", "log_so3", "rot_z", "rotation_angle")

FloatArray = NDArray[np.float64]


# the SE(3) primitives moved to gxprob.geometry.se3 (kept here for one release)
__getattr__ = moved_names(
    "gxprob.planning.se3_kernel", {n: f"gxprob.geometry.se3.{n}" for n in _MOVED_TO_SE3}
)


def point_frames(points: FloatArray, normals: FloatArray) -> FloatArray:
    """``(N, 4, 4)`` frames at surface points: z along the normal, x and y a tangent basis."""
    n = torch.from_numpy(np.ascontiguousarray(normals, dtype=np.float64))
    u, v = sphere.tangent_basis(n)
    T = np.zeros((points.shape[0], 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = u.numpy(), v.numpy(), n.numpy()
    T[:, :3, 3] = points
    T[:, 3, 3] = 1.0
    return T


def log_kernel(angle: FloatArray, d2: FloatArray, st: float, sr: float) -> FloatArray:
    """log density of the SE(3) Gaussian kernel (Lebesgue x Haar of volume 8 pi^2)."""
    lt = -0.5 * d2 / (st * st) - 1.5 * math.log(2.0 * math.pi * st * st)
    th = angle
    # Haar Jacobian of the exponential map, 2 (1 - cos th) / th^2 = sinc(th / 2)^2
    log_j = 2.0 * np.log(np.sinc(th / (2.0 * math.pi)))
    lr = -0.5 * th * th / (sr * sr) - 1.5 * math.log(2.0 * math.pi * sr * sr) - log_j
    return lt + lr


def same_id_pairs(
    ids: NDArray[np.int64], cids: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Index pairs ``(n, m)`` with ``ids[n] == cids[m]``, ``(K,)`` each, sorted by ``n`` then
    ``m`` (as ``np.nonzero`` of the ``(N, M)`` equality orders them): the (pose, centre) pairs of
    one prototype, the only ones a mixture over SE(3) x prototype ids has kernels for.

    The centres sorted by id (stably) give each pose one run of matching centres."""
    ids, cids = np.asarray(ids).reshape(-1), np.asarray(cids).reshape(-1)
    order = np.argsort(cids, kind="stable")
    lo = np.searchsorted(cids[order], ids, side="left")
    count = np.searchsorted(cids[order], ids, side="right") - lo
    n = np.repeat(np.arange(ids.shape[0], dtype=np.int64), count)
    first = np.cumsum(count) - count  # where each pose's run starts among the pairs
    m = order[lo[n] + np.arange(n.shape[0]) - first[n]]
    return n, m.astype(np.int64)


def pair_traces(poses: FloatArray, centres: FloatArray) -> FloatArray:
    """Traces ``sum_ij R_x,ij R_c,ij`` of ``R_c^T R_x`` for every pose of ``poses (N, 4, 4)`` and
    centre of ``centres (M, 4, 4)``, ``(N, M)``, by one matrix product.

    The product is formed whole, never in blocks of poses: BLAS computes an entry by a kernel
    that depends on where its row falls in the product's register tiles, so a block of rows
    need not reproduce the whole product's bits."""
    return poses[:, :3, :3].reshape(-1, 9) @ centres[:, :3, :3].reshape(-1, 9).T


def pair_distances(
    poses: FloatArray,
    centres: FloatArray,
    n: NDArray[np.int64],
    m: NDArray[np.int64],
    traces: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Rotation angles (rad) and squared distances (m^2) between ``poses[n]`` and ``centres[m]``
    for index pairs ``n, m (K,)`` into ``poses (N, 4, 4)`` and ``centres (M, 4, 4)``, ``(K,)``
    each: the arguments of :func:`log_kernel`. The angle of ``R_c^T R_x`` comes from its trace
    ``sum_ij R_x,ij R_c,ij``, formed for all ``(N, M)`` pairs by one matrix product
    (:func:`pair_traces`) unless ``traces (N, M)`` (C-contiguous) holds them already."""
    tr = pair_traces(poses, centres) if traces is None else traces
    tp, tc = poses[:, :3, 3].T.copy(), centres[:, :3, 3].T.copy()  # one contiguous row per axis
    dx, dy, dz = (tp[k].take(n) - tc[k].take(m) for k in range(3))  # take: fancy indexing, faster
    return se3.rotation_angle(
        tr.ravel().take(n * centres.shape[0] + m)
    ), dx * dx + dy * dy + dz * dz


def logsumexp_pairs(
    values: FloatArray, n: NDArray[np.int64], m: NDArray[np.int64], shape: tuple[int, int]
) -> FloatArray:
    """``log sum_m exp(values)`` over the pairs of each row ``n``, ``(shape[0],)``: the entries of a
    ``shape`` matrix that is ``-inf`` off the pairs ``n, m (K,)`` (distinct), reduced as
    :func:`logsumexp0` reduces its transpose; ``-inf`` for rows without a finite entry."""
    mx = np.full(shape[0], -np.inf)
    if n.shape[0] and np.all(n[1:] >= n[:-1]):  # runs of rows (same_id_pairs): one max a run
        starts = np.flatnonzero(np.r_[True, n[1:] != n[:-1]])
        mx[n[starts]] = np.maximum.reduceat(values, starts)
    else:
        np.maximum.at(mx, n, values)
    safe = np.where(np.isfinite(mx), mx, 0.0)
    terms = np.zeros(shape[0] * shape[1])
    terms[n * shape[1] + m] = np.exp(values - safe.take(n))
    with np.errstate(divide="ignore"):
        return safe + np.log(terms.reshape(shape).sum(axis=1))


def random_offsets(
    n: int, sigma_t: FloatArray | float, sigma_r: FloatArray | float, rng: np.random.Generator
) -> FloatArray:
    """``(n, 4, 4)`` random rigid offsets: rotation ``exp(sigma_r eps)``, then translation
    ``sigma_t eps`` (standard normal ``eps`` (3,), drawn in that order; the sds are scalars or
    per-axis (3,) arrays). Applied on the right, ``T @ E``, they act in ``T``'s own frame."""
    E = np.zeros((n, 4, 4))
    E[:, :3, :3] = se3.exp_so3(np.asarray(sigma_r) * rng.standard_normal((n, 3)))
    E[:, :3, 3] = np.asarray(sigma_t) * rng.standard_normal((n, 3))
    E[:, 3, 3] = 1.0
    return E


def logsumexp0(a: FloatArray) -> FloatArray:
    """``log sum exp`` over axis 0, ``-inf`` where every term is."""
    mx = a.max(axis=0)
    safe = np.where(np.isfinite(mx), mx, 0.0)
    with np.errstate(divide="ignore"):
        return safe + np.log(np.exp(a - safe).sum(axis=0))


def nms(
    poses: FloatArray, score: FloatArray, k: int, distance: float, angle: float
) -> NDArray[np.int64]:
    """Greedy SE(3) non-maximum suppression: up to ``k`` indices, best first (finite scores only)."""
    order = np.argsort(-score, kind="stable")
    order = order[np.isfinite(score[order])]
    cand = poses[order]
    alive = np.ones(order.shape[0], dtype=bool)
    flip = np.diag([-1.0, -1.0, 1.0])
    keep: list[int] = []
    while len(keep) < k and alive.any():  # one pass per kept grasp (k of them), vectorised
        b = int(np.flatnonzero(alive)[0])
        keep.append(int(order[b]))
        Rb = cand[b, :3, :3]
        rel = np.einsum("ji,mjk->mik", Rb, cand[:, :3, :3])
        a = np.minimum(
            se3.rotation_angle(np.trace(rel, axis1=1, axis2=2)),
            se3.rotation_angle(np.einsum("mij,ji->m", rel, flip)),
        )
        d = np.linalg.norm(cand[:, :3, 3] - cand[b, :3, 3], axis=1)
        alive &= ~((d < distance) & (a < angle))
        alive[b] = False
    return np.asarray(keep, dtype=np.int64)
