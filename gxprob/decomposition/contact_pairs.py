"""Candidate contact pairs between supervoxels (the graspability paper, sec. 4, eq. 6-7).

Two supervoxels whose mean normals are collinear with the line joining them and point in opposite
directions, outwards, are where a parallel-jaw gripper can close. Every pair of supervoxels no
farther apart than the gripper stroke is scored; the pairs that pass both constraints and score
higher than all their neighbouring pairs are kept.

Conventions and choices (the paper leaves them open):

- **Contact axis.** Eq. (6) uses one ``l`` for both contacts; with outward normals an antipodal pair
  then has ``l . n1 = -1`` and ``l . n2 = +1`` and eq. (7) would score it zero. Here ``l`` is taken
  from each contact towards the other, ``l_1 = (c2 - c1) / |c2 - c1|`` and ``l_2 = -l_1``, so both
  ``l_k . n_k`` are -1 for an ideal antipodal pair, ``colli`` is negative, ``t_colli`` is a
  negative cosine and the second term of eq. (7) lies in [0, 1].
- **Constraints are hard.** The paper states collinearity and opposition as constraints: a pair is
  a candidate only if ``colli`` is non-zero at both contacts (``l_k . n_k < t_colli``) and the angle
  between the normals exceeds ``t_theta``; eq. (7) then ranks the candidates.
- **Neighbouring pairs.** Pairs ``(a, b)`` and ``(a', b')`` are neighbours when their contacts match
  up as equal-or-adjacent supervoxels (``a ~ a'`` and ``b ~ b'``, or ``a ~ b'`` and ``b ~ a'``). A
  candidate is kept when no neighbouring candidate scores higher (ties go to the lower index).
- **Untrained defaults.** ``t_colli`` and ``t_theta`` are learned in training; until then they follow
  the friction cone of a pad with friction coefficient 0.5: each normal within ``atan(0.5)`` of the
  contact axis, so ``t_colli = -cos(atan 0.5)`` and ``t_theta = pi - 2 atan(0.5)``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry.supervoxels import Supervoxels

__all__ = [
    "ALPHA",
    "DEFAULT_T_COLLI",
    "DEFAULT_T_THETA",
    "ContactPairs",
    "collinearity",
    "contact_pairs",
    "local_maxima",
    "normal_angle",
    "pair_score",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
logger = logging.getLogger(__name__)

ALPHA = 0.5
"""Weight of the normal-angle term in eq. (7) (and of the elevation prior in eq. (9)), as the paper."""
_FRICTION = 0.5
DEFAULT_T_COLLI = -math.cos(math.atan(_FRICTION))
"""Untrained collinearity threshold of eq. (6): about -0.894 (26.6 degrees off the contact axis)."""
DEFAULT_T_THETA = math.pi - 2.0 * math.atan(_FRICTION)
"""Untrained threshold on the angle between the contact normals: about 2.21 rad (126.9 degrees)."""


@dataclass(frozen=True, eq=False)
class ContactPairs:
    """Scored contact pairs between supervoxels.

    Attributes
    ----------
    index : (M, 2) int64
        Supervoxels of the two contacts (``index[:, 0] < index[:, 1]``).
    points : (M, 2, 3) float64
        Contact positions ``c1, c2`` (the supervoxel centroids, m).
    normals : (M, 2, 3) float64
        Outward unit normals ``n1, n2`` at the contacts.
    angle : (M,) float64
        Angle between ``n1`` and ``n2`` (rad).
    colli : (M, 2) float64
        Eq. (6) at each contact, with ``l`` pointing from that contact to the other.
    score : (M,) float64
        Eq. (7), in [0, 1].
    reason : str
        Empty when ``M > 0``; otherwise why no pair was found.
    """

    index: IntArray
    points: FloatArray
    normals: FloatArray
    angle: FloatArray
    colli: FloatArray
    score: FloatArray
    reason: str = ""

    def __len__(self) -> int:
        return int(self.index.shape[0])

    @property
    def is_empty(self) -> bool:
        return len(self) == 0

    @property
    def width(self) -> FloatArray:
        """(M,) distance between the contacts (m)."""
        return np.linalg.norm(self.points[:, 0] - self.points[:, 1], axis=1)

    @property
    def centre(self) -> FloatArray:
        """(M, 3) midpoint of the contacts (m)."""
        return self.points.mean(axis=1)

    def select(self, keep: ArrayLike) -> ContactPairs:
        """The pairs in ``keep`` (a boolean mask (M,) or integer indices)."""
        k = np.asarray(keep)
        return ContactPairs(
            self.index[k], self.points[k], self.normals[k], self.angle[k], self.colli[k],
            self.score[k], self.reason,
        )  # fmt: skip


def _unit_rows(x: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape[-1:] != (3,):
        raise ShapeError(f"expected {name} of shape (..., 3), actual shape = {a.shape}")
    norm = np.linalg.norm(a, axis=-1, keepdims=True)
    if not np.all(np.isfinite(a)) or np.any(norm < 1e-12):
        raise ValidationError(f"{name} must be finite non-zero vectors")
    return a / norm


def collinearity(axis: ArrayLike, n: ArrayLike, t_colli: float = DEFAULT_T_COLLI) -> FloatArray:
    """Eq. (6): ``colli(l, n) = l . n`` if ``l . n < t_colli``, else 0.

    Parameters
    ----------
    axis : (..., 3) array_like
        ``l``, the direction from the contact towards the other contact (normalised here).
    n : (..., 3) array_like
        Outward normal at the contact (normalised here).
    t_colli : float
        Threshold in [-1, 1]; collinear-and-opposed means ``l . n`` close to -1.

    Returns
    -------
    (...,) float64
        In [-1, t_colli) where collinear, 0 elsewhere.
    """
    t = _threshold(t_colli, "t_colli", -1.0, 1.0)
    dot = np.einsum("...k,...k->...", _unit_rows(axis, "axis l"), _unit_rows(n, "n"))
    return np.where(dot < t, dot, 0.0)


def normal_angle(n1: ArrayLike, n2: ArrayLike) -> FloatArray:
    """Angle ``<n1, n2>`` between normals (rad, in [0, pi]), shape ``(...,)``."""
    dot = np.einsum("...k,...k->...", _unit_rows(n1, "n1"), _unit_rows(n2, "n2"))
    return np.arccos(np.clip(dot, -1.0, 1.0))


def pair_score(
    angle: ArrayLike, colli1: ArrayLike, colli2: ArrayLike, alpha: float = ALPHA
) -> FloatArray:
    """Eq. (7): ``alpha <n1, n2> / pi + (1 - alpha) (-colli(l, n1) - colli(l, n2)) / 2``.

    Parameters
    ----------
    angle : (...,) array_like
        Angle between the normals (rad).
    colli1, colli2 : (...,) array_like
        Eq. (6) at each contact (each in [-1, 0]).
    alpha : float
        Weight in [0, 1] (0.5 in the paper).

    Returns
    -------
    (...,) float64
        In [0, 1]; 1 for a perfectly antipodal, collinear pair.
    """
    a = _threshold(alpha, "alpha", 0.0, 1.0)
    ang = np.asarray(angle, dtype=np.float64)
    c1, c2 = np.asarray(colli1, dtype=np.float64), np.asarray(colli2, dtype=np.float64)
    return a * ang / math.pi + (1.0 - a) * (-c1 - c2) / 2.0


def _threshold(value: object, name: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValidationError(f"{name} must be a number in [{low}, {high}], got {value!r}")
    x = float(value)
    if not (low <= x <= high):
        raise ValidationError(f"{name} must be a number in [{low}, {high}], got {value!r}")
    return x


def _ragged_arange(counts: IntArray) -> IntArray:
    """``concatenate([arange(c) for c in counts])`` without the loop."""
    total = int(counts.sum())
    starts = np.cumsum(counts) - counts
    return np.arange(total) - np.repeat(starts, counts)


def local_maxima(
    index: ArrayLike, score: ArrayLike, indptr: ArrayLike, neighbours: ArrayLike
) -> NDArray[np.bool_]:
    """Pairs that score higher than every neighbouring pair (ties: the lower index wins).

    Parameters
    ----------
    index : (M, 2) array_like of int
        Supervoxel pairs, ``index[:, 0] < index[:, 1]``, no duplicates.
    score : (M,) array_like
    indptr, neighbours : array_like of int
        CSR adjacency of the supervoxels, each row holding the supervoxel itself and its neighbours
        (:meth:`Supervoxels.adjacency_lists`).

    Returns
    -------
    (M,) bool
    """
    idx = np.asarray(index, dtype=np.int64).reshape(-1, 2)
    s = np.asarray(score, dtype=np.float64)
    ptr, nb = np.asarray(indptr, dtype=np.int64), np.asarray(neighbours, dtype=np.int64)
    m = len(idx)
    if m == 0:
        return np.zeros(0, dtype=bool)
    k = len(ptr) - 1
    keys = idx[:, 0] * k + idx[:, 1]
    order = np.argsort(keys)
    sorted_keys = keys[order]
    deg = np.diff(ptr)
    # every (a', b') with a' ~ a and b' ~ b, for each pair p = (a, b)
    da, db = deg[idx[:, 0]], deg[idx[:, 1]]
    p = np.repeat(np.arange(m), da * db)
    flat = _ragged_arange(da * db)
    ia = flat // db[p]
    ib = flat % db[p]
    a2 = nb[ptr[idx[p, 0]] + ia]
    b2 = nb[ptr[idx[p, 1]] + ib]
    lo, hi = np.minimum(a2, b2), np.maximum(a2, b2)
    q_keys = lo * k + hi
    pos = np.clip(np.searchsorted(sorted_keys, q_keys), 0, m - 1)
    found = (sorted_keys[pos] == q_keys) & (lo != hi)
    p, q = p[found], order[pos[found]]
    other = q != p
    p, q = p[other], q[other]
    beaten = (s[q] > s[p]) | ((s[q] == s[p]) & (q < p))
    keep = np.ones(m, dtype=bool)
    keep[p[beaten]] = False
    return keep


def contact_pairs(
    sv: Supervoxels,
    *,
    t_colli: float = DEFAULT_T_COLLI,
    t_theta: float = DEFAULT_T_THETA,
    alpha: float = ALPHA,
    max_width: float,
    min_width: float = 0.0,
    suppress: bool = True,
) -> ContactPairs:
    """Candidate contact pairs of a decomposition, scored by eq. (6)-(7).

    Parameters
    ----------
    sv : Supervoxels
        Supervoxels with outward mean normals (:func:`gxprob.geometry.supervoxels.supervoxels`).
    t_colli : float
        Collinearity threshold of eq. (6), in [-1, 0] (learned in training).
    t_theta : float
        Least angle between the contact normals (rad, in [0, pi]; learned in training).
    alpha : float
        Weight of eq. (7).
    max_width : float
        Farthest the contacts may be apart (m): the gripper stroke.
    min_width : float
        Nearest the contacts may be (m).
    suppress : bool
        Keep only the pairs that score higher than their neighbours (the paper's rule); False
        returns every candidate.

    Returns
    -------
    ContactPairs
        Sorted by decreasing score; empty with a ``reason`` when no pair qualifies.
    """
    if not isinstance(sv, Supervoxels):
        raise ValidationError(f"contact_pairs takes Supervoxels, got {type(sv).__name__}")
    tc = _threshold(t_colli, "t_colli", -1.0, 0.0)
    tt = _threshold(t_theta, "t_theta (rad)", 0.0, math.pi)
    w_max = _threshold(max_width, "max_width (m)", 0.0, math.inf)
    w_min = _threshold(min_width, "min_width (m)", 0.0, w_max)
    if w_max <= 0.0:
        raise ValidationError(f"max_width must be a positive distance in metres, got {max_width}")
    if sv.is_empty:
        return _empty(f"no supervoxels ({sv.reason})")
    c, n = sv.centroids, sv.normals
    pairs, d, dist = _pairs_within(c, w_min, w_max)
    if len(pairs) == 0:
        return _empty(
            f"no two supervoxels are between {w_min} and {w_max} m apart ({len(sv)} supervoxels): "
            "the object is wider than the gripper stroke or the view holds a single patch"
        )
    l1 = d / dist[:, None]
    n1, n2 = n[pairs[:, 0]], n[pairs[:, 1]]
    colli = np.stack([collinearity(l1, n1, tc), collinearity(-l1, n2, tc)], axis=1)
    angle = normal_angle(n1, n2)
    cand = (colli[:, 0] < 0.0) & (colli[:, 1] < 0.0) & (angle > tt)
    if not np.any(cand):
        return _empty(_no_antipodal_pair(len(pairs), w_max, tt, tc))
    pairs, colli, angle = pairs[cand], colli[cand], angle[cand]
    score = pair_score(angle, colli[:, 0], colli[:, 1], alpha)
    if suppress:
        ptr, nb = sv.adjacency_lists()
        keep = local_maxima(pairs, score, ptr, nb)
        pairs, colli, angle, score = pairs[keep], colli[keep], angle[keep], score[keep]
    order = np.argsort(-score, kind="stable")
    pairs, colli, angle, score = pairs[order], colli[order], angle[order], score[order]
    logger.debug("contact pairs: %d kept of %d candidates", len(pairs), int(cand.sum()))
    return ContactPairs(
        index=pairs,
        points=np.stack([c[pairs[:, 0]], c[pairs[:, 1]]], axis=1),
        normals=np.stack([n[pairs[:, 0]], n[pairs[:, 1]]], axis=1),
        angle=angle,
        colli=colli,
        score=score,
        reason="",
    )


def _no_antipodal_pair(n_pairs: int, w_max: float, tt: float, tc: float) -> str:
    return (
        f"no antipodal pair: none of the {n_pairs} supervoxel pairs within {w_max} m has "
        f"normals more than {math.degrees(tt):.1f} deg apart and collinear with the contact "
        f"axis (l . n < {tc:.3f}); a single view rarely shows opposite sides of an object: "
        "add a view from the other side"
    )


def _pairs_within(
    c: FloatArray, w_min: float, w_max: float
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Index pairs ``(P, 2)`` (sorted within each pair) of the centroids ``c`` more than ``w_min``
    and at most ``w_max`` apart, their differences ``(P, 3)`` and distances ``(P,)``."""
    pairs = cKDTree(c).query_pairs(w_max, output_type="ndarray").astype(np.int64)
    if len(pairs):
        pairs = np.sort(pairs, axis=1)
    d = c[pairs[:, 1]] - c[pairs[:, 0]]
    dist = np.linalg.norm(d, axis=1)
    ok = dist > max(w_min, 1e-9)
    return pairs[ok], d[ok], dist[ok]


def _empty(reason: str) -> ContactPairs:
    logger.info("no contact pairs: %s", reason)
    z = np.zeros(0)
    return ContactPairs(
        index=np.zeros((0, 2), dtype=np.int64),
        points=np.zeros((0, 2, 3)),
        normals=np.zeros((0, 2, 3)),
        angle=z,
        colli=np.zeros((0, 2)),
        score=z,
        reason=reason,
    )
