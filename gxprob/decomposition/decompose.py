"""Decompose an object into graspable regions with a trained model (paper 001, sec. 4).

The pipeline, each stage from the module that holds its equations:

1. **Cloud.** One merged cloud with outward normals; :func:`decompose_views` merges several views
   (the paper's two Kinects facing each other), estimating each view's normals towards its own
   camera first.
2. **Candidates.** Supervoxels -> contact pairs (eq. 6-7, the learned ``t_colli``, ``t_theta``) ->
   the best ellipse per pair (eq. 8-9, the learned ``p(phi | g)``).
3. **Reachability.** The hand, opened to the grasp width, swept from its pre-grasp (``approach``
   back along the approach) to the grasp, must not go below the support (the object rests on a
   horizontal support, at the lowest point of its cloud unless told) nor hold cloud points in its
   palm or fingers; a grasp that fails by less than half a pad's depth is first slid back along
   its approach (:func:`retreat_grasps`).
4. **Robustness features.** Each ellipse is moved along the six directions of its grasp frame in
   ``S`` steps (:func:`shifted_areas`); eq. (5) thresholds the area differences with the learned
   ``t`` and eq. (1)-(4) give ``p(g | m_i, e)``; with ``a, b, phi`` they form the feature vector.
5. **Classifier and clusters.** The RBF-SVM keeps the graspable ellipses; each is assigned to its
   closest cluster with its confidence (eq. 10-11), overlaps are removed by confidence, adjacent
   ellipses of one cluster merge into regions.
6. **Regions.** Each region's ``p(g | c)`` is eq. (12)-(16) on its cluster's Beta-Bernoulli
   posterior (learned from simulated sweeps); its middle ellipse gives the grasp (eq. 17-21).
   Regions are sorted by ``p(g | c)``, ties broken by size (more ellipses first), then by the SVM
   margin of the middle ellipse.

An object that cannot be decomposed (a cloud too sparse for supervoxels, no antipodal pair, nothing
reachable or graspable) gives an empty :class:`Decomposition` whose ``reason`` says why.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from gxprob.decomposition.elevation import UP
from gxprob.decomposition.ellipses import (
    Candidates,
    Ellipses,
    best_per_pair,
    candidate_ellipses,
    ellipse_membership,
    minimal_ellipse,
)
from gxprob.decomposition.features import ellipse_features
from gxprob.decomposition.pose import GRAVITY, grasp_from_ellipse, grasp_poses, grasp_width
from gxprob.decomposition.regions import (
    assign_clusters,
    merge_regions,
    middle_ellipses,
    overlap_matrix,
    remove_overlaps,
)
from gxprob.decomposition.robustness import (
    area_difference,
    direction_probability,
    step_success,
)
from gxprob.errors import ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.grasp import Grasp
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec

if TYPE_CHECKING:
    from gxprob.decomposition.training import DecompositionModel

__all__ = [
    "Decomposition",
    "Region",
    "collision_free",
    "decompose",
    "decompose_views",
    "ellipse_grasp_poses",
    "merge_views",
    "retreat_grasps",
    "robustness_features",
    "shifted_areas",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
logger = logging.getLogger(__name__)

_MIN_SECTION_POINTS = 5  # as fit_ellipses: fewer section points is no section (area 0)
ROTATION_ERROR = math.radians(5.0)
"""Rotation error of an executed grasp about its centre (rad), as an arm adds (the trials'
default :class:`~gxprob.sim.config.GraspNoise`): the hand must clear the support under it."""


# -- views ----------------------------------------------------------------------------------------
def merge_views(views: Sequence[PointCloud]) -> PointCloud:
    """One cloud with outward normals from several views (normals estimated per view when absent,
    oriented towards that view's camera, then concatenated; the viewpoint is the mean camera)."""
    if isinstance(views, PointCloud):
        views = [views]
    views = list(views)
    if not views or not all(isinstance(v, PointCloud) for v in views):
        raise ValidationError("views must be a non-empty list of PointCloud (one per camera)")
    ready = []
    for v in views:
        if v.has_normals:
            ready.append(v)
        elif v.viewpoint is None:
            raise ValidationError(
                "a view without normals needs its camera position (PointCloud(viewpoint=...)) to "
                "orient its normals"
            )
        elif len(v) >= 3:
            ready.append(v.estimate_normals())
    ready = [v for v in ready if len(v)]
    if not ready:
        return PointCloud(np.zeros((0, 3)), normals=np.zeros((0, 3)))
    vps = [v.viewpoint for v in ready if v.viewpoint is not None]
    return PointCloud(
        np.concatenate([v.points for v in ready]),
        normals=np.concatenate([v.normals for v in ready]),  # type: ignore[misc]
        viewpoint=np.mean(vps, axis=0) if vps else None,
    )


# -- grasp frames, reachability -------------------------------------------------------------------
def ellipse_grasp_poses(ellipses: Ellipses, gravity: ArrayLike = GRAVITY) -> FloatArray:
    """(M, 4, 4) grasp poses of all ellipses, eq. (17)-(21) (:func:`.pose.grasp_poses`)."""
    if len(ellipses) == 0:
        return np.zeros((0, 4, 4))
    c = ellipses.contacts
    return grasp_poses(c[:, 0], c[:, 1], ellipses.axes[:, 1], gravity)


def _hand_boxes(
    gripper: GripperSpec, width: FloatArray, approach: float
) -> tuple[FloatArray, FloatArray]:
    """Lower and upper corners ``(M, 3, 3)`` of the palm and the two fingers in the grasp frame,
    each swept ``approach`` back along -z (the way from the pre-grasp)."""
    tip = gripper.pad_depth / 2.0
    z_f = (tip - gripper.finger_length - approach, tip)
    z_p = (tip - gripper.finger_length - gripper.palm_depth - approach, tip - gripper.finger_length)
    m = len(width)
    lo, hi = np.zeros((m, 3, 3)), np.zeros((m, 3, 3))
    hw, fy = width / 2.0, gripper.finger_width / 2.0
    lo[:, 0] = np.column_stack(
        [
            np.full(m, -gripper.palm_width / 2),
            np.full(m, -gripper.palm_height / 2),
            np.full(m, z_p[0]),
        ]
    )
    hi[:, 0] = np.column_stack(
        [
            np.full(m, gripper.palm_width / 2),
            np.full(m, gripper.palm_height / 2),
            np.full(m, z_p[1]),
        ]
    )
    for k, sign in ((1, 1.0), (2, -1.0)):
        x0, x1 = sign * hw, sign * (hw + gripper.finger_thickness)
        lo[:, k] = np.column_stack([np.minimum(x0, x1), np.full(m, -fy), np.full(m, z_f[0])])
        hi[:, k] = np.column_stack([np.maximum(x0, x1), np.full(m, fy), np.full(m, z_f[1])])
    return lo, hi


def _lowest_corner(
    T: FloatArray, widths: FloatArray, gripper: GripperSpec, approach: float, tilt: float = 0.0
):
    """Lowest world height of the swept hand's corners, each lowered by ``tilt`` (rad) times its
    distance from the grasp centre (the most a rotation error of ``tilt`` about the centre lowers
    it, to first order)."""
    lo, hi = _hand_boxes(gripper, widths, approach)  # (M, 3 boxes, 3)
    bits = np.array([[(k >> j) & 1 for j in range(3)] for k in range(8)], dtype=bool)  # (8, 3)
    corners = np.where(bits[None, None], hi[:, :, None], lo[:, :, None])  # (M, 3, 8, 3)
    world_z = np.einsum("mj,mbcj->mbc", T[:, 2, :3], corners) + T[:, 2, 3, None, None]
    world_z = world_z - float(tilt) * np.linalg.norm(corners, axis=-1)
    return world_z.reshape(len(T), -1).min(axis=1), lo, hi


def _blocks(m: int, n: int, budget: int = 1_000_000) -> list[slice]:
    """Slices of ``m`` poses whose ``(block, n)`` point tests stay within ``budget`` entries."""
    size = max(1, budget // max(n, 1))
    return [slice(i, min(i + size, m)) for i in range(0, m, size)]


def retreat_grasps(
    poses: ArrayLike,
    widths: ArrayLike,
    support_height: float,
    points: ArrayLike | None = None,
    *,
    gripper: GripperSpec = DEFAULT_GRIPPER,
    approach: float = 0.05,
    clearance: float = 0.002,
    margin: float = 0.003,
    max_points: int = 2,
    max_retreat: float | None = None,
    rotation_error: float = ROTATION_ERROR,
) -> FloatArray:
    """Grasps moved back along their approach until the hand clears the support and the object.

    The ellipse centre puts the pads' middle on the contacts. A low section from above puts the
    fingertips into the support; contacts near the hand's side of a deep object put the palm into
    it. Sliding the hand back along its approach, by at most ``max_retreat`` (half the pad depth
    by default, so the pads still cover the contacts), clears both when it can: the least retreat
    that lifts the lowest corner ``clearance`` above the support and leaves at most
    ``max_points`` cloud points (sensor noise) within ``margin`` in front of the palm face and its
    footprint (as :func:`collision_free` grows the hand).
    Grasps that need no retreat, or more than ``max_retreat``, are unchanged (and
    :func:`collision_free` then rejects the latter).

    Parameters
    ----------
    poses : (M, 4, 4) array_like
    widths : (M,) array_like
    support_height : float
    points : (N, 3) array_like, optional
        The object's cloud; without it only the support is cleared.

    Returns
    -------
    (M, 4, 4) float64
    """
    T = np.array(poses, dtype=np.float64).reshape(-1, 4, 4)
    w = np.asarray(widths, dtype=np.float64).reshape(-1)
    limit = gripper.pad_depth / 2.0 if max_retreat is None else float(max_retreat)
    if len(T) == 0:
        return T
    low, _, _ = _lowest_corner(T, w, gripper, approach, rotation_error)
    deficit = support_height + clearance - low
    descent = -T[:, 2, 2]  # how much the approach points down
    need = np.where(
        deficit <= 0.0, 0.0, np.where(descent > 0.2, deficit / np.maximum(descent, 0.2), np.inf)
    )
    if points is not None and len(np.asarray(points)):
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        face = gripper.pad_depth / 2.0 - gripper.finger_length + float(margin)  # palm face, z
        k = min(max_points, len(pts) - 1)
        for block in _blocks(len(T), len(pts)):  # bounded (block, N, 3) temporaries
            Tb = T[block]
            local = np.matmul(pts[None] - Tb[:, None, :3, 3], Tb[:, :3, :3])  # R^T (p - t)
            foot = (np.abs(local[..., 0]) <= gripper.palm_width / 2.0 + margin) & (
                np.abs(local[..., 1]) <= gripper.palm_height / 2.0 + margin
            )
            behind = foot & (local[..., 2] <= face) & (local[..., 2] >= face - gripper.palm_depth)
            gap = np.where(behind, face - local[..., 2] + 1e-4, 0.0)  # retreat clearing a point
            need[block] = np.maximum(need[block], -np.partition(-gap, k, axis=1)[:, k])
    move = (need > 0.0) & (need <= limit)
    T[move, :3, 3] -= need[move, None] * T[move, :3, 2]
    return T


def collision_free(
    poses: ArrayLike,
    widths: ArrayLike,
    points: ArrayLike,
    *,
    gripper: GripperSpec = DEFAULT_GRIPPER,
    approach: float = 0.05,
    support_height: float | None = None,
    clearance: float = 0.002,
    margin: float = 0.003,
    max_points: int = 2,
    rotation_error: float = ROTATION_ERROR,
) -> NDArray[np.bool_]:
    """Which grasps the hand reaches without hitting the support or the object.

    The hand (palm and fingers, opened to ``widths``) is swept from the pre-grasp, ``approach``
    back along its approach axis, to the grasp. A grasp is free when every corner of that volume
    lies at least ``clearance`` above ``support_height`` and at most ``max_points`` cloud points
    (sensor noise) lie inside it grown by ``margin`` on every side (the execution error of an arm,
    3 mm by default, and surfaces the views do not show).

    Parameters
    ----------
    poses : (M, 4, 4) array_like
        Grasp frames in the world.
    widths : (M,) array_like
        Openings (m).
    points : (N, 3) array_like
        The object's cloud (m).
    support_height : float, optional
        Height of the support (m); the lowest cloud point by default.

    Returns
    -------
    (M,) bool
    """
    T = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    w = np.asarray(widths, dtype=np.float64).reshape(-1)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(w) != len(T):
        raise ValidationError(f"one width per pose: got {len(w)} widths for {len(T)} poses")
    if len(T) == 0:
        return np.zeros(0, dtype=bool)
    floor = float(pts[:, 2].min()) if support_height is None else float(support_height)
    low, lo, hi = _lowest_corner(T, w, gripper, float(approach), float(rotation_error))
    lo, hi = lo - float(margin), hi + float(margin)
    above = low >= floor + clearance - 1e-9
    count = np.zeros(len(T), dtype=np.int64)
    for b in _blocks(len(T), len(pts)):  # bounded (block, N, 3) temporaries
        local = np.matmul(pts[None] - T[b, None, :3, 3], T[b, :3, :3])  # R^T (p - t)
        inside = np.all(
            (local[:, None] >= lo[b, :, None]) & (local[:, None] <= hi[b, :, None]), axis=-1
        ).any(axis=1)  # (block, N)
        count[b] = inside.sum(axis=1)
    return above & (count <= max_points)


# -- robustness features (eq. 1-5) ----------------------------------------------------------------
def shifted_areas(
    points: ArrayLike,
    ellipses: Ellipses,
    *,
    step: float,
    steps: int,
    thickness: float | None = None,
    reach: float = DEFAULT_GRIPPER.finger_length,
    gravity: ArrayLike = GRAVITY,
) -> tuple[FloatArray, FloatArray]:
    """Areas of the ellipses fitted at the grasp and after each step along each direction.

    Every ellipse is refitted (the minimal enclosing ellipse of :func:`.ellipses.minimal_ellipse`)
    with its own axes, centred at the grasp moved by ``(j + 1) step`` along ``+-`` the grasp
    frame's x, y, z (:data:`.robustness.DIRECTIONS`), on the cross-section between the fingers:
    points within ``thickness`` of the plane, within the opening along ``u`` and within ``reach``
    along ``v``. A section of fewer than 5 points has area 0 (the fingers close on nothing).

    Returns
    -------
    area : (M,) float64
        At the grasp itself (m^2).
    shifted : (M, 6, S) float64
        After each step (m^2).
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    m, n_shift = len(ellipses), 1 + 6 * int(steps)
    if m == 0:
        return np.zeros(0), np.zeros((0, 6, int(steps)))
    tree = cKDTree(pts)
    if thickness is None:
        d, _ = tree.query(pts, k=2)
        h = float(np.median(d[:, 1]))
    else:
        h = float(thickness)
    frame = ellipse_grasp_poses(ellipses, gravity)[:, :3, :3]  # columns x, y, z
    dirs = np.stack([frame[:, :, k // 2] * (1.0 if k % 2 == 0 else -1.0) for k in range(6)], 1)
    dist = step * np.arange(1, steps + 1)
    shift = np.concatenate(
        [np.zeros((m, 1, 3)), (dirs[:, :, None] * dist[None, None, :, None]).reshape(m, -1, 3)], 1
    )  # (M, 1 + 6S, 3)
    half = 0.5 * np.linalg.norm(ellipses.contacts[:, 0] - ellipses.contacts[:, 1], axis=1)
    # bounding sphere of each section box (|u| <= half + h, |v| <= reach, |w| <= h), swept
    radius = np.sqrt((half + h) ** 2 + reach**2 + h**2) + step * steps
    near = cKDTree(ellipses.centre).sparse_distance_matrix(
        tree, float(radius.max()), output_type="ndarray"
    )
    near = near[near["v"] <= radius[near["i"]]]
    e, q = near["i"].astype(np.int64), near["j"].astype(np.int64)
    rel = pts[q][:, None, :] - (ellipses.centre[e][:, None, :] + shift[e])  # (L, K, 3)
    loc = np.matmul(rel, np.swapaxes(ellipses.axes[e], 1, 2))  # u, v, w coordinates
    ok = (
        (np.abs(loc[..., 2]) <= h)
        & (np.abs(loc[..., 1]) <= reach)
        & (np.abs(loc[..., 0]) <= (half[e] + h)[:, None])
    )
    li, ki = np.nonzero(ok)
    group = e[li] * n_shift + ki
    count = np.bincount(group, minlength=m * n_shift)
    a, b = minimal_ellipse(loc[li, ki, 0], loc[li, ki, 1], group, np.repeat(half, n_shift), floor=h)
    area = np.where(count >= _MIN_SECTION_POINTS, math.pi * a * b, 0.0).reshape(m, n_shift)
    return area[:, 0], area[:, 1:].reshape(m, 6, int(steps))


def robustness_features(
    points: ArrayLike,
    ellipses: Ellipses,
    t: float,
    *,
    step: float,
    steps: int,
    reach: float = DEFAULT_GRIPPER.finger_length,
    gravity: ArrayLike = GRAVITY,
) -> tuple[FloatArray, FloatArray]:
    """Feature vectors (M, 9) and area differences (M, 6, S): eq. (5) with threshold ``t`` on the
    differences of :func:`shifted_areas`, eq. (1)-(4) over the steps, then :func:`ellipse_features`."""
    area, shifted = shifted_areas(
        points, ellipses, step=step, steps=steps, reach=reach, gravity=gravity
    )
    diff = area_difference(area, shifted)
    p_dir = direction_probability(step_success(diff, t))
    return ellipse_features(ellipses, p_dir), diff


# -- the result -----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Region:
    """A graspable region: adjacent ellipses of one cluster.

    Attributes
    ----------
    points : (N, 3) float64
        Cloud points inside the grasp volumes of the region's ellipses (m).
    ellipses : Ellipses
        The region's ellipses.
    cluster : int
        Their ellipse cluster ``c``.
    probability : float
        ``p(g | c)``, eq. (12)-(16).
    grasp : Grasp
        The gripper pose of the middle ellipse, eq. (17)-(21).
    middle : int
        Row of the middle ellipse in ``ellipses``.
    """

    points: FloatArray
    ellipses: Ellipses
    cluster: int
    probability: float
    grasp: Grasp
    middle: int


@dataclass(frozen=True, eq=False)
class Decomposition:
    """Graspable regions of an object, most probable first; empty with a ``reason`` when none.

    Attributes
    ----------
    regions : tuple of Region
    cloud : PointCloud
        The (merged) cloud that was decomposed.
    candidates : Candidates or None
        Supervoxels, contact pairs and all fitted ellipses.
    features : (M, 9) float64
        Feature vector of each candidate ellipse (NaN rows for unreachable ones).
    reachable, graspable : (M,) bool
        Reachable by the hand; classified graspable by the SVM (and reachable).
    cluster : (M,) int64
        Closest cluster of each graspable ellipse, -1 elsewhere.
    reason : str
        Empty when there are regions.
    """

    regions: tuple[Region, ...]
    cloud: PointCloud
    candidates: Candidates | None
    features: FloatArray
    reachable: NDArray[np.bool_]
    graspable: NDArray[np.bool_]
    cluster: IntArray
    reason: str = ""

    def __len__(self) -> int:
        return len(self.regions)

    def __iter__(self) -> Iterator[Region]:
        return iter(self.regions)

    def __getitem__(self, index: int) -> Region:
        return self.regions[index]

    @property
    def is_empty(self) -> bool:
        return not self.regions

    @property
    def best(self) -> Region | None:
        """The most probable region (None when empty)."""
        return self.regions[0] if self.regions else None

    @property
    def grasp(self) -> Grasp | None:
        """The grasp of the most probable region (None when empty)."""
        return self.regions[0].grasp if self.regions else None


def _empty(
    cloud: PointCloud, reason: str, candidates: Candidates | None = None, m: int = 0
) -> Decomposition:
    logger.info("empty decomposition: %s", reason)
    return Decomposition(
        (), cloud, candidates, np.full((m, 9), np.nan), np.zeros(m, dtype=bool),
        np.zeros(m, dtype=bool), np.full(m, -1, dtype=np.int64), reason,
    )  # fmt: skip


def decompose(
    cloud_or_views: PointCloud | Sequence[PointCloud],
    model: DecompositionModel | None = None,
    *,
    gripper: GripperSpec = DEFAULT_GRIPPER,
    approach: float = 0.05,
    support_height: float | None = None,
    up: ArrayLike = UP,
) -> Decomposition:
    """Decompose an object into graspable regions (see the module docstring).

    Parameters
    ----------
    cloud_or_views : PointCloud or list of PointCloud
        The object's cloud with outward normals (or a viewpoint to estimate them), or several
        views of it (merged by :func:`merge_views`).
    model : DecompositionModel, optional
        The trained model; the default model shipped in ``kb/decomposition`` when None.
    gripper : GripperSpec
        The hand (stroke, finger length, sizes for reachability).
    approach : float
        Distance of the pre-grasp back along the approach (m), as the trials move.
    support_height : float, optional
        Height of the supporting surface (m), e.g. the table plane found by segmentation; the
        lowest point of the cloud by default (above the support when the bottom is not seen).
    up : (3,) array_like
        World up.

    Returns
    -------
    Decomposition
    """
    from gxprob.decomposition.training import DecompositionModel

    if model is None:
        model = DecompositionModel.default()
    if not isinstance(model, DecompositionModel):
        raise ValidationError(f"model must be a DecompositionModel, got {type(model).__name__}")
    if not isinstance(gripper, GripperSpec):
        raise ValidationError(f"gripper must be a GripperSpec, got {type(gripper).__name__}")
    if not (isinstance(approach, int | float) and math.isfinite(approach) and approach >= 0.0):
        raise ValidationError(f"approach must be a distance >= 0 (m), got {approach!r}")
    if support_height is not None and not (
        isinstance(support_height, int | float | np.floating) and math.isfinite(support_height)
    ):
        raise ValidationError(f"support_height must be a finite height (m), got {support_height!r}")
    if isinstance(cloud_or_views, PointCloud):
        cloud = cloud_or_views
        if not cloud.has_normals and cloud.viewpoint is None:
            raise ValidationError(
                "the cloud has no normals and no viewpoint to estimate them from; pass views "
                "with their camera positions or a cloud with outward normals"
            )
    else:
        cloud = merge_views(cloud_or_views)
    if len(cloud) == 0:
        return _empty(cloud, "the cloud is empty, too sparse for supervoxels")
    gravity = -np.asarray(up, dtype=np.float64)
    cand = candidate_ellipses(
        cloud, voxel_size=model.voxel_size, seed_size=model.seed_size, t_colli=model.t_colli,
        t_theta=model.t_theta, elevation_prior=model.elevation_prior, max_width=gripper.stroke,
        reach=gripper.finger_length, up=up, all_planes=True,
    )  # fmt: skip
    planes = cand.ellipses
    if planes.is_empty:
        return _empty(cloud, cand.reason, cand)
    pts = cand.supervoxels.voxel_points
    floor = float(cloud.points[:, 2].min()) if support_height is None else float(support_height)
    widths = grasp_width(planes, gripper)
    poses = retreat_grasps(
        ellipse_grasp_poses(planes, gravity), widths, floor, pts, gripper=gripper,
        approach=approach,
    )  # fmt: skip
    reach_ok = collision_free(
        poses, widths, pts, gripper=gripper, approach=approach, support_height=floor
    )
    features = np.full((len(planes), 9), np.nan)
    margin = np.full(len(planes), -np.inf)
    if reach_ok.any():
        features[reach_ok], _ = robustness_features(
            pts, planes.select(reach_ok), model.t, step=model.step, steps=model.steps,
            reach=gripper.finger_length, gravity=gravity,
        )  # fmt: skip
        # outside the training range the SVM only returns its intercept: not graspable there
        inside = model.in_domain(features[reach_ok])
        margin[reach_ok] = np.where(inside, model.svm_decision(features[reach_ok]), -np.inf)
    # eq. (8) per pair over the planes the hand reaches and the classifier accepts (see the
    # module docstring); a pair with no such plane keeps its best reachable, else best, plane
    rows = best_per_pair(planes, reach_ok.astype(np.int64) + (margin > 0.0))
    el, poses, widths = planes.select(rows), poses[rows], widths[rows]
    reach_ok, features, margin = reach_ok[rows], features[rows], margin[rows]
    cand = Candidates(cand.supervoxels, cand.pairs, el)
    m = len(el)
    if not reach_ok.any():
        return _empty(
            cloud,
            f"none of the {m} grasp ellipses is reachable: the hand would hit the support or "
            "the object on its way in",
            cand,
            m,
        )
    graspable = margin > 0.0
    cluster = np.full(m, -1, dtype=np.int64)
    if not graspable.any():
        return Decomposition(
            (), cloud, cand, features, reach_ok, graspable, cluster,
            f"the classifier finds none of the {int(reach_ok.sum())} reachable grasp ellipses "
            "graspable",
        )  # fmt: skip
    idx = np.flatnonzero(graspable)
    g_el = el.select(idx)
    c_idx, confidence = assign_clusters(features[idx], model.means, model.scale)
    cluster[idx] = c_idx
    keep = remove_overlaps(overlap_matrix(g_el, gripper.finger_width / 2.0), confidence)
    k_idx, k_el, k_cl = idx[keep], g_el.select(keep), c_idx[keep]
    region = merge_regions(k_el.centre, k_cl, model.link_distance)
    mids = middle_ellipses(k_el.centre, region)
    p_cluster = model.robustness.grasp_probability()
    model_key = model.key
    members = ellipse_membership(cloud.points, k_el, gripper.finger_width / 2.0).tocsc()
    regions = []
    for r, mid in enumerate(mids):  # one iteration per region (a handful), not per point
        rows = np.flatnonzero(region == r)
        r_el = k_el.select(rows)
        prob = float(p_cluster[k_cl[mid]])
        inside = np.unique(members[:, rows].tocoo().row)
        g0 = grasp_from_ellipse(k_el, int(mid), gravity=gravity, gripper=gripper, score=prob)
        info = {**g0.info, "cluster": int(k_cl[mid]), "candidate": int(k_idx[mid]),
                "region_size": len(rows), "model": model_key,
                "n_clusters": model.robustness.n_clusters}  # fmt: skip
        grasp = Grasp(poses[k_idx[mid]], width=g0.width, score=prob, info=info)
        regions.append(
            Region(
                points=cloud.points[inside],
                ellipses=r_el,
                cluster=int(k_cl[mid]),
                probability=prob,
                grasp=grasp,
                middle=int(np.flatnonzero(rows == mid)[0]),
            )
        )
    order = sorted(
        range(len(regions)),
        key=lambda i: (-regions[i].probability, -len(regions[i].ellipses), -margin[k_idx[mids[i]]]),
    )
    return Decomposition(
        tuple(regions[i] for i in order), cloud, cand, features, reach_ok, graspable, cluster, ""
    )


def decompose_views(
    views: Sequence[PointCloud],
    model: DecompositionModel | None = None,
    *,
    gripper: GripperSpec = DEFAULT_GRIPPER,
    approach: float = 0.05,
    support_height: float | None = None,
    up: ArrayLike = UP,
) -> Decomposition:
    """:func:`decompose` of several views of one object (e.g. two cameras facing each other)."""
    return decompose(
        merge_views(views), model, gripper=gripper, approach=approach,
        support_height=support_height, up=up,
    )  # fmt: skip
