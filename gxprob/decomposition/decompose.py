"""Decompose an object into graspable regions with a trained model (the graspability paper, sec. 4).

:func:`decompose` composes the stages, each a function named by what it computes, from the module
that holds its equations:

=====================================  ==================================================  ========
stage                                  function                                            eq.
=====================================  ==================================================  ========
1. one cloud with outward normals      :func:`merge_views`
2. supervoxels, contact pairs,         :func:`~.candidates.candidate_ellipses`             6-9
   an ellipse per pair and plane       (:func:`~.contact_pairs.contact_pairs`,
                                       :func:`~.ellipses.fit_ellipses`)
3. reachability by the hand            :func:`reachable_grasps` (:mod:`.reach`)
4. robustness features, the SVM        :func:`classify_ellipses`                           1-5
                                       (:func:`~.features.robustness_features`)
5. the best plane of each pair         :func:`~.ellipses.best_per_pair`                    8
6. clusters, overlap removal           :func:`cluster_ellipses` (:mod:`.regions`)          10-11
7. regions, ``p(g | c)``, the grasp    :func:`graspable_regions` (:mod:`.regions`,         12-21
                                       :mod:`.pose`)
=====================================  ==================================================  ========

1. **Cloud.** :func:`decompose_views` merges several views (the paper's two Kinects facing each
   other), estimating each view's normals towards its own camera first.
2. **Candidates.** Supervoxels -> contact pairs (eq. 6-7, the learned ``t_colli``, ``t_theta``) ->
   an ellipse per pair and candidate plane (eq. 8-9, the learned ``p(phi | g)``).
3. **Reachability.** The hand, opened to the grasp width, swept from its pre-grasp (``approach``
   back along the approach) to the grasp, must not go below the support (the object rests on a
   horizontal support, at the lowest point of its cloud unless told) nor hold cloud points in its
   palm or fingers; a grasp that fails by less than half a pad's depth is first slid back along
   its approach (:func:`~.reach.retreat_grasps`).
4. **Robustness features.** Each ellipse is moved along the six directions of its grasp frame in
   ``S`` steps (:func:`~.robustness.shifted_areas`); eq. (5) thresholds the area differences with
   the learned ``t`` and eq. (1)-(4) give ``p(g | m_i, e)``; with ``a, b, phi`` they form the
   feature vector, which the RBF-SVM classifies graspable or not.
5. **Planes.** Eq. (8) per pair over the planes the hand reaches and the classifier accepts; a
   pair with no such plane keeps its best reachable, else best, plane.
6. **Clusters.** Each graspable ellipse is assigned to its closest cluster with its confidence
   (eq. 10-11), overlaps are removed by confidence.
7. **Regions.** Adjacent ellipses of one cluster merge into regions; each region's ``p(g | c)`` is
   eq. (12)-(16) on its cluster's Beta-Bernoulli posterior (learned from simulated sweeps); its
   middle ellipse gives the grasp (eq. 17-21). Regions are sorted by ``p(g | c)``, ties broken by
   size (more ellipses first), then by the SVM margin of the middle ellipse.

An object that cannot be decomposed (a cloud too sparse for supervoxels, no antipodal pair, nothing
reachable or graspable) gives an empty :class:`~.result.Decomposition` whose ``reason`` says why.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob._compat import moved_names
from gxprob.decomposition.candidates import Candidates, candidate_ellipses
from gxprob.decomposition.elevation import UP
from gxprob.decomposition.ellipses import Ellipses, best_per_pair
from gxprob.decomposition.features import robustness_features
from gxprob.decomposition.pose import ellipse_grasp_poses, grasp_from_ellipse, grasp_width
from gxprob.decomposition.reach import collision_free, retreat_grasps
from gxprob.decomposition.regions import (
    assign_clusters,
    ellipse_membership,
    merge_regions,
    middle_ellipses,
    overlap_matrix,
    remove_overlaps,
)
from gxprob.decomposition.result import Decomposition, Region, empty_decomposition
from gxprob.errors import ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.grasp import Grasp
from gxprob.hand import GripperSpec

if TYPE_CHECKING:
    from gxprob.decomposition.model import DecompositionModel

__all__ = [
    "Decomposition",
    "Region",
    "classify_ellipses",
    "cluster_ellipses",
    "decompose",
    "decompose_views",
    "graspable_regions",
    "merge_views",
    "reachable_grasps",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


# -- 1. views -------------------------------------------------------------------------------------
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


# -- 3. reachability ------------------------------------------------------------------------------
def reachable_grasps(
    planes: Ellipses,
    points: FloatArray,
    support_height: float,
    *,
    gripper: GripperSpec,
    approach: float,
    gravity: FloatArray,
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """The grasp poses of eq. (17)-(21) of every plane, slid back where that clears the support and
    the object (:func:`~.reach.retreat_grasps`), their openings, and which the hand reaches
    (:func:`~.reach.collision_free`).

    Returns
    -------
    poses : (M, 4, 4) float64
    widths : (M,) float64
    reachable : (M,) bool
    """
    widths = grasp_width(planes, gripper)
    poses = retreat_grasps(
        ellipse_grasp_poses(planes, gravity), widths, support_height, points, gripper=gripper,
        approach=approach,
    )  # fmt: skip
    reachable = collision_free(
        poses, widths, points, gripper=gripper, approach=approach, support_height=support_height
    )
    return poses, widths, reachable


# -- 4. robustness features and the classifier (eq. 1-5) -----------------------------------------
def classify_ellipses(
    points: FloatArray,
    planes: Ellipses,
    reachable: NDArray[np.bool_],
    model: DecompositionModel,
    *,
    gripper: GripperSpec,
    gravity: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Feature vectors of the reachable planes (eq. 1-5, :func:`~.features.robustness_features`)
    and their SVM margins (> 0: graspable).

    Outside the training range the SVM only returns its intercept: not graspable there.

    Returns
    -------
    features : (M, 9) float64
        NaN rows for unreachable planes.
    margin : (M,) float64
        ``-inf`` for unreachable planes and those outside the model's domain.
    """
    features = np.full((len(planes), 9), np.nan)
    margin = np.full(len(planes), -np.inf)
    if reachable.any():
        features[reachable], _ = robustness_features(
            points, planes.select(reachable), model.t, step=model.step, steps=model.steps,
            reach=gripper.finger_length, gravity=gravity,
        )  # fmt: skip
        inside = model.in_domain(features[reachable])
        margin[reachable] = np.where(inside, model.svm_decision(features[reachable]), -np.inf)
    return features, margin


# -- 6. clusters and overlap removal (eq. 10-11) --------------------------------------------------
def cluster_ellipses(
    ellipses: Ellipses,
    features: FloatArray,
    graspable: NDArray[np.bool_],
    model: DecompositionModel,
    *,
    gripper: GripperSpec,
) -> tuple[IntArray, IntArray, NDArray[np.bool_]]:
    """The closest cluster of each graspable ellipse and its confidence (eq. 10-11), and which of
    them survive the removal of overlapping grasp volumes by confidence.

    Returns
    -------
    index : (K,) int64
        Rows of the graspable ellipses.
    cluster : (K,) int64
        Their clusters.
    keep : (K,) bool
        Kept after overlap removal.
    """
    index = np.flatnonzero(graspable)
    cluster, confidence = assign_clusters(features[index], model.means, model.scale)
    overlaps = overlap_matrix(ellipses.select(index), gripper.finger_width / 2.0)
    return index, cluster, remove_overlaps(overlaps, confidence)


# -- 7. regions, p(g | c) and the grasp (eq. 12-21) -----------------------------------------------
def graspable_regions(
    cloud: PointCloud,
    ellipses: Ellipses,
    cluster: IntArray,
    index: IntArray,
    poses: FloatArray,
    margin: FloatArray,
    model: DecompositionModel,
    *,
    gripper: GripperSpec,
    gravity: FloatArray,
) -> tuple[Region, ...]:
    """The regions of the kept ellipses, most probable first (see the module docstring).

    Parameters
    ----------
    ellipses : Ellipses
        The kept ellipses (K of them).
    cluster : (K,) int64
        Their clusters.
    index : (K,) int64
        Their rows among the candidates, which index ``poses`` (M, 4, 4) and ``margin`` (M,).
    """
    region = merge_regions(ellipses.centre, cluster, model.link_distance)
    mids = middle_ellipses(ellipses.centre, region)
    p_cluster = model.robustness.grasp_probability()  # eq. (12)-(16)
    members = ellipse_membership(cloud.points, ellipses, gripper.finger_width / 2.0).tocsc()
    regions = []
    for r, mid in enumerate(mids):  # one iteration per region (a handful), not per point
        rows = np.flatnonzero(region == r)
        prob = float(p_cluster[cluster[mid]])
        inside = np.unique(members[:, rows].tocoo().row)
        regions.append(
            Region(
                points=cloud.points[inside],
                ellipses=ellipses.select(rows),
                cluster=int(cluster[mid]),
                probability=prob,
                grasp=_region_grasp(ellipses, int(mid), len(rows), cluster, index, poses, prob,
                                    model, gripper=gripper, gravity=gravity),
                middle=int(np.flatnonzero(rows == mid)[0]),
            )
        )  # fmt: skip
    order = sorted(
        range(len(regions)),
        key=lambda i: (-regions[i].probability, -len(regions[i].ellipses), -margin[index[mids[i]]]),
    )
    return tuple(regions[i] for i in order)


def _region_grasp(
    ellipses: Ellipses,
    mid: int,
    size: int,
    cluster: IntArray,
    index: IntArray,
    poses: FloatArray,
    probability: float,
    model: DecompositionModel,
    *,
    gripper: GripperSpec,
    gravity: FloatArray,
) -> Grasp:
    """The grasp of the middle ellipse ``mid`` of a region of ``size`` ellipses (eq. 17-21) at its
    reachable pose, tagged with its cluster and the model (:mod:`.trials`)."""
    g0 = grasp_from_ellipse(ellipses, mid, gravity=gravity, gripper=gripper, score=probability)
    info = {**g0.info, "cluster": int(cluster[mid]), "candidate": int(index[mid]),
            "region_size": size, "model": model.key,
            "n_clusters": model.robustness.n_clusters}  # fmt: skip
    return Grasp(poses[index[mid]], width=g0.width, score=probability, info=info)


# -- the pipeline ---------------------------------------------------------------------------------
def decompose(
    cloud_or_views: PointCloud | Sequence[PointCloud],
    model: DecompositionModel | None = None,
    *,
    gripper: GripperSpec,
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
    model = _checked(model, gripper, approach, support_height)
    cloud = _input_cloud(cloud_or_views)
    if len(cloud) == 0:
        return empty_decomposition(
            cloud, "the cloud is empty, too sparse for supervoxels", gripper=gripper
        )
    gravity = -np.asarray(up, dtype=np.float64)
    cand = candidate_ellipses(
        cloud, voxel_size=model.voxel_size, seed_size=model.seed_size, t_colli=model.t_colli,
        t_theta=model.t_theta, elevation_prior=model.elevation_prior, max_width=gripper.stroke,
        reach=gripper.finger_length, up=up, all_planes=True,
    )  # fmt: skip
    planes = cand.ellipses
    if planes.is_empty:
        return empty_decomposition(cloud, cand.reason, cand, gripper=gripper)
    pts = cand.supervoxels.voxel_points
    floor = float(cloud.points[:, 2].min()) if support_height is None else float(support_height)
    poses, _, reach_ok = reachable_grasps(
        planes, pts, floor, gripper=gripper, approach=approach, gravity=gravity
    )
    features, margin = classify_ellipses(
        pts, planes, reach_ok, model, gripper=gripper, gravity=gravity
    )
    rows = best_per_pair(planes, reach_ok.astype(np.int64) + (margin > 0.0))  # eq. (8), stage 5
    el, poses = planes.select(rows), poses[rows]
    reach_ok, features, margin = reach_ok[rows], features[rows], margin[rows]
    cand = Candidates(cand.supervoxels, cand.pairs, el)
    m = len(el)
    if not reach_ok.any():
        reason = f"none of the {m} grasp ellipses is reachable: the hand would hit the support or "
        return empty_decomposition(cloud, reason + "the object on its way in", cand, m, gripper)
    graspable = margin > 0.0
    cluster = np.full(m, -1, dtype=np.int64)
    if not graspable.any():
        return Decomposition(
            (), cloud, cand, features, reach_ok, graspable, cluster,
            f"the classifier finds none of the {int(reach_ok.sum())} reachable grasp ellipses "
            "graspable", gripper,
        )  # fmt: skip
    idx, c_idx, keep = cluster_ellipses(el, features, graspable, model, gripper=gripper)
    cluster[idx] = c_idx
    regions = graspable_regions(
        cloud, el.select(idx).select(keep), c_idx[keep], idx[keep], poses, margin, model,
        gripper=gripper, gravity=gravity,
    )  # fmt: skip
    return Decomposition(regions, cloud, cand, features, reach_ok, graspable, cluster, "", gripper)


def _checked(
    model: DecompositionModel | None,
    gripper: GripperSpec,
    approach: float,
    support_height: float | None,
) -> DecompositionModel:
    """The model (the shipped one when None), after checking the options of :func:`decompose`."""
    from gxprob.decomposition.model import DecompositionModel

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
    return model


def _input_cloud(cloud_or_views: PointCloud | Sequence[PointCloud]) -> PointCloud:
    """The cloud to decompose: the one given (with normals or a viewpoint), or the merged views."""
    if not isinstance(cloud_or_views, PointCloud):
        return merge_views(cloud_or_views)
    if not cloud_or_views.has_normals and cloud_or_views.viewpoint is None:
        raise ValidationError(
            "the cloud has no normals and no viewpoint to estimate them from; pass views "
            "with their camera positions or a cloud with outward normals"
        )
    return cloud_or_views


def decompose_views(
    views: Sequence[PointCloud],
    model: DecompositionModel | None = None,
    *,
    gripper: GripperSpec,
    approach: float = 0.05,
    support_height: float | None = None,
    up: ArrayLike = UP,
) -> Decomposition:
    """:func:`decompose` of several views of one object (e.g. two cameras facing each other)."""
    return decompose(
        merge_views(views), model, gripper=gripper, approach=approach,
        support_height=support_height, up=up,
    )  # fmt: skip


# names that moved out of this module (kept one release)
_MOVED = {
    "ROTATION_ERROR": "gxprob.decomposition.reach.ROTATION_ERROR",
    "collision_free": "gxprob.decomposition.reach.collision_free",
    "ellipse_grasp_poses": "gxprob.decomposition.pose.ellipse_grasp_poses",
    "retreat_grasps": "gxprob.decomposition.reach.retreat_grasps",
    "robustness_features": "gxprob.decomposition.features.robustness_features",
    "shifted_areas": "gxprob.decomposition.robustness.shifted_areas",
}


__getattr__ = moved_names(__name__, _MOVED)
