"""From graspable ellipses to regions (the graspability paper, sec. 4, eq. 10-16).

Each graspable ellipse is assigned to the closest ellipse cluster; where ellipses overlap, only the
one with the highest confidence ``p(C_e | e)`` survives (eq. 10-11); adjacent ellipses of one
cluster merge into a region; a region's grasp probability is its cluster's ``p(g | c)``,
the cluster mean's robustness marginalised over the six movement directions (eq. 12-16); the
middle ellipse of a region gives the gripper pose.

Choices (the paper leaves them open):

- **Distance of eq. (11)** is Euclidean in feature space (:data:`.features.FEATURE_NAMES`), after
  dividing each feature by ``scale`` when given (the standardisation a trained model uses).
- **Overlap.** Two ellipses overlap when their grasp volumes intersect: each ellipse swept
  ``+- half_thickness`` (half the finger width) along its plane normal, the space the finger pads
  sweep. Tested on a polar grid of points of each volume (its mid-plane and both faces) against the
  other volume.
- **Overlap removal** keeps, greedily by decreasing confidence, each ellipse that overlaps no kept
  one (ties to the lower index); computed in parallel rounds (every ellipse that beats all its
  undecided overlapping neighbours is kept at once), which gives the same result as the
  sequential greedy pass.
- **Adjacent** ellipses: centres within ``link_distance`` (m). Regions are the connected components
  of adjacency among ellipses of one cluster.
- **Middle ellipse** of a region: the medoid of its centres (least summed distance to the others),
  the ellipse farthest inside the region rather than on its boundary.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.special import log_softmax

from gxprob.decomposition.ellipses import Ellipses
from gxprob.decomposition.features import ROBUSTNESS_COLUMNS
from gxprob.decomposition.robustness import DIRECTIONS
from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.models.ellipse_robustness import marginal_over_directions

__all__ = [
    "assign_clusters",
    "class_posterior",
    "cluster_grasp_probability",
    "ellipse_membership",
    "merge_regions",
    "middle_ellipses",
    "overlap_matrix",
    "remove_overlaps",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _matrix(x: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2:
        raise ShapeError(f"expected {name} of shape (rows, features), actual shape = {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValidationError(f"{name} must be finite")
    return a


def class_posterior(
    features: ArrayLike, means: ArrayLike, scale: ArrayLike | None = None, *, log: bool = False
) -> FloatArray:
    """Eq. (11): ``p(C_e | e) = exp(-||e - mu_C||) / sum_C' exp(-||e - mu_C'||)``.

    Parameters
    ----------
    features : (M, F) array_like
        Ellipse feature vectors.
    means : (C, F) array_like
        Cluster means ``mu_C``.
    scale : (F,) array_like, optional
        Positive per-feature scale the distance is measured in (``(e - mu) / scale``).
    log : bool
        Return ``log p(C_e | e)`` instead (computed in log space either way).

    Returns
    -------
    (M, C) float64
        Rows sum to 1 (log-sum-exp 0 with ``log``).
    """
    e, mu = _matrix(features, "features"), _matrix(means, "means")
    if e.shape[1] != mu.shape[1] or len(mu) == 0:
        raise ShapeError(
            f"features {e.shape} and cluster means {mu.shape} must share the feature dimension, "
            "with at least one cluster"
        )
    if scale is not None:
        s = np.asarray(scale, dtype=np.float64)
        if s.shape != (e.shape[1],) or not np.all(np.isfinite(s)) or np.any(s <= 0.0):
            raise ValidationError(f"scale must be {e.shape[1]} positive numbers, got {s.shape}")
        e, mu = e / s, mu / s
    dist = np.linalg.norm(e[:, None, :] - mu[None, :, :], axis=2)
    lp = log_softmax(-dist, axis=1)
    return lp if log else np.exp(lp)


def assign_clusters(
    features: ArrayLike, means: ArrayLike, scale: ArrayLike | None = None
) -> tuple[IntArray, FloatArray]:
    """Assign each ellipse to its closest cluster and give the confidence ``p(C_e | e)``.

    The closest mean is the argmax of eq. (11), whose value is the confidence eq. (10) maximises.

    Returns
    -------
    cluster : (M,) int64
    confidence : (M,) float64
    """
    p = class_posterior(features, means, scale)
    cluster = np.argmax(p, axis=1).astype(np.int64)
    return cluster, p[np.arange(len(p)), cluster]


def _volume_samples(
    ellipses: Ellipses, half_thickness: float, rings: int, spokes: int
) -> FloatArray:
    """Points ``(M, Q, 3)`` on a polar grid of each grasp volume: centre, rings x spokes, 3 layers."""
    r = np.arange(1, rings + 1) / rings
    t = 2.0 * math.pi * np.arange(spokes) / spokes
    cu = np.concatenate([[0.0], (r[:, None] * np.cos(t)[None]).ravel()])
    cv = np.concatenate([[0.0], (r[:, None] * np.sin(t)[None]).ravel()])
    layers = np.array([-half_thickness, 0.0, half_thickness])
    u, v, w = ellipses.axes[:, 0], ellipses.axes[:, 1], ellipses.axes[:, 2]
    disc = (ellipses.a[:, None] * cu[None])[..., None] * u[:, None] + (
        ellipses.b[:, None] * cv[None]
    )[..., None] * v[:, None]  # (M, D, 3)
    pts = disc[:, None] + layers[None, :, None, None] * w[:, None, None]
    return (ellipses.centre[:, None, None] + pts).reshape(len(ellipses), -1, 3)


def ellipse_membership(
    points: ArrayLike, ellipses: Ellipses, half_thickness: float
) -> sparse.csr_matrix:
    """Which points lie in which ellipse's grasp volume (the ellipse swept ``+- half_thickness``
    along its plane normal, the space between the finger pads).

    Returns
    -------
    scipy.sparse.csr_matrix, (N, M) bool
    """
    pts = PointCloud(points).points if not isinstance(points, PointCloud) else points.points
    m = len(ellipses)
    if m == 0 or len(pts) == 0:
        return sparse.csr_matrix((len(pts), m), dtype=bool)
    reach = np.sqrt(np.maximum(ellipses.a, ellipses.b) ** 2 + half_thickness**2)
    near = cKDTree(ellipses.centre).sparse_distance_matrix(
        cKDTree(pts), float(reach.max()), output_type="ndarray"
    )
    e, q = near["i"].astype(np.int64), near["j"].astype(np.int64)
    rel = pts[q] - ellipses.centre[e]
    loc = np.einsum("lk,ljk->lj", rel, ellipses.axes[e])
    inside = (np.abs(loc[:, 2]) <= half_thickness) & (
        (loc[:, 0] / ellipses.a[e]) ** 2 + (loc[:, 1] / ellipses.b[e]) ** 2 <= 1.0
    )
    return sparse.csr_matrix(
        (np.ones(int(inside.sum()), dtype=bool), (q[inside], e[inside])), shape=(len(pts), m)
    )


def overlap_matrix(
    ellipses: Ellipses,
    half_thickness: float,
    *,
    rings: int = 3,
    spokes: int = 16,
) -> sparse.csr_matrix:
    """Symmetric ``(M, M)`` boolean matrix: which ellipses' grasp volumes intersect (no diagonal).

    Parameters
    ----------
    ellipses : Ellipses
    half_thickness : float
        Half the thickness of a grasp volume along the plane normal (m).
    rings, spokes : int
        Resolution of the polar test grid.
    """
    if not isinstance(ellipses, Ellipses):
        raise ValidationError(f"overlap_matrix takes Ellipses, got {type(ellipses).__name__}")
    if not (math.isfinite(half_thickness) and half_thickness >= 0.0):
        raise ValidationError(f"half_thickness must be >= 0 (m), got {half_thickness!r}")
    m = len(ellipses)
    if m < 2:
        return sparse.csr_matrix((m, m), dtype=bool)
    extent = np.sqrt(np.maximum(ellipses.a, ellipses.b) ** 2 + half_thickness**2)
    cand = cKDTree(ellipses.centre).query_pairs(2.0 * float(extent.max()), output_type="ndarray")
    if len(cand):
        d = np.linalg.norm(ellipses.centre[cand[:, 0]] - ellipses.centre[cand[:, 1]], axis=1)
        cand = cand[d <= extent[cand[:, 0]] + extent[cand[:, 1]]]
    if len(cand) == 0:
        return sparse.csr_matrix((m, m), dtype=bool)
    samples = _volume_samples(ellipses, half_thickness, rings, spokes)  # (M, Q, 3)

    def inside(src: IntArray, dst: IntArray) -> NDArray[np.bool_]:
        rel = samples[src] - ellipses.centre[dst][:, None]  # (K, Q, 3)
        loc = np.einsum("kqj,kij->kqi", rel, ellipses.axes[dst])
        ok = (np.abs(loc[..., 2]) <= half_thickness * (1.0 + 1e-9)) & (
            (loc[..., 0] / ellipses.a[dst][:, None]) ** 2
            + (loc[..., 1] / ellipses.b[dst][:, None]) ** 2
            <= 1.0 + 1e-9
        )
        return ok.any(axis=1)

    i, j = cand[:, 0].astype(np.int64), cand[:, 1].astype(np.int64)
    hit = inside(i, j) | inside(j, i)
    i, j = i[hit], j[hit]
    data = np.ones(2 * len(i), dtype=bool)
    return sparse.csr_matrix((data, (np.r_[i, j], np.r_[j, i])), shape=(m, m))


def remove_overlaps(
    overlap: ArrayLike | sparse.spmatrix, confidence: ArrayLike
) -> NDArray[np.bool_]:
    """Eq. (10) over overlapping ellipses: of each set of overlapping ellipses keep the most
    confident (greedy by decreasing confidence, ties to the lower index).

    Parameters
    ----------
    overlap : (M, M) bool array_like or sparse matrix
        Symmetric overlap matrix (:func:`overlap_matrix`); the diagonal is ignored.
    confidence : (M,) array_like
        ``p(C_e | e)`` of each ellipse.

    Returns
    -------
    (M,) bool
        The ellipses kept.
    """
    conf = np.asarray(confidence, dtype=np.float64).reshape(-1)
    m = len(conf)
    adj = sparse.csr_matrix(overlap, dtype=bool)
    if adj.shape != (m, m):
        raise ShapeError(
            f"overlap must be ({m}, {m}) for {m} confidences, actual shape = {adj.shape}"
        )
    if not np.all(np.isfinite(conf)):
        raise ValidationError("confidence must be finite")
    coo = sparse.triu(adj + adj.T, k=1).tocoo()
    i, j = coo.row.astype(np.int64), coo.col.astype(np.int64)
    # rank: 0 = most confident; ties to the lower index
    rank = np.empty(m, dtype=np.int64)
    rank[np.lexsort((np.arange(m), -conf))] = np.arange(m)
    state = np.zeros(m, dtype=np.int8)  # 0 undecided, 1 kept, -1 removed
    while np.any(state == 0):  # rounds of the parallel greedy pass, each vectorised over edges
        und = state == 0
        live = und[i] & und[j]
        better = np.zeros(m, dtype=bool)  # undecided with an undecided, more confident neighbour
        better[np.where(rank[i] > rank[j], i, j)[live]] = True
        winners = und & ~better
        state[winners] = 1
        hit = np.zeros(m, dtype=bool)
        hit[j[winners[i]]] = True
        hit[i[winners[j]]] = True
        state[hit & (state == 0)] = -1
    return state == 1


def merge_regions(centres: ArrayLike, cluster: ArrayLike, link_distance: float) -> IntArray:
    """Merge adjacent ellipses of one cluster into regions.

    Parameters
    ----------
    centres : (M, 3) array_like
        Ellipse centres (m).
    cluster : (M,) array_like of int
        Cluster of each ellipse.
    link_distance : float
        Centres at most this far apart (m) are adjacent.

    Returns
    -------
    (M,) int64
        Region of each ellipse, ``0 .. R - 1``, numbered by first appearance.
    """
    c = _matrix(centres, "centres")
    lab = np.asarray(cluster).reshape(-1)
    if c.shape[1] != 3 or len(lab) != len(c) or not np.issubdtype(lab.dtype, np.integer):
        raise ShapeError(
            f"expected centres (M, 3) and integer clusters (M,), got {c.shape} and {lab.shape}"
        )
    if not (math.isfinite(link_distance) and link_distance > 0.0):
        raise ValidationError(
            f"link_distance must be a positive distance (m), got {link_distance!r}"
        )
    m = len(c)
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    pairs = cKDTree(c).query_pairs(float(link_distance), output_type="ndarray")
    if len(pairs):
        pairs = pairs[lab[pairs[:, 0]] == lab[pairs[:, 1]]]
    graph = sparse.csr_matrix(
        (np.ones(len(pairs), dtype=bool), (pairs[:, 0], pairs[:, 1])), shape=(m, m)
    )
    _, comp = connected_components(graph, directed=False)
    _, first = np.unique(comp, return_index=True)
    renumber = np.empty(len(first), dtype=np.int64)
    renumber[np.argsort(np.argsort(first))] = np.arange(len(first))
    return renumber[comp]


def middle_ellipses(centres: ArrayLike, region: ArrayLike) -> IntArray:
    """The middle ellipse of each region: the medoid of its centres.

    Parameters
    ----------
    centres : (M, 3) array_like
    region : (M,) array_like of int
        Region of each ellipse, ``0 .. R - 1`` (:func:`merge_regions`).

    Returns
    -------
    (R,) int64
        Row of the middle ellipse of each region (ties: the lower row).
    """
    c = _matrix(centres, "centres")
    reg = np.asarray(region, dtype=np.int64).reshape(-1)
    if len(reg) != len(c):
        raise ShapeError(f"region {reg.shape} must label each of the {len(c)} centres")
    if len(c) == 0:
        return np.zeros(0, dtype=np.int64)
    n_regions = int(reg.max()) + 1
    order = np.argsort(reg, kind="stable")
    r_sorted = reg[order]
    # summed distance to the other centres of the same region: within-region pairs only
    starts = np.searchsorted(r_sorted, np.arange(n_regions))
    sizes = np.bincount(reg, minlength=n_regions)
    p = np.repeat(order, sizes[reg[order]])
    offs = np.arange(len(p)) - np.repeat(
        np.cumsum(sizes[r_sorted]) - sizes[r_sorted], sizes[r_sorted]
    )
    q = order[starts[reg[p]] + offs]
    total = np.bincount(p, np.linalg.norm(c[p] - c[q], axis=1), minlength=len(c))
    key = np.lexsort((np.arange(len(c)), total, reg))
    first = np.r_[True, reg[key][1:] != reg[key][:-1]]
    return key[first]


def cluster_grasp_probability(
    p_direction: ArrayLike, direction_weights: ArrayLike | None = None
) -> FloatArray:
    """Eq. (12)-(16): ``p(g | c) = sum_i p(g | m_i, c) p(m_i | c)``.

    Eq. (12) marginalises the directions out of ``p(g, m_i | c)``; eq. (13)-(14) expand it as
    ``p(g | m_i, c) p(m_i, c) / p(c)``, which eq. (15) writes with ``p(m_i | c)``, uniform ``1 / M``
    with ``M = 6`` (the paper).

    Parameters
    ----------
    p_direction : (..., 6) or (..., F) array_like
        ``p(g | m_i, c)`` of each cluster (the robustness columns of its mean ``mu_c``), or whole
        cluster means in the layout of :data:`.features.FEATURE_NAMES`, from which those columns
        are taken.
    direction_weights : (6,) array_like, optional
        ``p(m_i | c)``; uniform by default.

    Returns
    -------
    (...,) float64
    """
    p = np.asarray(p_direction, dtype=np.float64)
    n_dir = len(DIRECTIONS)
    if p.ndim >= 1 and p.shape[-1] == ROBUSTNESS_COLUMNS.stop:
        p = p[..., ROBUSTNESS_COLUMNS]
    if p.ndim == 0 or p.shape[-1] != n_dir:
        raise ShapeError(
            f"expected p(g | m_i, c) of shape (..., {n_dir}) or cluster means of shape "
            f"(..., {ROBUSTNESS_COLUMNS.stop}), actual shape = {p.shape}"
        )
    return marginal_over_directions(p, direction_weights)
