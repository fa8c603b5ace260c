"""Grasp ellipses through contact pairs (paper 001, sec. 3-4, eq. 8-9) and their feature layout.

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
  (:func:`minimal_ellipse`).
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

The feature vector of an ellipse (for clustering and the SVM) is laid out in :mod:`.features`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse
from scipy.spatial import cKDTree

from gxprob.decomposition.contact_pairs import ALPHA, ContactPairs, contact_pairs
from gxprob.decomposition.elevation import UP, PriorLike, plane_elevation, prior_values
from gxprob.errors import DegenerateGeometryError, ShapeError, ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.supervoxels import Supervoxels, supervoxels
from gxprob.hand import DEFAULT_GRIPPER

__all__ = [
    "Candidates",
    "Ellipses",
    "best_per_pair",
    "candidate_ellipses",
    "ellipse_membership",
    "fit_ellipses",
    "fit_score",
    "minimal_ellipse",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
logger = logging.getLogger(__name__)

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_GOLDEN_STEPS = 40  # interval 0.618^40 ~ 4e-9 of the search range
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


# -- the minimal enclosing ellipse ----------------------------------------------------------------
def minimal_ellipse(
    u: ArrayLike, v: ArrayLike, group: ArrayLike, half_span: ArrayLike, floor: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """Smallest-area ellipses ``u^2/a^2 + v^2/b^2 <= 1`` enclosing groups of 2-D points.

    With ``A = 1/a^2``, ``B = 1/b^2`` the problem is ``max log A + log B`` subject to
    ``A u_k^2 + B v_k^2 <= 1``: for a given ``A`` the largest feasible ``B`` is
    ``min_k (1 - A u_k^2) / v_k^2``, and ``A B(A)`` is concave, so a golden-section search finds it.
    Each group also holds its contacts ``(+- half_span, 0)``, so ``a >= half_span``.

    Parameters
    ----------
    u, v : (L,) array_like
        Point coordinates along the two axes (m).
    group : (L,) array_like of int
        Group (ellipse) of each point, in ``0 .. G - 1``.
    half_span : (G,) array_like
        Half the distance between each group's contacts (m), positive.
    floor : float
        Least ``b`` (m), returned when the section is flat (all ``v`` below it).

    Returns
    -------
    a, b : (G,) float64
    """
    u = np.abs(np.asarray(u, dtype=np.float64)).reshape(-1)
    v = np.abs(np.asarray(v, dtype=np.float64)).reshape(-1)
    g = np.asarray(group, dtype=np.int64).reshape(-1)
    h = np.asarray(half_span, dtype=np.float64).reshape(-1)
    n_groups = len(h)
    if not (len(u) == len(v) == len(g)):
        raise ShapeError(
            f"u, v and group must have one entry per point, got {len(u)}, {len(v)}, {len(g)}"
        )
    if len(g) and (g.min() < 0 or g.max() >= n_groups):
        raise ValidationError(f"group indices must lie in 0 .. {n_groups - 1} (one half_span each)")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v)) and np.all(h > 0.0)):
        raise ValidationError("u, v must be finite and every half_span positive (m)")
    x_max = np.maximum(h, 0.0) ** 2
    if len(g):
        np.maximum.at(x_max, g, u**2)
    a_hi = (1.0 - 1e-12) / x_max
    live = v > max(floor, 1e-12)
    u, v, g = u[live], v[live], g[live]
    order = np.argsort(g, kind="stable")
    u, v, g = u[order] ** 2, v[order] ** 2, g[order]
    has = np.zeros(n_groups, dtype=bool)
    has[g] = True
    starts = np.searchsorted(g, np.arange(n_groups))

    def best_b(A: FloatArray) -> FloatArray:
        out = np.full(n_groups, np.inf)
        if len(g):
            val = (1.0 - A[g] * u) / v
            out[has] = np.minimum.reduceat(val, starts[has])
        return out

    lo, hi = np.zeros(n_groups), a_hi.copy()
    c = hi - _GOLDEN * (hi - lo)
    d = lo + _GOLDEN * (hi - lo)
    fc, fd = c * best_b(c), d * best_b(d)
    for _ in range(_GOLDEN_STEPS):  # iterations of a search, each vectorised over all ellipses
        left = fc > fd  # the maximum lies in [lo, d]
        hi = np.where(left, d, hi)
        lo = np.where(left, lo, c)
        new = np.where(left, hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo))
        fnew = new * best_b(new)
        c, d = np.where(left, new, d), np.where(left, c, new)
        fc, fd = np.where(left, fnew, fd), np.where(left, fc, fnew)
    A = np.where(has, 0.5 * (lo + hi), a_hi)
    B = best_b(A)
    a = 1.0 / np.sqrt(A)
    b = np.where(has & np.isfinite(B) & (B > 0.0), 1.0 / np.sqrt(np.maximum(B, 1e-300)), floor)
    return a, np.maximum(b, floor)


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


def _empty(reason: str) -> Ellipses:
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
    reach: float = DEFAULT_GRIPPER.finger_length,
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
    if pairs.is_empty:
        return _empty(f"no contact pairs ({pairs.reason})")
    if len(pts) < min_points:
        return _empty(f"the cloud has {len(pts)} points, fewer than min_points = {min_points}")
    tree = cKDTree(pts)
    if thickness is None:
        spacing, _ = tree.query(pts, k=2)
        h = float(np.median(spacing[:, 1]))
    elif isinstance(thickness, int | float) and not isinstance(thickness, bool):
        h = float(thickness)
    else:
        h = math.nan
    if not (math.isfinite(h) and h > 0.0):
        raise ValidationError(f"thickness must be a positive distance in metres, got {thickness!r}")
    up_v = np.asarray(up, dtype=np.float64)
    up_v = up_v / np.linalg.norm(up_v)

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

    # points near each centre, then those in each candidate plane's cross-section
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
    m = len(pairs)
    counts = np.bincount(grp, minlength=m * n_planes).reshape(m, n_planes)
    a, b = minimal_ellipse(ru[ent_l], rv[ent_l, ent_k], grp, np.repeat(half, n_planes), floor=h)
    a, b = a.reshape(m, n_planes), b.reshape(m, n_planes)
    span = np.repeat(half, n_planes)
    np.maximum.at(span, grp, np.abs(ru[ent_l]))
    span = span.reshape(m, n_planes)
    valid = counts >= min_points
    phi = plane_elevation(w.reshape(-1, 3), up_v).reshape(m, n_planes)
    fit = fit_score(prior_values(elevation_prior, phi), np.where(valid, b, np.nan), alpha)
    ok = valid.any(axis=1)
    if not np.any(ok):
        return _empty(
            f"no contact pair has a cross-section of {min_points} points or more within "
            f"{h:.3g} m of any of its {n_planes} candidate planes; the cloud is too sparse "
            "between the contacts"
        )
    if all_planes:
        rows, best = np.nonzero(valid)
    else:
        rows = np.flatnonzero(ok)
        best = np.nanargmax(fit[rows], axis=1)
    vb = v[rows, best]
    cb = centre[rows]
    lean = vb @ up_v
    if viewpoint is not None:
        side = np.einsum("ij,ij->i", vb, np.asarray(viewpoint, dtype=np.float64) - cb)
    else:
        side = np.einsum("ij,ij->i", vb, cb - pts.mean(axis=0))
        side = np.where(np.abs(side) > h, side, lean)
    side = np.where(np.abs(lean) > _HORIZONTAL, lean, side)
    vb = np.where((side < 0.0)[:, None], -vb, vb)
    ub = u[rows]
    axes = np.stack([ub, vb, np.cross(ub, vb)], axis=1)
    logger.debug("ellipses: %d of %d pairs fitted", len(rows), m)
    return Ellipses(
        pair=rows.astype(np.int64),
        contacts=pairs.points[rows].copy(),
        centre=cb,
        axes=axes,
        a=a[rows, best],
        b=b[rows, best],
        half_span=span[rows, best],
        elevation=phi[rows, best],
        fit=fit[rows, best],
        n_points=counts[rows, best].astype(np.int64),
        reason="",
    )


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


def ellipse_membership(
    points: ArrayLike, ellipses: Ellipses, half_thickness: float = DEFAULT_GRIPPER.finger_width / 2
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


# -- the geometric front half ---------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Candidates:
    """Supervoxels, contact pairs and ellipses of one cloud; ``reason`` says why it is empty."""

    supervoxels: Supervoxels
    pairs: ContactPairs
    ellipses: Ellipses

    @property
    def reason(self) -> str:
        return self.ellipses.reason


def candidate_ellipses(
    cloud: PointCloud,
    *,
    voxel_size: float = 0.004,
    seed_size: float = 0.02,
    t_colli: float | None = None,
    t_theta: float | None = None,
    elevation_prior: PriorLike = None,
    n_planes: int = 12,
    max_width: float = DEFAULT_GRIPPER.stroke,
    reach: float = DEFAULT_GRIPPER.finger_length,
    up: ArrayLike = UP,
    all_planes: bool = False,
) -> Candidates:
    """Supervoxels -> contact pairs (eq. 6-7) -> best ellipse per pair (eq. 8-9) of one cloud.

    ``t_colli``, ``t_theta`` default to the untrained values of :mod:`.contact_pairs`. The
    sections are cut from the supervoxels' voxel cloud. ``all_planes`` keeps every candidate plane
    of each pair (:func:`fit_ellipses`).
    """
    sv = supervoxels(cloud, voxel_size, seed_size)
    kw = {}
    if t_colli is not None:
        kw["t_colli"] = t_colli
    if t_theta is not None:
        kw["t_theta"] = t_theta
    cp = contact_pairs(sv, max_width=max_width, **kw)
    if cp.is_empty:
        return Candidates(sv, cp, _empty(cp.reason))
    el = fit_ellipses(
        sv.voxel_points, cp, elevation_prior=elevation_prior, n_planes=n_planes,
        reach=reach, viewpoint=cloud.viewpoint, up=up, all_planes=all_planes,
    )  # fmt: skip
    return Candidates(sv, cp, el)
