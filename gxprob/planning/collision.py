"""Vectorised hand collision check: the palm and finger boxes of a GripperSpec against a cloud and
the supporting plane (the planner's rejection of infeasible poses, Hjelm et al. 2014 sec. V-C).

A point is in a box when its coordinates in the hand frame, ``R^T (p - t)`` in float32, lie
strictly between the box's faces; the coordinates of a block of poses and points are formed as
contiguous ``(m, c)`` planes, one per axis (:func:`_hand_planes`). Two exact shortcuts keep the
work below one such test per (pose, point) pair:

* Windows: the points are sorted along the cloud's principal axis, and a block of poses only meets
  the slice of points whose projection on that axis lies within that of its boxes' bounding box,
  grown by far more than the float32 rounding of the coordinates (:func:`_blocks`).
* Early decision: the open-hand test (:func:`collision_free`) only needs to know whether a pose has
  ``min_hits`` points in its boxes: it tests every pose on one point in 64 first, then on one in
  16, one in 4 and all of them, each round only on the poses still below ``min_hits``
  (:func:`_hit_counts`).

The closing-region tests (:func:`closing_contacts`, :func:`closing_span`) reduce over the (pose,
point) pairs in the thin slab the pads sweep (:func:`_slab_pairs`).

Every test takes the cloud as an array or as a :class:`~gxprob.planning.hand_cloud.HandCloud`,
which keeps what the tests derive from the points alone (their order along the principal axis,
the nested subsets) for the next call on the same cloud; the answers are the same to the bit.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob import hand
from gxprob._compat import moved_names
from gxprob.errors import ShapeError, ValidationError
from gxprob.hand import GripperSpec
from gxprob.planning.hand_cloud import HandCloud, as_hand_cloud, largest_coordinate

if TYPE_CHECKING:
    import torch

__all__ = [
    "closing_contacts",
    "closing_normal",
    "closing_span",
    "collision_free",
    "lowest_corner_z",
    "symmetric_completion",
]

FloatArray = NDArray[np.float64]

_BLOCK = 1 << 17  # poses x points per block: (m, c) float32 planes of 512 KiB stay in cache
# window margin per metre of coordinate magnitude: 256 float32 units in the last place, many times
# the rounding error of the float32 hand-frame coordinates
_TOL = 2.0**-16


# hand_boxes moved to gxprob.hand, the one geometric model of the hand (kept for one release)
__getattr__ = moved_names(__name__, {"hand_boxes": "gxprob.hand.hand_boxes"})


def _pose_tensors(T: FloatArray) -> tuple[torch.Tensor, torch.Tensor]:
    """Rotations ``(M, 3, 3)`` and translations ``(M, 3)`` of poses ``T (M, 4, 4)``, float32."""
    import torch

    R = torch.from_numpy(np.ascontiguousarray(T[:, :3, :3], dtype=np.float32))
    t = torch.from_numpy(np.ascontiguousarray(T[:, :3, 3], dtype=np.float32))
    return R, t


def _hand_planes(
    R: torch.Tensor, t: torch.Tensor, Pt: torch.Tensor, axes: tuple[int, ...]
) -> list[torch.Tensor]:
    """The hand-frame coordinates ``R^T (p - t)`` of points ``Pt (3, c)`` for poses ``R (m, 3, 3)``,
    ``t (m, 3)``: one float32 ``(m, c)`` plane per axis in ``axes``.

    Coordinate ``j`` is the fused multiply-add chain ``d_0 R_0j + d_1 R_1j + d_2 R_2j`` of
    ``d = p - t``, the float32 sum a batched ``matmul`` of ``(m, c, 3)`` by ``(m, 3, 3)`` forms.
    """
    d = [Pt[i][None, :] - t[:, i, None] for i in range(3)]
    out = []
    for j in axes:
        c = d[0] * R[:, 0, j, None]
        out.append(c.addcmul_(d[1], R[:, 1, j, None]).addcmul_(d[2], R[:, 2, j, None]))
    return out


def _pair_coordinate(
    R: torch.Tensor, t: torch.Tensor, Pt: torch.Tensor, i: torch.Tensor, j: torch.Tensor, axis: int
) -> torch.Tensor:
    """Hand-frame coordinate ``axis`` of point ``j`` in the frame of pose ``i``, for index
    vectors ``i, j (K,)``: :func:`_hand_planes` for a list of (pose, point) pairs, ``(K,)``."""
    import torch

    # the gathers in numpy (the same values, several times faster), the maths in torch
    i_, j_, P_, t_, R_ = i.numpy(), j.numpy(), Pt.numpy(), t.numpy(), R.numpy()

    def gathered(a: np.ndarray, at: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(a.take(at))

    d = [gathered(P_[k], j_) - gathered(t_[:, k], i_) for k in range(3)]
    c = d[0] * gathered(R_[:, 0, axis], i_)
    return c.addcmul_(d[1], gathered(R_[:, 1, axis], i_)).addcmul_(
        d[2], gathered(R_[:, 2, axis], i_)
    )


def _axis_frames(
    T: FloatArray, axis: FloatArray, scale: float
) -> tuple[FloatArray, FloatArray, float]:
    """The unit ``axis (3,)`` in the frame of each pose of ``T (M, 4, 4)`` ``(M, 3)``, the
    projections of their origins on it ``(M,)``, and the largest of ``scale`` and their origins'
    coordinates (m): what :func:`_blocks` places the poses' windows by."""
    big = max(scale, largest_coordinate(T[:, :3, 3]))
    return np.einsum("mji,j->mi", T[:, :3, :3], axis), T[:, :3, 3] @ axis, big


def _blocks(
    T: FloatArray,
    s: FloatArray,
    axis: FloatArray,
    rows: NDArray[np.int64],
    lo: FloatArray,
    hi: FloatArray,
    scale: float,
    frames: tuple[FloatArray, FloatArray, float] | None = None,
) -> Iterator[tuple[NDArray[np.int64], slice]]:
    """Blocks ``(poses, points)`` of about ``_BLOCK`` pairs that cover every pair of the poses
    ``rows`` (into ``T (M, 4, 4)``) whose point can lie in the box ``lo, hi (3,)`` (hand frame).

    ``s (P,)`` are the points' projections on the unit ``axis``, ascending (NaN last); ``scale``
    (m) is the points' largest absolute coordinate (:func:`~gxprob.planning.hand_cloud.largest_coordinate`). A pose's window is the slice
    of points whose projection lies within that of the box, grown by twice ``_TOL`` times one
    metre plus the largest coordinate of the points and of the poses' origins: the float32
    coordinates of a point err by a few units in the last place of those magnitudes, so a point
    the float32 test puts in the box lies within its window. A block is a run of poses by window
    start and the union of their windows. ``frames`` (:func:`_axis_frames` of all of ``T``)
    saves recomputing them for each subset ``rows``: the windows grow by the largest origin of
    all poses, which only adds points that the test then finds outside the box.
    """
    a_all, o_all, big = _axis_frames(T[rows], axis, scale) if frames is None else frames
    a, o = (a_all, o_all) if frames is None else (a_all[rows], o_all[rows])
    mid = a @ (0.5 * (lo + hi)) + o
    half = np.abs(a) @ (0.5 * (hi - lo)) + 2.0 * _TOL * (1.0 + big)
    first = np.searchsorted(s, mid - half, side="left")
    stop = np.searchsorted(s, mid + half, side="right")
    by = np.argsort(first, kind="stable")
    rows, first, stop = rows[by], first[by], stop[by]
    b = 0
    while b < rows.shape[0]:  # a few blocks, each vectorised over its poses and points
        # the most poses whose union of windows times their number stays within _BLOCK
        reach = np.maximum.accumulate(stop[b:]) - first[b]
        step = max(1, int(np.searchsorted(reach * np.arange(1, reach.shape[0] + 1), _BLOCK)))
        if reach[step - 1] > 0:
            yield rows[b : b + step], slice(int(first[b]), int(first[b] + reach[step - 1]))
        b += step


def _slab_pairs(
    T: FloatArray, cloud: HandCloud, lo: FloatArray, hi: FloatArray
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The (pose, point) pairs with ``lo < R^T (p - t) < hi`` (float32, all three axes): pose
    indices into ``T (M, 4, 4)``, point indices into ``cloud.points (P, 3)`` and the points'
    hand-frame x, ``(K,)`` each (int64, int64, float32).

    In each block (:func:`_blocks`) the y and z slabs are tested on whole ``(m, c)`` planes, x
    only on the pairs inside them.
    """
    import torch

    order, s, Pt = cloud.by_axis
    R, t = _pose_tensors(T)
    lo32, hi32 = lo.astype(np.float32), hi.astype(np.float32)
    empty = np.zeros(0, dtype=np.int64)
    poses, points = [empty], [empty]  # (nothing when no block meets)
    xs = [np.zeros(0, dtype=np.float32)]
    rows_all = np.arange(T.shape[0])
    for rows, cols in _blocks(T, s, cloud.axis, rows_all, lo, hi, cloud.scale):
        rt = torch.from_numpy(rows)
        Rb, tb, Pb = R[rt], t[rt], Pt[:, cols]
        y, z = (c.numpy() for c in _hand_planes(Rb, tb, Pb, (1, 2)))
        inside = y > lo32[1]  # numpy's float32 comparisons: torch's, many times faster
        inside &= y < hi32[1]
        inside &= z > lo32[2]
        inside &= z < hi32[2]
        i, j = torch.from_numpy(inside).nonzero(as_tuple=True)
        x = _pair_coordinate(Rb, tb, Pb, i, j, 0).numpy()
        keep = (x > lo32[0]) & (x < hi32[0])
        poses.append(rows[i.numpy()[keep]]), points.append(j.numpy()[keep] + cols.start)
        xs.append(x[keep])
    j = order[np.concatenate(points)]
    pose_ids, x = np.concatenate(poses), np.concatenate(xs)
    return torch.from_numpy(pose_ids), torch.from_numpy(j), torch.from_numpy(x)


def _hand_hits(
    x: torch.Tensor, y: torch.Tensor, z: torch.Tensor, lo: FloatArray, hi: FloatArray
) -> torch.Tensor:
    """``(m, c)`` bool: points at hand-frame coordinates ``x, y, z (m, c)`` inside the palm
    ``lo[0], hi[0]`` or a finger box ``lo[1:], hi[1:]``; ``x`` and ``y`` are consumed.

    The boxes of :func:`~gxprob.hand.hand_boxes`, grown or shrunk alike on both sides, are symmetric about the
    hand's x = 0 and y = 0 planes (the fingers mirror each other), so one pass over ``|x|`` and
    ``|y|`` tests both fingers; the palm's and the fingers' slabs along z are tested once each.
    """
    import torch

    ax, ay, z_ = x.abs_().numpy(), y.abs_().numpy(), z.numpy()
    # float32 comparisons with the bounds rounded to float32, as torch compares a float32 tensor
    # with a Python float, in numpy (many times faster than torch's on this hardware)
    lo32, hi32 = np.asarray(lo, dtype=np.float32), np.asarray(hi, dtype=np.float32)
    palm = z_ > lo32[0, 2]
    palm &= z_ < hi32[0, 2]
    palm &= ax < hi32[0, 0]
    palm &= ay < hi32[0, 1]
    finger = z_ > lo32[1, 2]
    finger &= z_ < hi32[1, 2]
    finger &= ay < hi32[1, 1]
    finger &= ax > lo32[1, 0]
    finger &= ax < hi32[1, 0]
    palm |= finger
    return torch.from_numpy(palm)


def _hit_counts(
    T: FloatArray, P: FloatArray | HandCloud, lo: FloatArray, hi: FloatArray, min_hits: int
) -> NDArray[np.int64]:
    """``(M,)`` numbers of points ``P (P, 3)`` (or a :class:`HandCloud`) in the hand boxes
    ``lo, hi (3, 3)`` of the poses ``T (M, 4, 4)`` (:func:`_hand_hits`): exact where below
    ``min_hits``, else some count of at least ``min_hits``.

    Every pose is tested on one point in ``4**ROUNDS`` first (evenly spread over the cloud,
    :func:`~gxprob.planning.hand_cloud.nested_order`), then on the points that make one in
    ``4**(ROUNDS - 1)``, and so on up to all of them, each round on the poses with fewer than
    ``min_hits`` hits so far only, and only on the points in their windows (:func:`_blocks`).
    """
    import torch

    cloud = as_hand_cloud(P)
    R, t = _pose_tensors(T)
    # the bounding box of what _hand_hits tests (mirrored about x = 0 and y = 0)
    xm, ym = max(hi[0, 0], hi[1, 0]), max(hi[0, 1], hi[1, 1])
    box_lo = np.array([-xm, -ym, min(lo[0, 2], lo[1, 2])])
    box_hi = np.array([xm, ym, max(hi[0, 2], hi[1, 2])])
    hits = np.zeros(T.shape[0], dtype=np.int64)
    active = np.arange(T.shape[0])
    frames = _axis_frames(T, cloud.axis, cloud.scale)  # once for the rounds' windows
    for part in cloud.rounds:  # a few rounds, each vectorised over poses and points
        if part is not None and active.shape[0]:
            s, Pt = part
            blocks = _blocks(T, s, cloud.axis, active, box_lo, box_hi, cloud.scale, frames)
            for rows, cols in blocks:
                rt = torch.from_numpy(rows)
                x, y, z = _hand_planes(R[rt], t[rt], Pt[:, cols], (0, 1, 2))
                hits[rows] += _hand_hits(x, y, z, lo, hi).sum(dim=1).numpy()
            active = active[hits[active] < min_hits]
    return hits


def _oriented_cloud(
    poses: ArrayLike, points: ArrayLike | HandCloud, normals: ArrayLike
) -> tuple[FloatArray, HandCloud, FloatArray]:
    """``poses (M, 4, 4)``, ``points (P, 3)`` and one normal per point, checked, as float64."""
    T = np.asarray(poses, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ShapeError(f"expected poses of shape (M, 4, 4), actual shape = {T.shape}")
    cloud = as_hand_cloud(points)
    N = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    if N.shape != cloud.points.shape:
        raise ShapeError(
            f"expected one normal per point {cloud.points.shape}, actual shape = {N.shape}"
        )
    return T, cloud, N


def closing_contacts(
    poses: ArrayLike,
    points: ArrayLike | HandCloud,
    normals: ArrayLike,
    gripper: GripperSpec,
    *,
    width: float | None = None,
    patch: float = 0.004,
) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
    """What the finger pads meet as they close: ``(count, cos_left, cos_right)``, ``(M,)`` each.

    The closing region lies between the pads' inner faces (``|x| < width / 2``), as wide as a pad
    along y and as deep as a pad along z; ``count`` is the number of ``points (P, 3)`` in it (none:
    the hand closes on air). Each finger first meets the points of the region nearest to it: those
    within ``patch`` (m) of the region's extreme along x. ``cos_right`` is the cosine between
    their mean outward normal and +x, ``cos_left`` that with -x; a grasp is antipodal when both lie
    within the friction cone (``cos >= cos(atan(mu))``, Nguyen 1988; the candidate test of grasp
    pose detection, ten Pas et al. 2017). Empty regions give cosines of -1.
    """
    T, cloud, N = _oriented_cloud(poses, points, normals)
    P = cloud.points
    M = T.shape[0]
    count = np.zeros(M, dtype=np.int64)
    out = [np.full(M, -1.0), np.full(M, -1.0)]
    if P.shape[0] == 0 or M == 0:  # nothing to close on
        return count, out[0], out[1]
    import torch

    i, j, x = _slab_pairs(T, cloud, *hand.closing_region(gripper, width))
    i_ = i.numpy()
    count = np.bincount(i_, minlength=M).astype(np.int64)
    # normals along closing axes (numpy's take: the same rows as fancy indexing, faster)
    nx = np.einsum("kd,kd->k", np.ascontiguousarray(T[:, :3, 0]).take(i_, 0), N.take(j.numpy(), 0))
    for side, sign in enumerate((-1.0, 1.0)):  # the left finger (x < 0), then the right one
        sx = sign * x
        edge = torch.full((M,), -torch.inf).scatter_reduce_(0, i, sx, "amax")
        near = torch.from_numpy(edge.numpy().take(i_)) - patch  # float32, as edge[i] - patch
        contact = sx.numpy() >= near.numpy()
        ic = i_[contact]
        k = np.bincount(ic, minlength=M)
        total = np.bincount(ic, weights=sign * nx[contact], minlength=M)
        out[side] = np.where(k > 0, total / np.maximum(k, 1), -1.0)
    return count, out[0], out[1]


def closing_span(
    poses: ArrayLike,
    points: ArrayLike | HandCloud,
    gripper: GripperSpec,
    *,
    width: float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Where the finger pads first meet ``points (P, 3)`` as they close: the smallest and the
    largest closing-axis coordinate (m, hand frame) of the points in the closing region of
    :func:`closing_contacts`, ``(M,)`` each; NaN where the region is empty. A pose shifted along
    its closing axis by their mean has its pads equally far from the surface, so the object is
    not pushed aside by the first finger before the second one touches."""
    T = np.asarray(poses, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ShapeError(f"expected poses of shape (M, 4, 4), actual shape = {T.shape}")
    cloud = as_hand_cloud(points)
    P, M = cloud.points, T.shape[0]
    if P.shape[0] == 0 or M == 0:  # nothing to close on
        return np.full(M, np.nan), np.full(M, np.nan)
    import torch

    i, _, x = _slab_pairs(T, cloud, *hand.closing_region(gripper, width))
    first = torch.full((M,), torch.inf).scatter_reduce_(0, i, x, "amin").double().numpy()
    last = torch.full((M,), -torch.inf).scatter_reduce_(0, i, x, "amax").double().numpy()
    empty = ~(np.isfinite(first) & np.isfinite(last))
    first[empty], last[empty] = np.nan, np.nan
    return first, last


def closing_normal(
    poses: ArrayLike,
    points: ArrayLike | HandCloud,
    normals: ArrayLike,
    gripper: GripperSpec,
    *,
    width: float | None = None,
    min_cos: float = 0.7,
) -> FloatArray:
    """The mean direction of the surface the pads close on, ``(M, 3)`` unit vectors.

    Over the points of ``points (P, 3)`` in the closing region of :func:`closing_contacts`
    whose normals ``(P, 3)`` face the closing axis (``|n . x| >= min_cos``), the mean of
    ``sign(n . x) n``: on two parallel faces, their common normal, to which a parallel jaw's
    closing axis should be turned so that the pads lie flat on them. NaN rows where no point
    qualifies.

    Parameters
    ----------
    poses : (M, 4, 4) float array
        Grasp poses (world frame).
    points, normals : (P, 3) float arrays
        The surface and its unit normals.
    gripper : GripperSpec
        The hand, for its closing region.
    width : float, optional
        Opening (m); default the stroke.
    min_cos : float
        Smallest ``|n . x|`` of a point that counts.

    Returns
    -------
    (M, 3) float array
        Unit directions, in the sense of each pose's x axis; NaN rows where none.
    """
    T, cloud, N = _oriented_cloud(poses, points, normals)
    P = cloud.points
    M = T.shape[0]
    out = np.full((M, 3), np.nan)
    if P.shape[0] == 0 or M == 0:
        return out
    i, j, _ = _slab_pairs(T, cloud, *hand.closing_region(gripper, width))
    i, j = i.numpy(), j.numpy()
    c = np.einsum("ki,ki->k", N[j], T[i, :3, 0])  # n . x of each (pose, point) pair
    keep = np.abs(c) >= float(min_cos)
    acc = np.zeros((M, 3))
    np.add.at(acc, i[keep], np.sign(c[keep])[:, None] * N[j[keep]])
    norm = np.linalg.norm(acc, axis=1)
    ok = norm > 1e-9
    out[ok] = acc[ok] / norm[ok, None]
    return out


def symmetric_completion(
    points: ArrayLike, axis_point: ArrayLike, axis: ArrayLike, normals: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray | None]:
    """The visible points and their half-turn about an axis line, ``(2P, 3)``, with normals.

    A partial view shows the near side of an object; the far side, which the open fingers must
    also clear, is guessed by the symmetry most household objects have about their main axis
    (Bohg et al., "Mind the gap", ICRA 2011): a point ``p`` maps to ``2 a + 2 ((p - a) . m) m - p``
    for the axis through ``a`` along the unit ``m``, and a normal ``n`` to ``2 (n . m) m - n``
    (``(2P, 3)``, or None without ``normals``). A cylinder's visible half gives its far half; a box
    seen on two faces gives the two hidden ones. ``axis_point`` is one point (3,), or one per point
    ``(P, 3)``: a bent axis (:func:`~gxprob.planning.section.slice_centres`).
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    a = np.asarray(axis_point, dtype=np.float64)
    if a.size == 3:
        a = a.reshape(3)
    elif a.shape != P.shape:
        raise ShapeError(
            f"expected one axis point (3,) or one per point {P.shape}, actual shape = {a.shape}"
        )
    m = np.asarray(axis, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(m))
    if not np.isfinite(norm) or norm < 1e-12 or not np.all(np.isfinite(a)):
        raise ShapeError(f"the axis needs a finite point and direction, got {a!r} and {m!r}")
    m = m / norm
    d = P - a
    turned = a + 2.0 * (d @ m)[:, None] * m - d
    if normals is None:
        return np.concatenate([P, turned]), None
    N = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    if N.shape != P.shape:
        raise ShapeError(f"expected one normal per point {P.shape}, actual shape = {N.shape}")
    return np.concatenate([P, turned]), np.concatenate([N, 2.0 * (N @ m)[:, None] * m - N])


def lowest_corner_z(poses: FloatArray, boxes: NDArray[np.float64]) -> FloatArray:
    """``(M,)`` height (m) of the lowest of the 24 corners of the hand boxes ``boxes (3, 2, 3)``
    (:func:`gxprob.hand.hand_boxes`) at poses ``(M, 4, 4)``: what the support-plane test reads."""
    corners = np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), axis=-1).reshape(-1, 3)
    c = np.where(corners[None, :, :] == 1, boxes[:, None, 1, :], boxes[:, None, 0, :])
    c = c.reshape(-1, 3)  # (24, 3)
    z = np.einsum("mj,cj->mc", poses[:, 2, :3], c) + poses[:, 2, 3, None]
    return z.min(axis=1)


def collision_free(
    poses: ArrayLike,
    points: ArrayLike | HandCloud,
    plane_z: float | None,
    gripper: GripperSpec,
    *,
    width: float | None = None,
    margin: float = 0.002,
    finger_clearance: float = 0.003,
    clearance: float = 0.003,
    min_hits: int = 2,
    sweep: float = 0.0,
) -> NDArray[np.bool_]:
    """``(M,)`` True where the open hand at ``poses (M, 4, 4)`` clears the cloud and the plane.

    A pose collides when at least ``min_hits`` of ``points (P, 3)`` lie inside a hand box shrunk
    by ``margin`` (m; tolerates sensor noise on the palm), or inside a finger box grown by
    ``finger_clearance`` towards the grasp centre (a partial view misses the object's flanks at
    grazing angles, so the open fingers must clear the visible surface by that much), or when a box
    corner lies below ``plane_z + clearance`` (``plane_z=None``: no plane). With ``sweep > 0``
    (m) the boxes reach that much further back along the approach (-z): the volume the hand sweeps
    on its straight approach from ``sweep`` behind the pose, so that one test covers the pre-grasp,
    the grasp and the path between them.
    """
    T = np.asarray(poses, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ShapeError(f"expected poses of shape (M, 4, 4), actual shape = {T.shape}")
    cloud = as_hand_cloud(points)
    if not (np.isfinite(sweep) and sweep >= 0.0):
        raise ValidationError(f"sweep must be a finite distance >= 0 (m), got {sweep!r}")
    boxes = hand.hand_boxes(gripper, width, float(sweep))
    ok = np.ones(T.shape[0], dtype=bool)
    if plane_z is not None:
        ok &= lowest_corner_z(T, boxes) > float(plane_z) + clearance
    if cloud.points.shape[0] and np.any(ok):  # only poses that clear the plane: the cloud test
        lo, hi = boxes[:, 0] + margin, boxes[:, 1] - margin
        hi[2, 0] += margin + finger_clearance  # left finger (x < 0): its inner face moves inwards
        lo[1, 0] -= margin + finger_clearance  # right finger (x > 0)
        ok[ok] = _hit_counts(T[ok], cloud, lo, hi, int(min_hits)) < int(min_hits)
    return ok
