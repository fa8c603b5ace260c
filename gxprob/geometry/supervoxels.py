"""Supervoxels of a point cloud (VCCS-like, Papon et al. 2013) and their mean normals.

The graspability paper (sec. 4) looks for contact pairs among supervoxels: small surface patches of roughly
equal size whose points share a position and a normal. This module builds them as Voxel Cloud
Connectivity Segmentation does (the algorithm of PCL's ``SupervoxelClustering``), vectorised:

1. **Voxels.** The points are binned on a world-anchored grid of edge ``voxel_size``; a voxel holds
   the mean of its points and the mean of their normals (normals are estimated on the voxel
   centroids, oriented towards the viewpoint, when the cloud has none).
2. **Adjacency.** Two voxels are adjacent when their centroids lie within ``sqrt(3) voxel_size``
   (the 26-neighbourhood of a grid cell).
3. **Seeds.** A coarser grid of edge ``seed_size``; in each occupied seed cell, the voxel nearest the
   mean of the cell's voxels. A seed with fewer voxels within ``seed_size / 2`` than PCL's noise
   bound (5 % of the voxels that fill that sphere) sits on isolated noise and is dropped.
4. **Flow-constrained growth.** Supervoxels grow from their seeds across voxel adjacency only (so
   they never jump a gap between surfaces), ring by ring, for ``1.8 seed_size / voxel_size`` rounds.
   In each round the voxels that joined a supervoxel in the previous round offer it to their
   neighbours; a neighbour joins (or moves from another supervoxel) when its distance
   ``D = spatial_importance * |x - c| / seed_size + normal_importance * (1 - n . n_c)`` to that
   supervoxel's centre ``(c, n_c)`` is the smallest on offer and beats the distance to its current
   owner; centres are then updated.
5. **Refinement.** ``refine_iterations`` times: reseed each supervoxel at its voxel nearest its
   centroid and regrow (PCL's ``refineSupervoxels``).

Choices that differ from PCL, each because gxprob's clouds have no colour and oriented normals:
the distance has no colour term, and the normal term uses the signed cosine ``1 - n . n_c``, not
``1 - |n . n_c|``, so the two opposite faces of a thin object never share a supervoxel.

Failure policy: malformed input raises a typed error; a cloud too sparse for any seed is a result,
an empty :class:`Supervoxels` whose ``reason`` says why.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from gxprob._validate import positive_number
from gxprob.errors import ValidationError
from gxprob.geometry.pointcloud import PointCloud

__all__ = ["Supervoxels", "supervoxels"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
logger = logging.getLogger(__name__)

_MIN_NORMAL_POINTS = 3  # open3d's PCA normal needs three points
_SEED_NOISE_FRACTION = 0.05  # PCL: a seed needs 5 % of the voxels that fill its search sphere
_GROWTH_DEPTH = 1.8  # PCL: growth rounds = 1.8 seed_resolution / voxel_resolution


@dataclass(frozen=True, eq=False)
class Supervoxels:
    """Supervoxels of a cloud.

    Attributes
    ----------
    labels : (N,) int64
        Supervoxel of each input point, -1 for points no supervoxel reached (isolated noise).
    centroids : (K, 3) float64
        Mean position of each supervoxel's points (m).
    normals : (K, 3) float64
        Unit mean normal of each supervoxel (its voxels' normals weighted by their point counts).
    sizes : (K,) int64
        Number of input points in each supervoxel.
    adjacency : (E, 2) int64
        Pairs ``i < j`` of supervoxels that touch (some voxel of ``i`` is adjacent to one of ``j``),
        sorted.
    voxel_points : (V, 3) float64
        Voxel centroids, the down-sampled cloud the growth ran on.
    voxel_normals : (V, 3) float64
        Unit voxel normals.
    voxel_labels : (V,) int64
        Supervoxel of each voxel, -1 where none.
    voxel_size, seed_size : float
        The two grid edges (m).
    reason : str
        Empty when ``K > 0``; otherwise why there is no supervoxel.
    """

    labels: IntArray
    centroids: FloatArray
    normals: FloatArray
    sizes: IntArray
    adjacency: IntArray
    voxel_points: FloatArray
    voxel_normals: FloatArray
    voxel_labels: IntArray
    voxel_size: float
    seed_size: float
    reason: str = ""

    def __len__(self) -> int:
        return int(self.centroids.shape[0])

    @property
    def is_empty(self) -> bool:
        return len(self) == 0

    def adjacency_lists(self) -> tuple[IntArray, IntArray]:
        """CSR form ``(indptr (K + 1,), indices)`` of the adjacency, each supervoxel listing itself
        first and then its neighbours."""
        k = len(self)
        a = self.adjacency
        src = np.concatenate([np.arange(k), a[:, 0], a[:, 1]])
        dst = np.concatenate([np.arange(k), a[:, 1], a[:, 0]])
        self_first = np.concatenate([np.zeros(k), np.ones(2 * len(a))])
        order = np.lexsort((dst, self_first, src))
        indptr = np.zeros(k + 1, dtype=np.int64)
        np.cumsum(np.bincount(src, minlength=k), out=indptr[1:])
        return indptr, dst[order].astype(np.int64)


def _empty(cloud: PointCloud, voxel_size: float, seed_size: float, reason: str) -> Supervoxels:
    logger.info("no supervoxels: %s", reason)
    z3, zi = np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    return Supervoxels(
        labels=np.full(len(cloud), -1, dtype=np.int64),
        centroids=z3,
        normals=z3,
        sizes=zi,
        adjacency=np.zeros((0, 2), dtype=np.int64),
        voxel_points=z3,
        voxel_normals=z3,
        voxel_labels=zi,
        voxel_size=voxel_size,
        seed_size=seed_size,
        reason=reason,
    )


def _cell_keys(pts: FloatArray, edge: float) -> IntArray:
    """One int64 key per grid cell of edge ``edge`` (m) holding each point (world-anchored grid)."""
    ijk = np.floor(pts / edge).astype(np.int64)
    ijk -= ijk.min(axis=0)
    dims = ijk.max(axis=0) + 1
    return (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]


def _voxelise(
    cloud: PointCloud, voxel_size: float
) -> tuple[FloatArray, FloatArray | None, IntArray, IntArray]:
    """Voxel centroids (V, 3), mean normals (V, 3) or None, the voxel of each point, point counts."""
    pts = cloud.points
    _, inverse, counts = np.unique(
        _cell_keys(pts, voxel_size), return_inverse=True, return_counts=True
    )
    centroids = np.stack([np.bincount(inverse, pts[:, k]) for k in range(3)], axis=1)
    centroids /= counts[:, None]
    if cloud.normals is None:
        return centroids, None, inverse, counts
    nrm = np.stack([np.bincount(inverse, cloud.normals[:, k]) for k in range(3)], axis=1)
    norm = np.linalg.norm(nrm, axis=1)
    bad = norm < 1e-6  # opposite normals cancelled: keep the normal of one of the voxel's points
    if np.any(bad):
        first = np.full(len(counts), -1, dtype=np.int64)
        first[inverse[::-1]] = np.arange(len(inverse))[::-1]
        nrm[bad] = cloud.normals[first[bad]]
        norm[bad] = 1.0
    return centroids, nrm / norm[:, None], inverse, counts


def _first_per_group(group: IntArray, key: FloatArray) -> IntArray:
    """Index of the row with the smallest ``key`` in each group (groups ``0 .. G - 1``)."""
    order = np.lexsort((key, group))
    g = group[order]
    return order[np.r_[True, g[1:] != g[:-1]]]


def _grow(
    seeds: IntArray,
    pos: FloatArray,
    nrm: FloatArray,
    weight: FloatArray,
    edges: tuple[IntArray, IntArray],
    rounds: int,
    ws: float,
    wn: float,
) -> IntArray:
    """Flow-constrained growth from ``seeds``; returns the label of each voxel (-1 unreached).

    Each round, the voxels that joined a supervoxel in the previous round offer it to their
    neighbours; a neighbour accepts the closest offer if it beats the distance to its current
    owner, measured when it joined (as PCL does). Centres are updated after every round.
    """
    src, dst = edges
    k = len(seeds)
    labels = np.full(len(pos), -1, dtype=np.int64)
    labels[seeds] = np.arange(k)
    owner_dist = np.full(len(pos), np.inf)
    owner_dist[seeds] = -np.inf  # a seed stays with its supervoxel
    c_pos, c_nrm = pos[seeds].copy(), nrm[seeds].copy()
    frontier = np.zeros(len(pos), dtype=bool)
    frontier[seeds] = True
    for _ in range(rounds):
        offer = frontier[src]
        s, t = src[offer], dst[offer]
        lab = labels[s]
        keep = lab != labels[t]
        t, lab = t[keep], lab[keep]
        if len(t) == 0:
            break
        spatial = np.linalg.norm(pos[t] - c_pos[lab], axis=1)
        d = ws * spatial + wn * (1.0 - np.einsum("ij,ij->i", nrm[t], c_nrm[lab]))
        better = d < owner_dist[t]
        if not np.any(better):
            break
        t, lab, d = t[better], lab[better], d[better]
        pick = _first_per_group(t, d)
        t, lab, d = t[pick], lab[pick], d[pick]
        labels[t], owner_dist[t] = lab, d
        frontier[:] = False
        frontier[t] = True
        own = labels >= 0
        w = weight[own]
        lab_own = labels[own]
        total = np.bincount(lab_own, w, minlength=k)
        alive = total > 0
        for axis in range(3):  # three coordinates, not a loop over points
            c_pos[alive, axis] = (
                np.bincount(lab_own, w * pos[own, axis], minlength=k)[alive] / total[alive]
            )
            c_nrm[alive, axis] = np.bincount(lab_own, w * nrm[own, axis], minlength=k)[alive]
        norm = np.linalg.norm(c_nrm[alive], axis=1, keepdims=True)
        c_nrm[alive] /= np.maximum(norm, 1e-12)
    return labels


def _checked_settings(
    cloud: object,
    voxel_size: float,
    seed_size: float,
    spatial_importance: float,
    normal_importance: float,
    refine_iterations: int,
    normal_radius: float | None,
) -> tuple[float, float, float, float, float]:
    """The settings of :func:`supervoxels` checked: ``(voxel_size, seed_size, spatial weight,
    normal weight, normal radius)``; a :class:`ValidationError` says what is wrong."""
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"supervoxels takes a PointCloud, got {type(cloud).__name__}")
    voxel_size = positive_number(voxel_size, "voxel_size (m)")
    seed_size = positive_number(seed_size, "seed_size (m)")
    ws = positive_number(spatial_importance, "spatial_importance")
    wn = positive_number(normal_importance, "normal_importance")
    if seed_size < 2.0 * voxel_size:
        raise ValidationError(
            f"seed_size ({seed_size} m) must be at least twice voxel_size ({voxel_size} m): a "
            "supervoxel spans several voxels"
        )
    if (
        isinstance(refine_iterations, bool)
        or not isinstance(refine_iterations, int | np.integer)
        or refine_iterations < 0
    ):
        raise ValidationError(
            f"refine_iterations must be an integer >= 0, got {refine_iterations!r}"
        )
    radius = (
        3.0 * voxel_size
        if normal_radius is None
        else positive_number(normal_radius, "normal_radius")
    )
    return voxel_size, seed_size, ws, wn, radius


def _seed_voxels(
    pos: FloatArray, tree: cKDTree, voxel_size: float, seed_size: float
) -> tuple[NDArray[np.int64], float]:
    """Seeds ``(S,)`` among the voxels at ``pos (V, 3)``: per occupied seed cell, the voxel nearest
    the mean of the cell's voxels, kept when at least the returned number of voxels lie within
    ``seed_size / 2`` of it (PCL's noise filter)."""
    _, cell = np.unique(_cell_keys(pos, seed_size), return_inverse=True)
    n_cells = int(cell.max()) + 1
    cell_mean = np.stack([np.bincount(cell, pos[:, k], minlength=n_cells) for k in range(3)], 1)
    cell_mean /= np.bincount(cell, minlength=n_cells)[:, None]
    seeds = _first_per_group(cell, np.linalg.norm(pos - cell_mean[cell], axis=1))
    search = seed_size / 2.0
    min_voxels = _SEED_NOISE_FRACTION * (4.0 / 3.0) * math.pi * search**3 / voxel_size**3
    support = tree.query_ball_point(pos[seeds], search, return_length=True)
    seeds = np.sort(seeds[support >= min_voxels])
    return seeds, min_voxels


def _reseed(
    labels: NDArray[np.int64], n_seeds: int, pos: FloatArray, weight: FloatArray
) -> NDArray[np.int64]:
    """New seeds ``(S',)``: the voxel nearest the weighted centre of each grown supervoxel of
    ``labels (V,)`` (``-1`` for unassigned voxels) among ``n_seeds``; empty ones are dropped."""
    own = labels >= 0
    lab = labels[own]
    k = n_seeds
    total = np.bincount(lab, weight[own], minlength=k)
    alive = total > 0
    centre = (
        np.stack([np.bincount(lab, weight[own] * pos[own, a], minlength=k) for a in range(3)], 1)[
            alive
        ]
        / total[alive, None]
    )
    relabel = np.full(k, -1, dtype=np.int64)
    relabel[alive] = np.arange(int(alive.sum()))
    lab = relabel[lab]
    idx = np.flatnonzero(own)
    seeds = idx[_first_per_group(lab, np.linalg.norm(pos[idx] - centre[lab], axis=1))]
    return seeds


def _result(
    cloud: PointCloud,
    labels: NDArray[np.int64],
    seeds: NDArray[np.int64],
    pos: FloatArray,
    nrm: FloatArray,
    point_voxel: NDArray[np.int64],
    counts: NDArray[np.int64],
    edges: tuple[NDArray[np.int64], NDArray[np.int64]],
    voxel_size: float,
    seed_size: float,
) -> Supervoxels:
    """The :class:`Supervoxels` of grown voxel ``labels (V,)``: compact labels, per-supervoxel
    sizes, centroids and mean normals (a seed voxel's normal where they cancel), adjacency."""
    used = np.unique(labels[labels >= 0])
    relabel = np.full(len(seeds), -1, dtype=np.int64)
    relabel[used] = np.arange(len(used))
    voxel_labels = np.where(labels >= 0, relabel[np.maximum(labels, 0)], -1)
    point_labels = voxel_labels[point_voxel]
    k = len(used)
    own = voxel_labels >= 0
    lab = voxel_labels[own]
    sizes = np.bincount(lab, counts[own], minlength=k).astype(np.int64)
    centroids = (
        np.stack([np.bincount(lab, counts[own] * pos[own, a], minlength=k) for a in range(3)], 1)
        / sizes[:, None]
    )
    normals = np.stack(
        [np.bincount(lab, counts[own] * nrm[own, a], minlength=k) for a in range(3)], 1
    )
    norm = np.linalg.norm(normals, axis=1)
    weak = norm < 1e-6  # the normals of a supervoxel cancelled: keep its seed voxel's normal
    if np.any(weak):
        normals[weak] = nrm[seeds[used[weak]]]
        norm[weak] = 1.0
    normals /= norm[:, None]
    a, b = voxel_labels[edges[0]], voxel_labels[edges[1]]
    touch = (a >= 0) & (b >= 0) & (a < b)
    adjacency = np.unique(np.stack([a[touch], b[touch]], axis=1), axis=0).reshape(-1, 2)
    logger.debug("supervoxels: %d points, %d voxels, %d supervoxels", len(cloud), len(pos), k)
    return Supervoxels(
        labels=point_labels,
        centroids=centroids,
        normals=normals,
        sizes=sizes,
        adjacency=adjacency.astype(np.int64),
        voxel_points=pos,
        voxel_normals=nrm,
        voxel_labels=voxel_labels,
        voxel_size=voxel_size,
        seed_size=seed_size,
        reason="",
    )


def supervoxels(
    cloud: PointCloud,
    voxel_size: float = 0.004,
    seed_size: float = 0.02,
    *,
    spatial_importance: float = 0.4,
    normal_importance: float = 1.0,
    refine_iterations: int = 2,
    normal_radius: float | None = None,
) -> Supervoxels:
    """Supervoxels of a cloud with their mean normals (VCCS-like; see the module docstring).

    Parameters
    ----------
    cloud : PointCloud
        World-frame points. Normals, if present, must point out of the surface (towards the
        sensor, as :meth:`PointCloud.estimate_normals` orients them); without normals the cloud
        needs a viewpoint, and normals are estimated on the voxel centroids.
    voxel_size : float
        Edge of the voxel grid (m).
    seed_size : float
        Spacing of the seeds (m), at least twice ``voxel_size``: the typical supervoxel diameter.
    spatial_importance, normal_importance : float
        Weights of the spatial and normal terms of the growth distance (PCL's defaults 0.4, 1.0).
    refine_iterations : int
        Reseed-and-regrow iterations after the first growth (PCL's default 2).
    normal_radius : float, optional
        Neighbourhood radius (m) of normal estimation on the voxels; ``3 voxel_size`` by default.

    Returns
    -------
    Supervoxels
        Empty, with ``reason`` set, when the cloud is too sparse for a single seed.

    Raises
    ------
    ValidationError
        Not a PointCloud, or a non-positive size, or ``seed_size < 2 voxel_size``.
    CloudError
        No normals and no viewpoint to orient estimated ones (from :meth:`estimate_normals`).
    """
    voxel_size, seed_size, ws, wn, radius = _checked_settings(
        cloud,
        voxel_size,
        seed_size,
        spatial_importance,
        normal_importance,
        refine_iterations,
        normal_radius,
    )
    if len(cloud) < _MIN_NORMAL_POINTS:
        return _empty(
            cloud, voxel_size, seed_size,
            f"the cloud has {len(cloud)} points, too sparse for supervoxels (at least "
            f"{_MIN_NORMAL_POINTS} needed); capture a closer or denser view",
        )  # fmt: skip
    pos, nrm, point_voxel, counts = _voxelise(cloud, voxel_size)
    if len(pos) < _MIN_NORMAL_POINTS:
        return _empty(
            cloud, voxel_size, seed_size,
            f"the cloud fills only {len(pos)} voxels of {voxel_size} m, too sparse for "
            "supervoxels; capture a closer view or lower voxel_size",
        )  # fmt: skip
    if nrm is None:
        vox_cloud = PointCloud(pos, viewpoint=cloud.viewpoint)
        nrm = np.asarray(vox_cloud.estimate_normals(radius=radius, max_nn=30).normals)

    tree = cKDTree(pos)
    pairs = tree.query_pairs(math.sqrt(3.0) * voxel_size * (1.0 + 1e-9), output_type="ndarray")
    edges = (
        np.concatenate([pairs[:, 0], pairs[:, 1]]).astype(np.int64),
        np.concatenate([pairs[:, 1], pairs[:, 0]]).astype(np.int64),
    )

    seeds, min_voxels = _seed_voxels(pos, tree, voxel_size, seed_size)
    search = seed_size / 2.0
    if len(seeds) == 0:
        return _empty(
            cloud, voxel_size, seed_size,
            f"no supervoxel seed: no voxel has {math.ceil(min_voxels)} voxels within "
            f"{search:.3g} m ({len(cloud)} points in {len(pos)} voxels); the cloud is too "
            "sparse for supervoxels: capture a closer or denser view, or lower seed_size",
        )  # fmt: skip

    rounds = max(1, math.ceil(_GROWTH_DEPTH * seed_size / voxel_size))
    weight = counts.astype(np.float64)
    labels = _grow(seeds, pos, nrm, weight, edges, rounds, ws / seed_size, wn)
    for _ in range(int(refine_iterations)):
        seeds = _reseed(labels, len(seeds), pos, weight)
        labels = _grow(seeds, pos, nrm, weight, edges, rounds, ws / seed_size, wn)

    return _result(
        cloud, labels, seeds, pos, nrm, point_voxel, counts, edges, voxel_size, seed_size
    )
