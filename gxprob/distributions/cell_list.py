"""The prepared state of a :class:`~gxprob.distributions.surface_density.SurfaceDensity`: a cell
list over a uniform grid (for every cell a query can fall in, the kernels within the truncation
radius of the cell) and the blocked torch kernel sums over it (Hjelm et al. 2014, eq. 6: the truncated
kernel sum).

The density has an explicit *prepared state* (as nuklei densities do): :meth:`SurfaceDensity.prepare`
builds a uniform-grid neighbour index, a cell list: for every grid cell (side ``cut * loc_h / 2`` by
default) that a query can fall in, the kernels whose distance to the cell is at most ``cut * loc_h``.
Every mutation (:meth:`SurfaceDensity.set_weights`, :meth:`SurfaceDensity.append`) bumps a version
counter and drops the index; evaluating an unprepared or stale density raises
:class:`DensityNotPreparedError`. For each query the candidate kernels of its cell form one row of an
``(M, K)`` neighbour matrix; the kernel sums are torch tensor maths over blocks of such rows, with the
exact ``cut * loc_h`` ball applied as a mask, so the result does not depend on the grid. The cell list
replaces the k-d tree of nuklei: on a 20k-kernel surface with about 50 kernels within the cut of each
query, scipy's ``cKDTree`` ball search alone took as long as this whole evaluation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

__all__ = ["CellIndex", "build_cell_index", "dense_log_sums", "indexed_log_sums", "log_kernel_sum"]

FloatArray = NDArray[np.float64]

_MAX_GRID_CELLS = 1 << 21  # the dense cell -> row map never exceeds this many cells (coarser cells)
_PAIRS_PER_BLOCK = 1 << 17  # (query, kernel) pairs evaluated per torch block
_MIN_ROWS_PER_BLOCK = 64
_PRUNE_SLACK = 1e-5  # relative slack on the pruning radius (float32 gaps, rounding of cell coords)
_PRUNE_BLOCK = 1 << 22  # (offset, kernel) pairs tested at once while building the cell list
_FAR = 1e18  # position of the padding kernel (its squared distance stays finite in float32)
# exp() of any value above -_SAFE_EXP is a normal number, in the dtype (margin to the limit)
_SAFE_EXP = {torch.float32: 80.0, torch.float64: 700.0}


@dataclass(frozen=True)
class CellIndex:
    """Prepared state: the cell list and the packed kernel table of one density version."""

    version: int
    cells_per_radius: float
    lo: FloatArray  # (3,) grid origin (m)
    cell: float  # cell side (m)
    dims: tuple[int, int, int]
    row_of_cell: NDArray[np.int32]  # (G,) row of each grid cell, -1 when no kernel is within reach
    row_start: torch.Tensor  # (R + 1,) int64 start of each row in ``flat``; row R is empty
    row_count: NDArray[np.int64]  # (R + 1,) candidates per row
    flat: torch.Tensor  # (P + 1,) int32 kernel ids of all rows, then the padding kernel id N
    packed_t: torch.Tensor  # (7, N + 1): rows p - centre, n, log w - offset; column N pads
    offset: float  # max log w + kappa, subtracted from the stored log weights
    shift: bool  # whether the kernel sums need the row-max shift (see _log_kernel_sum)
    centre: FloatArray  # (3,) subtracted from positions before the torch maths


def log_kernel_sum(
    e: torch.Tensor, t: torch.Tensor, kappa: float, shift: bool = True
) -> torch.Tensor:
    """``log sum_j exp(e_j) (1 + exp(-2 kappa t_j))`` over the last dim.

    ``e`` holds ``log w_j - d_j^2 / (2 h^2) - kappa (1 - t_j)`` (up to a constant) with
    ``t_j = |n . n_j|``; the factor is the antipodal vMF term. With ``shift`` the exponentials are
    taken relative to the row maximum (safe for any range); without, the caller guarantees that
    every finite ``e_j`` lies in ``[-_SAFE_EXP, 0]`` for the dtype. Rows without a finite entry
    give ``-inf``. ``e`` and ``t`` are consumed.
    """
    if shift:
        mx = e.amax(-1, keepdim=True).nan_to_num_(neginf=0.0)
        e.sub_(mx)
    v = e.exp_().mul_(t.mul_(-2.0 * kappa).exp_().add_(1.0)).sum(-1).log_()
    return v.add_(mx[..., 0]) if shift else v


def build_cell_index(
    locations: FloatArray,
    normals: FloatArray,
    log_weights: FloatArray,
    offset: float,
    radius: float,
    cut: float,
    dtype: torch.dtype,
    version: int,
    cells_per_radius: float,
) -> CellIndex:
    """The cell list of ``N`` kernels at ``locations (N, 3)`` with unit ``normals (N, 3)`` and
    shifted ``log_weights (N,)`` (``log w - offset``), for a truncation ``radius = cut * loc_h``
    (m), in cells of side ``radius / cells_per_radius`` (coarser when the dense map would pass
    ``_MAX_GRID_CELLS``); ``version`` is the density's version it belongs to."""
    P, N = locations, locations.shape[0]
    r = radius
    extent = np.ptp(P, axis=0)
    cell = r / cells_per_radius
    while True:  # coarsen until the dense cell map fits (a few rounds at most)
        m = math.floor(r / cell) + 1  # largest useful offset along an axis
        dims = np.floor(extent / cell).astype(np.int64) + 2 * m + 3
        total = int(np.prod(dims))
        if total <= _MAX_GRID_CELLS:
            break
        cell *= 1.05 * (total / _MAX_GRID_CELLS) ** (1.0 / 3.0)
    lo = P.min(axis=0) - (m + 1) * cell
    c = np.floor((P - lo) / cell).astype(np.int64)
    key = ((c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]).astype(np.int32)
    # Position of each kernel inside its cell, (3, N); float32 is enough for the pruning.
    frac = np.clip(P - lo - c * cell, 0.0, cell).T.astype(np.float32)
    o = np.arange(-m, m + 1)
    oc = o[:, None].astype(np.float32)
    oo = np.stack(np.meshgrid(o, o, o, indexing="ij"), axis=-1).reshape(-1, 3)
    off_key = ((oo[:, 0] * dims[1] + oo[:, 1]) * dims[2] + oo[:, 2]).astype(np.int32)
    reach_r2 = np.float32((r * (1.0 + _PRUNE_SLACK)) ** 2)
    width = 2 * m + 1
    block = max(1, _PRUNE_BLOCK // width**3)
    targets, kids = [], []
    for k0 in range(0, N, block):  # blocks of kernels bound the (W^3, block) masks
        f = frac[:, k0 : k0 + block]
        # squared gap along each axis between a kernel and the cell at each offset, (W, n)
        ga2 = [
            np.square(np.where(oc > 0, oc * cell - fa, np.where(oc < 0, fa - (oc + 1) * cell, 0)))
            for fa in f
        ]
        gxy = ga2[0][:, None, :] + ga2[1][None, :, :]
        near = np.flatnonzero(gxy[:, :, None, :] + ga2[2][None, None, :, :] <= reach_r2)
        oi, ki = np.divmod(near, f.shape[1])
        targets.append(key[k0 + ki] + off_key[oi])
        kids.append((k0 + ki).astype(np.int32))
    target, kid = np.concatenate(targets), np.concatenate(kids)
    order = np.argsort(target)  # group the pairs by target cell (order inside a cell is free)
    target, kid = target[order], kid[order]

    starts = np.flatnonzero(np.r_[True, target[1:] != target[:-1]])
    counts = np.diff(np.r_[starts, target.shape[0]])
    row_of_cell = np.full(total, -1, dtype=np.int32)
    row_of_cell[target[starts]] = np.arange(starts.shape[0], dtype=np.int32)

    centre = P.mean(axis=0)
    lw = log_weights
    # within the cut, e = lw - d^2 / (2 h^2) + kappa t lies in [-spread - cut^2 / 2, 0]
    spread = -float(lw[np.isfinite(lw)].min())
    packed = np.zeros((N + 1, 7))
    packed[:N, :3] = P - centre
    packed[:N, 3:6] = normals
    packed[:N, 6] = lw
    packed[N] = (_FAR, _FAR, _FAR, 0.0, 0.0, 0.0, -np.inf)
    return CellIndex(
        version=version,
        cells_per_radius=cells_per_radius,
        lo=lo,
        cell=float(cell),
        dims=(int(dims[0]), int(dims[1]), int(dims[2])),
        row_of_cell=row_of_cell,
        row_start=torch.from_numpy(np.r_[starts, target.shape[0]].astype(np.int64)),
        row_count=np.r_[counts, 0].astype(np.int64),
        flat=torch.from_numpy(np.r_[kid, np.int32(N)].astype(np.int32)),
        packed_t=torch.tensor(packed.T, dtype=dtype),
        offset=offset,
        shift=spread + 0.5 * cut**2 > _SAFE_EXP[dtype],
        centre=centre,
    )


def indexed_log_sums(
    index: CellIndex,
    q: FloatArray,
    n: FloatArray,
    row: NDArray[np.int64],
    count_s: NDArray[np.int64],
    loc_h: float,
    radius: float,
    kappa: float,
    dt: torch.dtype,
) -> torch.Tensor:
    """``(S,)`` shifted log kernel sums (:func:`log_kernel_sum`) of the queries ``q, n (S, 3)``,
    whose rows of the cell list are ``row (S,)`` with ``count_s (S,)`` candidates, ascending and
    at least one, for kernels of position bandwidth ``loc_h`` truncated at ``radius`` (m).

    Queries are taken in blocks of similar candidate counts, each gathered into a padded
    ``(7, m, C)`` plane of the packed kernel table and summed in torch.
    """
    qt = torch.from_numpy(q - index.centre).to(dt)
    nt = torch.from_numpy(n).to(dt)
    res = torch.empty(q.shape[0], dtype=dt)
    inv2h2 = 0.5 / (loc_h * loc_h)
    r2 = radius**2
    r2_t = np.asarray(r2, dtype=qt.numpy().dtype)  # as torch casts a Python float to the dtype
    beyond = np.array([0.0, -np.inf], dtype=r2_t.dtype)
    pad = index.flat.shape[0] - 1
    flat, starts = index.flat.numpy(), index.row_start.numpy()
    S = q.shape[0]
    a = 0
    while a < S:  # blocks of queries with similar candidate counts
        # the most rows a..b-1 that, padded to the last one's count (ascending), fit a block
        head = count_s[a : a + _PAIRS_PER_BLOCK // int(count_s[a]) + 1]
        fit = int(
            np.searchsorted(np.arange(1, head.shape[0] + 1) * head, _PAIRS_PER_BLOCK, "right")
        )
        b = min(S, a + max(_MIN_ROWS_PER_BLOCK, fit))
        C = int(count_s[b - 1])
        # the candidates' places in ``flat`` (the padding kernel past each row's count), in
        # numpy: the same integers, several times faster than torch's indexing and comparisons
        slot = np.arange(C)
        idx = starts.take(row[a:b])[:, None] + slot
        np.putmask(idx, slot >= count_s[a:b, None], pad)
        # (7, m, C) gathered kernel table, one contiguous plane per field
        ids = torch.from_numpy(flat.take(idx).reshape(-1))
        G = index.packed_t.index_select(1, ids).view(7, b - a, C)
        qa, na = qt[a:b], nt[a:b]
        d2 = (G[0] - qa[:, 0, None]).square_()
        d2 += (G[1] - qa[:, 1, None]).square_()
        d2 += (G[2] - qa[:, 2, None]).square_()
        t = G[3] * na[:, 0, None]
        t.addcmul_(G[4], na[:, 1, None]).addcmul_(G[5], na[:, 2, None]).abs_()
        e = torch.add(G[6], d2, alpha=-inv2h2).add_(t, alpha=kappa)
        # -inf beyond the cut: added from a table (0 or -inf), branch-free, 4x faster than a
        # masked fill; e is the same but for a -0.0 turned +0.0, which the sums treat alike
        far = (d2.numpy() > r2_t).view(np.uint8)
        np.add(e.numpy(), beyond.take(far), out=e.numpy())
        res[a:b] = log_kernel_sum(e, t, kappa, index.shift)
        a = b
    return res


def dense_log_sums(
    locations: FloatArray,
    normals: FloatArray,
    lw_np: FloatArray,
    q: FloatArray,
    n: FloatArray,
    loc_h: float,
    kappa: float,
    dt: torch.dtype,
) -> torch.Tensor:
    """``(M,)`` exact, untruncated shifted log kernel sums of the queries ``q, n (M, 3)`` over all
    ``N`` kernels at ``locations, normals (N, 3)`` with shifted log weights ``lw_np (N,)``: the
    brute-force reference of :func:`indexed_log_sums`, ``O(M N)`` in blocks of queries."""
    centre = locations.mean(axis=0)
    p = torch.tensor(locations - centre, dtype=dt)
    nu = torch.tensor(normals, dtype=dt)
    lw = torch.tensor(lw_np, dtype=dt)
    p2 = (p * p).sum(-1)
    qt = torch.from_numpy(q - centre).to(dt)
    nt = torch.from_numpy(n).to(dt)
    inv2h2 = 0.5 / (loc_h * loc_h)
    rows = max(1, _PAIRS_PER_BLOCK * 16 // locations.shape[0])
    res = torch.empty(q.shape[0], dtype=dt)
    for a in range(0, q.shape[0], rows):  # blocks of queries bound the memory
        qa = qt[a : a + rows]
        d2 = ((qa * qa).sum(-1, keepdim=True) + p2).addmm_(qa, p.T, alpha=-2.0).clamp_min_(0.0)
        t = (nt[a : a + rows] @ nu.T).abs_()
        e = torch.add(lw, d2, alpha=-inv2h2).add_(t, alpha=kappa)
        res[a : a + rows] = log_kernel_sum(e, t, kappa)
    return res
