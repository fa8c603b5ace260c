"""Training of the decomposition (the graspability paper, sec. 3 and 5) in simulation: the grasp campaign and the fit.

:func:`collect` runs the grasp campaign: each training object is captured by pairs of depth cameras
facing each other (:data:`CAMERA_PAIRS`, +-x and +-y by default), its candidate ellipses are
fitted to every contact pair that passes loose contact thresholds (no suppression of neighbouring
pairs: failures are needed too) under three elevation priors (uniform, favouring horizontal planes,
favouring vertical ones) so that trials see every kind of plane, the reachable ones are tried
(lift and hold), and a subset is swept (six directions, ``S`` steps, a trial per step) for
robustness. :func:`fit` learns from the outcomes:

- ``t`` (eq. 5): the area difference whose pass / fail best separates the successful sweep trials
  from the failed ones (Youden's J, ``TPR - FPR``). The paper takes the largest difference of a
  successful moved grasp (:func:`~gxprob.decomposition.robustness.learn_threshold`, kept
  in ``info["t_paper_max"]``); in simulation one successful large move makes that maximum exceed
  most failing differences, and then every step passes eq. (5) and robustness carries no
  information;
- ``t_colli`` and ``t_theta`` (eq. 6-7): the thresholds that ``coverage`` (95 %) of the
  successful base trials pass, the quantiles of their ``l . n`` and normal angles (the paper's
  "greater than a threshold learned in training"; the extreme successful values would merely
  return the campaign's loose thresholds, since simulated hands also lift off-axis grasps);
- ``p(phi | g)``: the histogram of the plane elevations of successful trials
  (:meth:`~gxprob.decomposition.elevation.ElevationPrior.from_elevations`);
- the ellipse clusters: scikit-learn's ``SpectralClustering`` of the standardised feature vectors
  (RBF affinity), kept as their means and the standardisation scale (eq. 11);
- ``p(g | m_i, c)``: an :class:`~gxprob.models.ellipse_robustness.EllipseRobustness` posterior, each sweep
  trial updating the cell of its ellipse's cluster and direction;
- the RBF-SVM (scikit-learn ``SVC``, balanced classes) of graspable (the base trial succeeded)
  versus not, kept as its support vectors, dual coefficients, intercept and gamma and re-evaluated
  in numpy (:meth:`~gxprob.decomposition.model.DecompositionModel.svm_decision`).

The result is a :class:`~gxprob.decomposition.model.DecompositionModel` (the shipped one is in
``kb/decomposition``). The objects and the camera rig are in
:mod:`gxprob.decomposition.campaign.objects`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob._compat import moved_names
from gxprob.decomposition.campaign.objects import CAMERA_PAIRS, capture_views
from gxprob.decomposition.contact_pairs import contact_pairs
from gxprob.decomposition.elevation import ElevationPrior
from gxprob.decomposition.ellipses import Ellipses, best_per_pair, fit_ellipses
from gxprob.decomposition.model import DecompositionModel
from gxprob.decomposition.pose import GRAVITY, ellipse_grasp_poses, grasp_width
from gxprob.decomposition.reach import collision_free, retreat_grasps
from gxprob.decomposition.regions import assign_clusters
from gxprob.decomposition.robustness import area_difference, learn_threshold, shifted_areas
from gxprob.errors import GxprobError, ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.supervoxels import supervoxels
from gxprob.grasp import Grasp
from gxprob.hand import GripperSpec
from gxprob.models.ellipse_robustness import EllipseRobustness

__all__ = [
    "LOOSE_T_COLLI",
    "LOOSE_T_THETA",
    "TrainingData",
    "collect",
    "fit",
    "train",
    "youden_threshold",
]

FloatArray = NDArray[np.float64]
logger = logging.getLogger(__name__)

LOOSE_T_COLLI = -math.cos(math.radians(55.0))
"""Contact thresholds of the campaign: looser than any learned value, so training can tighten."""
LOOSE_T_THETA = math.radians(80.0)


# -- the campaign ---------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class TrainingData:
    """Outcomes of the campaign, one row per trialled ellipse (E) and per swept one (W).

    Attributes
    ----------
    obj : (E,) int64
        Training object of each ellipse.
    a, b, elevation : (E,) float64
    colli : (E,) float64
        The worse (larger) ``l . n`` of the pair's two contacts.
    angle : (E,) float64
        Angle between the contact normals (rad).
    area : (E,) float64
        Section area at the grasp (m^2).
    shifted : (E, 6, S) float64
        Section areas after each step (m^2).
    success : (E,) bool
        Outcome of the base trial (lift and hold).
    swept : (W,) int64
        Rows of the swept ellipses.
    sweep_success : (W, 6, S) bool
        Outcome of every sweep trial.
    names : list of str
        Training object names.
    """

    obj: NDArray[np.int64]
    a: FloatArray
    b: FloatArray
    elevation: FloatArray
    colli: FloatArray
    angle: FloatArray
    area: FloatArray
    shifted: FloatArray
    success: NDArray[np.bool_]
    swept: NDArray[np.int64]
    sweep_success: NDArray[np.bool_]
    names: list[str]
    seconds: dict[str, float] = field(default_factory=dict)


def _concat(parts: Sequence[Ellipses]) -> Ellipses:
    names = ("pair", "contacts", "centre", "axes", "a", "b", "half_span", "elevation", "fit",
             "n_points")  # fmt: skip
    return Ellipses(*(np.concatenate([getattr(p, n) for p in parts]) for n in names), reason="")


def _object_ellipses(
    cloud: PointCloud,
    gripper: GripperSpec,
    step: float,
    steps: int,
    approach: float,
    floor: float,
    rng: np.random.Generator,
    max_pairs: int,
) -> tuple[Ellipses, FloatArray, FloatArray, FloatArray, FloatArray, list[Grasp]] | None:
    """Reachable candidate ellipses of one training cloud, their section areas and contacts."""
    sv = supervoxels(cloud, 0.004, 0.02)
    if sv.is_empty:
        return None
    cp = contact_pairs(
        sv, t_colli=LOOSE_T_COLLI, t_theta=LOOSE_T_THETA, max_width=gripper.stroke, suppress=False
    )
    if cp.is_empty:
        return None
    if len(cp) > max_pairs:  # unsuppressed pairs can run to thousands: a seeded subset is enough
        cp = cp.select(np.sort(rng.choice(len(cp), max_pairs, replace=False)))
    n_bins = 9
    priors = [None, np.eye(n_bins)[0], np.eye(n_bins)[-1]]
    fits = [
        fit_ellipses(
            sv.voxel_points,
            cp,
            elevation_prior=prior,
            reach=gripper.finger_length,
            viewpoint=cloud.viewpoint,
            all_planes=True,
        )
        for prior in priors
    ]  # fmt: skip  (the same planes in the same order, scored under each prior)
    planes = fits[0]
    if planes.is_empty:
        return None
    widths = grasp_width(planes, gripper)
    poses = retreat_grasps(
        ellipse_grasp_poses(planes, GRAVITY), widths, floor, sv.voxel_points,
        gripper=gripper, approach=approach,
    )  # fmt: skip
    ok = collision_free(
        poses, widths, sv.voxel_points, gripper=gripper, approach=approach, support_height=floor
    )
    parts = []
    for scored in fits:  # eq. (8) over the reachable planes, as decompose chooses them
        rows = best_per_pair(scored, np.where(ok, 0, -1))
        if len(rows):
            parts.append((scored.select(rows), poses[rows], widths[rows]))
    if not parts:
        return None
    el = _concat([q[0] for q in parts])
    poses = np.concatenate([q[1] for q in parts])
    widths = np.concatenate([q[2] for q in parts])
    key = np.round(np.column_stack([el.pair, el.elevation, el.axes[:, 1]]), 3)
    _, first = np.unique(key, axis=0, return_index=True)
    first = np.sort(first)
    el, poses, widths = el.select(first), poses[first], widths[first]
    area, shifted = shifted_areas(
        sv.voxel_points, el, step=step, steps=steps, reach=gripper.finger_length
    )
    colli = cp.colli[el.pair].max(axis=1)
    grasps = [Grasp(T, width=float(w)) for T, w in zip(poses, widths, strict=True)]
    return el, area, shifted, colli, cp.angle[el.pair], grasps


def collect(
    objects: Sequence[Any],
    *,
    gripper: GripperSpec,
    max_ellipses: int = 30,
    max_swept: int = 6,
    step: float = 0.005,
    steps: int = 3,
    pairs: int = CAMERA_PAIRS,
    noise: Any = "default",
    backend: str = "process",
    workers: int | None = None,
    seed: int = 0,
    progress: bool = False,
) -> TrainingData:
    """Run the grasp campaign on ``objects`` (:class:`~gxprob.sim.jobs.ObjectSpec`).

    Parameters
    ----------
    gripper : GripperSpec
        The hand of the trials (and of the reachability of the candidate ellipses).
    max_ellipses : int
        Most reachable ellipses tried per object (a seeded random subset).
    max_swept : int
        Most of them swept per object.
    step, steps : float, int
        The robustness sweep (m, S).
    pairs : int
        Pairs of opposite cameras (:func:`~.objects.capture_views`); the model records them in
        ``info["camera_pairs"]`` so that an evaluation uses the same rig.
    noise : GraspNoise, None or "default"
        Execution noise of every trial; ``"default"`` is ``GraspNoise()`` (3 mm, 5 degrees), the
        noise a real arm adds, so labels and sweeps measure grasps as they will be executed.
    backend, workers, progress : as :func:`gxprob.sim.campaign.run_trials`
    seed : int
        Seeds the camera noise, the subsets and the trials.
    """
    from gxprob.sim.campaign import run_trials
    from gxprob.sim.config import GraspNoise
    from gxprob.sim.jobs import SceneSpec

    if isinstance(noise, str) and noise == "default":
        noise = GraspNoise()
    rng = np.random.default_rng(seed)
    spec = SceneSpec(gripper=gripper)
    t0 = time.perf_counter()
    plan = _Plan()
    for k, obj in enumerate(objects):
        _plan_object(plan, k, obj, spec, rng, noise=noise, pairs=pairs, seed=seed,
                     step=step, steps=steps, max_ellipses=max_ellipses,
                     max_swept=max_swept)  # fmt: skip
    t_capture = time.perf_counter() - t0
    if not plan.rows:
        raise ValidationError("no training object gave a reachable grasp ellipse")
    results = run_trials(
        plan.base_jobs + plan.sweep_jobs, backend=backend, workers=workers, progress=progress
    )
    t_trials = time.perf_counter() - t0 - t_capture
    ok = np.array([r.success for r in results])
    seconds = {
        "capture_and_fit": t_capture,
        "trials": t_trials,
        "n_trials": float(len(ok)),
        "camera_pairs": float(pairs),
    }
    return _training_data(plan, ok, steps, seconds)


@dataclass
class _Plan:
    """The campaign being planned: per-object rows, base and sweep trials, swept rows."""

    rows: list[tuple[int, Ellipses, FloatArray, FloatArray, FloatArray, FloatArray]] = field(
        default_factory=list
    )
    base_jobs: list[Any] = field(default_factory=list)
    sweep_jobs: list[Any] = field(default_factory=list)
    swept_rows: list[int] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    n_rows: int = 0


def _capture(obj: Any, spec: Any, *, seed: int, pairs: int) -> tuple[PointCloud, float]:
    """The merged views of ``obj`` alone in a scene of ``spec``, and the scene's support height;
    raises the GxprobError of a failed capture."""
    scene = spec.build()
    try:
        body = obj.add_to(scene)
        cloud = capture_views(scene, body, seed=seed, pairs=pairs)
    finally:
        scene.close()
    return cloud, scene.support_height


def _plan_object(
    plan: _Plan,
    k: int,
    obj: Any,
    spec: Any,
    rng: np.random.Generator,
    *,
    noise: Any,
    pairs: int,
    seed: int,
    step: float,
    steps: int,
    max_ellipses: int,
    max_swept: int,
) -> None:
    """Capture training object ``k``, fit its reachable ellipses and add their trials to ``plan``."""
    from gxprob.sim.jobs import TrialJob
    from gxprob.sim.perturbation import sweep_jobs

    plan.names.append(obj.name or f"object{k}")
    try:
        cloud, floor = _capture(obj, spec, seed=seed + k, pairs=pairs)
    except GxprobError as exc:
        logger.warning("training object %s skipped: %s", plan.names[-1], exc)
        return
    approach = spec.config.pregrasp_distance
    got = _object_ellipses(cloud, spec.gripper, step, steps, approach, floor, rng, 4 * max_ellipses)
    if got is None:
        logger.info("training object %s: no reachable ellipse", plan.names[-1])
        return
    el, area, shifted, colli, angle, grasps = got
    if len(el) > max_ellipses:
        pick = np.sort(rng.choice(len(el), max_ellipses, replace=False))
        el, area, shifted, colli, angle = (el.select(pick), area[pick], shifted[pick],
                                           colli[pick], angle[pick])  # fmt: skip
        grasps = [grasps[int(i)] for i in pick]
    plan.rows.append((k, el, area, shifted, colli, angle))
    jobs = [
        TrialJob(obj, g, seed=seed + plan.n_rows + i, noise=noise, scene=spec)
        for i, g in enumerate(grasps)
    ]  # fmt: skip
    plan.base_jobs += jobs
    for i in rng.choice(len(el), min(max_swept, len(el)), replace=False):
        plan.sweep_jobs += sweep_jobs(jobs[int(i)], step=step, steps=steps)
        plan.swept_rows.append(plan.n_rows + int(i))
    plan.n_rows += len(el)


def _training_data(
    plan: _Plan, ok: NDArray[np.bool_], steps: int, seconds: dict[str, float]
) -> TrainingData:
    """The campaign's outcomes ``ok`` (base trials, then sweep trials) as rows of TrainingData."""
    rows, n_base = plan.rows, len(plan.base_jobs)

    def cat(i: int) -> FloatArray:
        return np.concatenate([r[i] for r in rows])

    els = [r[1] for r in rows]
    return TrainingData(
        obj=np.concatenate([np.full(len(r[1]), r[0]) for r in rows]).astype(np.int64),
        a=np.concatenate([e.a for e in els]),
        b=np.concatenate([e.b for e in els]),
        elevation=np.concatenate([e.elevation for e in els]),
        colli=cat(4),
        angle=cat(5),
        area=cat(2),
        shifted=cat(3),
        success=ok[:n_base],
        swept=np.asarray(plan.swept_rows, dtype=np.int64),
        sweep_success=ok[n_base:].reshape(len(plan.swept_rows), 6, steps),
        names=plan.names,
        seconds=seconds,
    )


# -- learning -------------------------------------------------------------------------------------
def youden_threshold(values: ArrayLike, success: ArrayLike, *, below: bool) -> float:
    """The threshold that best separates successes from failures (max ``TPR - FPR``).

    With ``below`` a trial passes when its value is below the threshold (``l . n < t_colli``),
    otherwise when above (``angle > t_theta``). Candidates lie midway between sorted values.
    """
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    y = np.asarray(success, dtype=bool).reshape(-1)
    if len(x) != len(y) or len(x) == 0 or y.all() or not y.any():
        raise ValidationError("need successful and failed trials to learn a threshold")
    s = np.unique(x)
    cand = np.concatenate([[s[0] - 1e-9], (s[1:] + s[:-1]) / 2.0, [s[-1] + 1e-9]])
    passed = x[None] < cand[:, None] if below else x[None] > cand[:, None]
    tpr = (passed & y).sum(1) / y.sum()
    fpr = (passed & ~y).sum(1) / (~y).sum()
    return float(cand[int(np.argmax(tpr - fpr))])


def fit(
    data: TrainingData,
    *,
    n_clusters: int = 6,
    step: float = 0.005,
    coverage: float = 0.95,
    seed: int = 0,
    info: dict[str, Any] | None = None,
) -> DecompositionModel:
    """Learn a :class:`DecompositionModel` from the campaign (see the module docstring)."""
    from sklearn.cluster import SpectralClustering
    from sklearn.svm import SVC

    steps = data.shifted.shape[2]
    diff = area_difference(data.area[data.swept], data.shifted[data.swept])  # (W, 6, S)
    t = youden_threshold(diff.reshape(-1), data.sweep_success.reshape(-1), below=True)
    t_paper = learn_threshold(diff.reshape(-1), data.sweep_success.reshape(-1))
    ok = data.success
    if not ok.any():
        raise ValidationError(
            "no base trial succeeded: nothing to learn the contact thresholds from"
        )
    t_colli = float(np.clip(np.quantile(data.colli[ok], coverage), -1.0, 0.0))
    t_theta = float(np.clip(np.quantile(data.angle[ok], 1.0 - coverage), 0.0, math.pi))
    prior = ElevationPrior.from_elevations(data.elevation[ok])
    # clusters and classifier see every trialled ellipse: the failures of the campaign lie mostly
    # outside the learned contact thresholds, and the SVM needs them as negatives
    keep = np.ones(len(ok), dtype=bool)
    if len(ok) < 2 * n_clusters or ok.all():
        raise ValidationError(
            f"the campaign gave {len(ok)} trials, {int((~ok).sum())} of them failed: too few to "
            f"fit {n_clusters} clusters and a graspable / not classifier; train on more objects"
        )
    p_dir = (np.abs(data.shifted - data.area[:, None, None]) < t).mean(axis=2)  # eq. (5), (1)-(4)
    X = np.column_stack([data.a, data.b, data.elevation, p_dir])
    offset, scale = X[keep].mean(0), X[keep].std(0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    Z = (X - offset) / scale
    labels = SpectralClustering(
        n_clusters=n_clusters, affinity="rbf", gamma=1.0 / X.shape[1], random_state=seed
    ).fit_predict(Z[keep])
    means = np.stack([X[keep][labels == c].mean(0) for c in range(n_clusters)])
    rob = EllipseRobustness(n_clusters)
    cl, _ = assign_clusters(X[data.swept], means, scale)
    c_idx = np.broadcast_to(cl[:, None, None], data.sweep_success.shape)
    d_idx = np.broadcast_to(np.arange(6)[None, :, None], data.sweep_success.shape)
    rob.update(c_idx.reshape(-1), d_idx.reshape(-1), data.sweep_success.reshape(-1))
    svc = SVC(kernel="rbf", C=1.0, gamma="scale", class_weight="balanced")
    svc.fit(Z[keep], ok[keep].astype(np.int64))
    meta = {
        "objects": list(data.names),
        "n_ellipses": len(ok),
        "n_base_success": int(ok.sum()),
        "n_used": int(keep.sum()),
        "n_swept": len(data.swept),
        "svm_train_accuracy": float(np.mean(svc.predict(Z[keep]) == ok[keep])),
        "seconds": dict(data.seconds),
        "seed": seed,
        "camera_pairs": int(data.seconds.get("camera_pairs", 1)),
        "t_paper_max": float(t_paper),
        **(info or {}),
    }
    return DecompositionModel(
        t=float(t), t_colli=float(t_colli), t_theta=float(t_theta), elevation_prior=prior,
        means=means, scale=scale, robustness=rob,
        support_vectors=np.asarray(svc.support_vectors_, dtype=np.float64),
        dual_coef=np.asarray(svc.dual_coef_[0], dtype=np.float64),
        intercept=float(svc.intercept_[0]), gamma=float(svc._gamma), offset=offset,
        step=step, steps=int(steps), feature_low=X[keep].min(0), feature_high=X[keep].max(0),
        info=meta,
    )  # fmt: skip


def train(
    objects: Sequence[Any],
    *,
    gripper: GripperSpec,
    n_clusters: int = 6,
    seed: int = 0,
    backend: str = "process",
    workers: int | None = None,
    progress: bool = False,
    **collect_kw: Any,
) -> DecompositionModel:
    """:func:`collect` then :func:`fit`; the model's ``info["seconds"]["total"]`` is the time taken."""
    t0 = time.perf_counter()
    data = collect(objects, gripper=gripper, seed=seed, backend=backend, workers=workers,
                   progress=progress, **collect_kw)  # fmt: skip
    model = fit(data, n_clusters=n_clusters, step=collect_kw.get("step", 0.005), seed=seed)
    model.info["seconds"]["total"] = time.perf_counter() - t0
    return model


# names of gxprob.decomposition.training that moved (the old module is this one, aliased)
_MOVED = {
    "DOMAIN_SLACK": "gxprob.decomposition.model.DOMAIN_SLACK",
    "MODEL_FILES": "gxprob.decomposition.model.MODEL_FILES",
    "TEST_YCB": "gxprob.decomposition.campaign.objects.TEST_YCB",
    "TRAIN_YCB": "gxprob.decomposition.campaign.objects.TRAIN_YCB",
    "camera_azimuths": "gxprob.decomposition.campaign.objects.camera_azimuths",
    "holdout_primitives": "gxprob.decomposition.campaign.objects.holdout_primitives",
    "training_objects": "gxprob.decomposition.campaign.objects.training_objects",
}


__getattr__ = moved_names("gxprob.decomposition.training", _MOVED)
