"""Grasp ellipses through contact pairs (the graspability paper, sec. 3-4, eq. 8-9) and their feature layout.

For a contact pair ``c1, c2`` the candidate planes all contain the contact axis ``u`` (they are
turned about it in ``n_planes`` steps over [0, pi)). In each plane, the cross-section of the cloud
is fitted with the minimal ellipse that does not penetrate it; eq. (9) scores each candidate from
the elevation prior ``p(phi | g)`` and the size of the ellipse, and eq. (8) keeps the best plane.

Choices (the paper leaves them open), each a documented convention:

- **Cross-section.** The points within ``thickness`` of the plane (by default the median spacing of
  the cloud), between the contacts along ``u`` (``|u| <= |c1 - c2| / 2 + thickness``: beyond them
  is where the fingers are) and within the finger length of the centre along ``v`` (what lies
  farther is not between the fingers).
- **Minimal ellipse.** Centred at the contacts' midpoint with one principal axis along ``u`` ("one
  of the principal axes is determined by the contact points") and the other along ``v`` in the
  plane: the smallest-area such ellipse that encloses the cross-section and the contacts, so the
  gripper, outside it, does not penetrate the region. Its semi-axes are ``a`` (along ``u``,
  ``>= |c1 - c2| / 2``) and ``b`` (along ``v``): a circle of radius r gives ``a = b = r``, a
  rectangle of half-sides ``p, q`` gives ``a = sqrt(2) p``, ``b = sqrt(2) q`` (through its
  corners). The area is found by a golden-section search on a concave reformulation
  (:func:`~.enclosing.minimal_ellipse`).
- **r_e of eq. (9)** is ``b``, the axis the fit estimates (``a`` is fixed by the contacts up to the
  section's extent); ``min_r`` and ``max_r`` range over the valid planes of the same pair, and when
  they coincide the size term is 1.
- **Elevation phi** of a plane is its angle to the horizontal plane (:mod:`.elevation`); the prior
  ``p(phi | g)`` is an :class:`~.elevation.ElevationPrior`, its bin probabilities, or any callable,
  so the one learned from trials plugs in.
- **Approach side.** The second axis ``v`` (the ``n`` of eq. 18) points to where the gripper comes
  from. The object rests on a support below it, so when ``v`` leans more than 10 degrees off the
  horizontal it points up (the gripper comes from above, never through the support). A horizontal
  ``v`` points towards the viewpoint when one is known (the camera saw free space there), else away
  from the cloud's centroid (upwards-leaning on a tie).

The feature vector of an ellipse (for clustering and the SVM) is laid out in :mod:`.features`;
:func:`~.candidates.candidate_ellipses` runs supervoxels, contact pairs and this fit on a cloud.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from gxprob._compat import moved_names
from gxprob.decomposition.contact_pairs import ALPHA, ContactPairs
from gxprob.decomposition.elevation import UP, PriorLike, plane_elevation, prior_values
from gxprob.decomposition.enclosing import minimal_ellipse
from gxprob.errors import DegenerateGeometryError, ShapeError, ValidationError
from gxprob.geometry.pointcloud import PointCloud

__all__ = [
    "Ellipses",
    "best_per_pair",
    "empty_ellipses",
    "fit_ellipses",
    "fit_score",
    "minimal_ellipse",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
logger = logging.getLogger(__name__)

_HORIZONTAL = math.sin(math.radians(10.0))  # |v . up| below this: v counts as horizontal


def fit_score(p_phi: ArrayLike, r: ArrayLike, alpha: float = ALPHA) -> FloatArray:
    """Eq. (9): ``fit(e) = alpha p(phi|g) + (1 - alpha) (1 - (r_e - min_r) / (max_r - min_r))``.

    ``min_r`` and ``max_r`` run over the last axis (the candidate ellipses of one contact pair),
    ignoring NaN entries of ``r`` (invalid candidates, whose fit is NaN). When ``max_r = min_r`` the
    size term is 1. Eq. (8) is ``argmax`` of the result over the last axis.

    Parameters
    ----------
    p_phi : (..., P) array_like
        Elevation prior of each candidate.
    r : (..., P) array_like
        Estimated semi-axis ``r_e`` of each candidate (m), NaN where invalid.
    alpha : float
        Weight in [0, 1].

    Returns
    -------
    (..., P) float64
    """
    if isinstance(alpha, bool) or not (0.0 <= float(alpha) <= 1.0):
        raise ValidationError(f"alpha must be a number in [0, 1], got {alpha!r}")
    p = np.asarray(p_phi, dtype=np.float64)
    re = np.asarray(r, dtype=np.float64)
    if p.shape != re.shape or re.ndim == 0:
        raise ShapeError(f"p_phi and r must share a shape (..., P), got {p.shape} and {re.shape}")
    valid = np.isfinite(re)
    lo = np.min(np.where(valid, re, np.inf), axis=-1, keepdims=True)
    hi = np.max(np.where(valid, re, -np.inf), axis=-1, keepdims=True)
    span = hi - lo
    size = np.where(span > 0.0, 1.0 - (re - lo) / np.where(span > 0.0, span, 1.0), 1.0)
    return np.where(valid, alpha * p + (1.0 - alpha) * size, np.nan)


# -- ellipses -------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Ellipses:
    """Fitted grasp ellipses, one per contact pair that has a valid cross-section.

    Attributes
    ----------
    pair : (M,) int64
        Row of the :class:`ContactPairs` each ellipse was fitted to.
    contacts : (M, 2, 3) float64
        ``c1, c2`` (m).
    centre : (M, 3) float64
        Midpoint of the contacts, the ellipse centre (m).
    axes : (M, 3, 3) float64
        Rows ``u`` (closing axis, ``(c1 - c2) / |c1 - c2|``, eq. 17), ``v`` (second principal axis,
        the ``n`` of eq. 18, pointing to the gripper's side) and ``w = u x v`` (plane normal).
    a, b : (M,) float64
        Semi-axes along ``u`` and ``v`` (m).
    half_span : (M,) float64
        Half the section's extent along ``u`` (at least half the contact distance, m).
    elevation : (M,) float64
        ``phi`` of the plane (rad).
    fit : (M,) float64
        Eq. (9) of the chosen plane.
    n_points : (M,) int64
        Cloud points in the cross-section.
    reason : str
        Empty when ``M > 0``; otherwise why no ellipse was fitted.
    """

    pair: IntArray
    contacts: FloatArray
    centre: FloatArray
    axes: FloatArray
    a: FloatArray
    b: FloatArray
    half_span: FloatArray
    elevation: FloatArray
    fit: FloatArray
    n_points: IntArray
    reason: str = ""

    def __len__(self) -> int:
        return int(self.pair.shape[0])

    @property
    def is_empty(self) -> bool:
        return len(self) == 0

    @property
    def area(self) -> FloatArray:
        """(M,) ``pi a b`` (m^2)."""
        return math.pi * self.a * self.b

    def select(self, keep: ArrayLike) -> Ellipses:
        """The ellipses in ``keep`` (a boolean mask (M,) or integer indices)."""
        k = np.asarray(keep)
        return Ellipses(
            self.pair[k], self.contacts[k], self.centre[k], self.axes[k], self.a[k], self.b[k],
            self.half_span[k], self.elevation[k], self.fit[k], self.n_points[k], self.reason,
        )  # fmt: skip


def empty_ellipses(reason: str) -> Ellipses:
    """No ellipses, saying why."""
    logger.info("no ellipses: %s", reason)
    z, zi = np.zeros(0), np.zeros(0, dtype=np.int64)
    return Ellipses(zi, np.zeros((0, 2, 3)), np.zeros((0, 3)), np.zeros((0, 3, 3)),
                    z, z, z, z, z, zi, reason)  # fmt: skip


def _plane_bases(u: FloatArray, up: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors ``e1, e2`` orthogonal to each unit ``u`` (M, 3); ``e1`` horizontal."""
    e1 = np.cross(u, up)
    norm = np.linalg.norm(e1, axis=1)
    vertical = norm < 1e-6
    e1[vertical] = np.cross(u[vertical], [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(u, e1)


def fit_ellipses(
    cloud: PointCloud | ArrayLike,
    pairs: ContactPairs,
    *,
    elevation_prior: PriorLike = None,
    alpha: float = ALPHA,
    n_planes: int = 12,
    thickness: float | None = None,
    reach: float,
    min_points: int = 5,
    viewpoint: ArrayLike | None = None,
    up: ArrayLike = UP,
    all_planes: bool = False,
) -> Ellipses:
    """Fit the best grasp ellipse through each contact pair, eq. (8)-(9).

    Parameters
    ----------
    cloud : PointCloud or (N, 3) array_like
        The points the cross-sections are cut from (the voxelised cloud is enough:
        :attr:`Supervoxels.voxel_points`).
    pairs : ContactPairs
    elevation_prior : ElevationPrior, callable, (B,) array_like or None
        ``p(phi | g)``: an :class:`ElevationPrior`, its bin probabilities, or a function from
        elevations (rad, any shape) to probabilities of the same shape. None: uniform.
    alpha : float
        Weight of eq. (9).
    n_planes : int
        Candidate planes per pair, turned about the contact axis in steps of ``pi / n_planes``.
    thickness : float, optional
        Half-thickness of the cross-section slab (m); the median nearest-neighbour spacing of the
        cloud by default.
    reach : float
        Extent of the section along ``v`` on each side of the centre (m): the finger length.
    min_points : int
        Fewest section points for a valid candidate.
    viewpoint : (3,) array_like, optional
        Sensor position, the gripper's side (``cloud.viewpoint`` by default).
    up : (3,) array_like
        World up (against gravity).
    all_planes : bool
        Return every valid candidate plane of every pair (pair-major, planes in turning order)
        with its eq. (9) score instead of eq. (8)'s argmax, so that a caller can take the argmax
        over the planes the hand can reach (:func:`best_per_pair`).

    Returns
    -------
    Ellipses
        In the order of ``pairs``; empty with a ``reason`` when no pair has a valid section.
    """
    pts, viewpoint = _fit_inputs(cloud, pairs, viewpoint, n_planes, min_points, reach)
    if pairs.is_empty or len(pts) < min_points:
        return empty_ellipses(
            f"no contact pairs ({pairs.reason})"
            if pairs.is_empty
            else f"the cloud has {len(pts)} points, fewer than min_points = {min_points}"
        )
    tree = cKDTree(pts)
    h = _slab_thickness(tree, pts, thickness)
    up_v = np.asarray(up, dtype=np.float64)
    up_v = up_v / np.linalg.norm(up_v)
    centre, half, (u, e1, e2), (cos, sin), (w, v) = _candidate_planes(pairs, up_v, n_planes)
    m = len(pairs)
    counts, a, b, span = _sections(
        pts, tree, centre, half, (u, e1, e2), (cos, sin), h=h, reach=reach
    )
    valid = counts >= min_points
    phi = plane_elevation(w.reshape(-1, 3), up_v).reshape(m, n_planes)
    fit = fit_score(prior_values(elevation_prior, phi), np.where(valid, b, np.nan), alpha)
    ok = valid.any(axis=1)
    if not np.any(ok):
        return empty_ellipses(_too_sparse(min_points, h, n_planes))
    rows, best = np.nonzero(valid) if all_planes else _best_planes(ok, fit)
    cb = centre[rows]
    axes = _section_axes(u[rows], v[rows, best], cb, viewpoint, pts, h, up_v)
    logger.debug("ellipses: %d of %d pairs fitted", len(rows), m)
    table = {"a": a, "b": b, "half_span": span, "elevation": phi, "fit": fit, "n_points": counts}
    return _chosen(pairs, rows, best, cb, axes, table)


def _chosen(
    pairs: ContactPairs,
    rows: IntArray,
    best: IntArray,
    centre: FloatArray,
    axes: FloatArray,
    table: dict[str, NDArray[np.generic]],
) -> Ellipses:
    """The ellipses of plane ``best`` of pair ``rows``, from (M, P) tables of their parameters."""
    return Ellipses(
        pair=rows.astype(np.int64), contacts=pairs.points[rows].copy(), centre=centre,
        axes=axes, **{k: x[rows, best] for k, x in table.items() if k != "n_points"},
        n_points=table["n_points"][rows, best].astype(np.int64), reason="",
    )  # fmt: skip


def _too_sparse(min_points: int, h: float, n_planes: int) -> str:
    return (
        f"no contact pair has a cross-section of {min_points} points or more within "
        f"{h:.3g} m of any of its {n_planes} candidate planes; the cloud is too sparse "
        "between the contacts"
    )


def _best_planes(ok: NDArray[np.bool_], fit: FloatArray) -> tuple[IntArray, IntArray]:
    """Eq. (8): the rows of the pairs with a valid plane and the column of each one's best."""
    rows = np.flatnonzero(ok)
    return rows, np.nanargmax(fit[rows], axis=1)


def _fit_inputs(
    cloud: PointCloud | ArrayLike,
    pairs: ContactPairs,
    viewpoint: ArrayLike | None,
    n_planes: int,
    min_points: int,
    reach: float,
) -> tuple[FloatArray, ArrayLike | None]:
    """The points (N, 3) of :func:`fit_ellipses` and its viewpoint, after checking its options."""
    if not isinstance(pairs, ContactPairs):
        raise ValidationError(f"fit_ellipses takes ContactPairs, got {type(pairs).__name__}")
    if isinstance(cloud, PointCloud):
        pts = cloud.points
        viewpoint = cloud.viewpoint if viewpoint is None else viewpoint
    else:
        pts = PointCloud(cloud).points
    for name, val in (("n_planes", n_planes), ("min_points", min_points)):
        if isinstance(val, bool) or not isinstance(val, int | np.integer) or val < 1:
            raise ValidationError(f"{name} must be a positive integer, got {val!r}")
    if not (isinstance(reach, int | float) and math.isfinite(reach) and reach > 0):
        raise ValidationError(f"reach must be a positive distance in metres, got {reach!r}")
    return pts, viewpoint


def _candidate_planes(
    pairs: ContactPairs, up_v: FloatArray, n_planes: int
) -> tuple[
    FloatArray,
    FloatArray,
    tuple[FloatArray, FloatArray, FloatArray],
    tuple[FloatArray, FloatArray],
    tuple[FloatArray, FloatArray],
]:
    """The planes through each contact axis (M pairs, P planes).

    Returns the centres (M, 3), half distances (M,) of the contacts, the frame ``u, e1, e2``
    (each (M, 3)), the planes' turns ``cos, sin`` (P,) and their normals ``w`` and in-plane axes
    ``v`` (each (M, P, 3)).
    """
    c1, c2 = pairs.points[:, 0], pairs.points[:, 1]
    centre = 0.5 * (c1 + c2)
    half = 0.5 * np.linalg.norm(c1 - c2, axis=1)
    if np.any(half < 1e-9):
        raise DegenerateGeometryError("a contact pair has coincident contacts: no contact axis")
    u = (c1 - c2) / (2.0 * half[:, None])
    e1, e2 = _plane_bases(u, up_v)
    psi = math.pi * np.arange(n_planes) / n_planes
    cos, sin = np.cos(psi), np.sin(psi)
    # plane k: normal w_k = cos e1 + sin e2, in-plane axis v_k = w_k x u = sin e1 - cos e2
    w = cos[None, :, None] * e1[:, None] + sin[None, :, None] * e2[:, None]  # (M, P, 3)
    v = sin[None, :, None] * e1[:, None] - cos[None, :, None] * e2[:, None]
    return centre, half, (u, e1, e2), (cos, sin), (w, v)


def _slab_thickness(tree: cKDTree, pts: FloatArray, thickness: float | None) -> float:
    """Half-thickness of the section slab (m): ``thickness``, or the median nearest-neighbour
    spacing of ``pts`` when None."""
    if thickness is None:
        spacing, _ = tree.query(pts, k=2)
        h = float(np.median(spacing[:, 1]))
    elif isinstance(thickness, int | float) and not isinstance(thickness, bool):
        h = float(thickness)
    else:
        h = math.nan
    if not (math.isfinite(h) and h > 0.0):
        raise ValidationError(f"thickness must be a positive distance in metres, got {thickness!r}")
    return h


def _sections(
    pts: FloatArray,
    tree: cKDTree,
    centre: FloatArray,
    half: FloatArray,
    frame: tuple[FloatArray, FloatArray, FloatArray],
    turn: tuple[FloatArray, FloatArray],
    *,
    h: float,
    reach: float,
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """The cross-section of each pair (M) in each candidate plane (P) and its minimal ellipse.

    ``frame`` is the contact axis ``u`` and the plane bases ``e1, e2`` (each (M, 3)), ``turn`` the
    cosines and sines (P,) of the planes' turns about ``u``: the points near each centre, then
    those within ``h`` of each plane and ``reach`` along its ``v``.

    Returns
    -------
    counts : (M, P) int64
        Section points.
    a, b : (M, P) float64
        Semi-axes of the minimal ellipse (m).
    span : (M, P) float64
        Half-extent of the section along ``u`` (m), at least the contacts' half distance.
    """
    (u, e1, e2), (cos, sin) = frame, turn
    m, n_planes = len(centre), len(cos)
    radius = np.sqrt((half + h) ** 2 + reach**2) + h
    near = cKDTree(centre).sparse_distance_matrix(tree, float(radius.max()), output_type="ndarray")
    p_idx, q_idx = near["i"].astype(np.int64), near["j"].astype(np.int64)
    rel = pts[q_idx] - centre[p_idx]
    ru = np.einsum("lk,lk->l", rel, u[p_idx])
    r1 = np.einsum("lk,lk->l", rel, e1[p_idx])
    r2 = np.einsum("lk,lk->l", rel, e2[p_idx])
    close = (np.abs(ru) <= half[p_idx] + h) & (r1**2 + r2**2 <= reach**2 + h**2)
    p_idx, ru, r1, r2 = p_idx[close], ru[close], r1[close], r2[close]
    rw = r1[:, None] * cos[None] + r2[:, None] * sin[None]  # (L, P)
    rv = r1[:, None] * sin[None] - r2[:, None] * cos[None]
    in_sec = (np.abs(rw) <= h) & (np.abs(rv) <= reach)
    ent_l, ent_k = np.nonzero(in_sec)
    grp = p_idx[ent_l] * n_planes + ent_k
    counts = np.bincount(grp, minlength=m * n_planes).reshape(m, n_planes)
    a, b = minimal_ellipse(ru[ent_l], rv[ent_l, ent_k], grp, np.repeat(half, n_planes), floor=h)
    a, b = a.reshape(m, n_planes), b.reshape(m, n_planes)
    span = np.repeat(half, n_planes)
    np.maximum.at(span, grp, np.abs(ru[ent_l]))
    return counts, a, b, span.reshape(m, n_planes)


def _section_axes(
    ub: FloatArray,
    vb: FloatArray,
    cb: FloatArray,
    viewpoint: ArrayLike | None,
    pts: FloatArray,
    h: float,
    up_v: FloatArray,
) -> FloatArray:
    """(K, 3, 3) rows ``u, v, w`` of the chosen sections, ``v`` turned to the gripper's side: up
    when it leans more than ``_HORIZONTAL``, else towards the viewpoint (or away from the cloud's
    mean when none is known)."""
    lean = vb @ up_v
    if viewpoint is not None:
        side = np.einsum("ij,ij->i", vb, np.asarray(viewpoint, dtype=np.float64) - cb)
    else:
        side = np.einsum("ij,ij->i", vb, cb - pts.mean(axis=0))
        side = np.where(np.abs(side) > h, side, lean)
    side = np.where(np.abs(lean) > _HORIZONTAL, lean, side)
    vb = np.where((side < 0.0)[:, None], -vb, vb)
    return np.stack([ub, vb, np.cross(ub, vb)], axis=1)


def best_per_pair(ellipses: Ellipses, priority: ArrayLike | None = None) -> IntArray:
    """Eq. (8) over candidate planes: for each pair, the row of its best-fitting plane among those
    of the highest priority.

    Parameters
    ----------
    ellipses : Ellipses
        Candidate planes of several pairs (``fit_ellipses(..., all_planes=True)``).
    priority : (M,) array_like of int, optional
        Preference of each candidate (e.g. 2 reachable and graspable, 1 reachable, 0 neither): a
        pair's plane is the best-fitting one of its highest priority; negative priorities are never
        chosen. All equal by default (plain eq. 8).

    Returns
    -------
    (K,) int64
        Rows of ``ellipses``, one per pair that has a candidate of priority >= 0, in pair order
        (ties: the earlier plane).
    """
    m = len(ellipses)
    prio = np.zeros(m, dtype=np.int64) if priority is None else np.asarray(priority).reshape(-1)
    if len(prio) != m or not np.issubdtype(prio.dtype, np.integer):
        raise ShapeError(f"priority must hold one integer per ellipse ({m}), got {prio.shape}")
    rows = np.flatnonzero(prio >= 0)
    if len(rows) == 0:
        return np.zeros(0, dtype=np.int64)
    pair = ellipses.pair[rows]
    order = rows[np.lexsort((rows, -ellipses.fit[rows], -prio[rows], pair))]
    first = np.r_[True, ellipses.pair[order][1:] != ellipses.pair[order][:-1]]
    return order[first].astype(np.int64)


# names that moved out of this module (kept one release)
_MOVED = {
    "Candidates": "gxprob.decomposition.candidates.Candidates",
    "candidate_ellipses": "gxprob.decomposition.candidates.candidate_ellipses",
    "ellipse_membership": "gxprob.decomposition.regions.ellipse_membership",
}


__getattr__ = moved_names(__name__, _MOVED)
