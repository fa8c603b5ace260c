"""Training of the decomposition (paper 001, sec. 3 and 5) in simulation, and the trained model.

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
  (:meth:`ElevationPrior.from_elevations`);
- the ellipse clusters: scikit-learn's ``SpectralClustering`` of the standardised feature vectors
  (RBF affinity), kept as their means and the standardisation scale (eq. 11);
- ``p(g | m_i, c)``: an :class:`~gxprob.models.robustness.EllipseRobustness` posterior, each sweep
  trial updating the cell of its ellipse's cluster and direction;
- the RBF-SVM (scikit-learn ``SVC``, balanced classes) of graspable (the base trial succeeded)
  versus not, kept as its support vectors, dual coefficients, intercept and gamma and re-evaluated
  in numpy (:meth:`DecompositionModel.svm_decision`).

A :class:`DecompositionModel` saves to a folder as ``model.npz`` (arrays, loaded with
``allow_pickle=False``) and ``model.json``; the default model ships in ``kb/decomposition``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.decomposition.contact_pairs import contact_pairs
from gxprob.decomposition.decompose import (
    collision_free,
    ellipse_grasp_poses,
    retreat_grasps,
    shifted_areas,
)
from gxprob.decomposition.elevation import ElevationPrior
from gxprob.decomposition.ellipses import Ellipses, best_per_pair, fit_ellipses
from gxprob.decomposition.features import FEATURE_NAMES
from gxprob.decomposition.pose import GRAVITY, grasp_width
from gxprob.decomposition.regions import assign_clusters
from gxprob.decomposition.robustness import area_difference, learn_threshold
from gxprob.errors import FileFormatError, GxprobError, ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.supervoxels import supervoxels
from gxprob.grasp import Grasp
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.models.robustness import EllipseRobustness
from gxprob.sim.ycb import ycb_object

__all__ = [
    "CAMERA_PAIRS",
    "TEST_YCB",
    "TRAIN_YCB",
    "DecompositionModel",
    "TrainingData",
    "camera_azimuths",
    "capture_views",
    "collect",
    "fit",
    "holdout_primitives",
    "train",
    "training_objects",
    "youden_threshold",
]

FloatArray = NDArray[np.float64]
logger = logging.getLogger(__name__)

TRAIN_YCB = ("YcbBanana", "YcbChipsCan", "YcbCrackerBox", "YcbFoamBrick", "YcbMustardBottle")
"""YCB objects the default model is trained on; the evaluation (Table 2) never uses them."""
TEST_YCB = (
    "YcbGelatinBox", "YcbHammer", "YcbMasterChefCan", "YcbMediumClamp", "YcbPear",
    "YcbPottedMeatCan", "YcbPowerDrill", "YcbScissors", "YcbStrawberry", "YcbTennisBall",
    "YcbTomatoSoupCan",
)  # fmt: skip
"""The other eleven YCB objects: test objects only."""
LOOSE_T_COLLI = -math.cos(math.radians(55.0))
"""Contact thresholds of the campaign: looser than any learned value, so training can tighten."""
LOOSE_T_THETA = math.radians(80.0)
MODEL_FILES = ("model.npz", "model.json")
DOMAIN_SLACK = 0.1
"""How far beyond the training range (a fraction of its width) the classifier still decides."""
CAMERA_PAIRS = 2
"""Default camera rig of training and evaluation: two pairs of opposite cameras (+-x and +-y).
A documented deviation from the paper's one pair (+-x): contact pairs are antipodal, and with one
pair the faces seen edge-on by both cameras give no contact pair (docs/architecture.md)."""


# -- the model ------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DecompositionModel:
    """Everything :func:`~gxprob.decomposition.decompose.decompose` learns in training.

    Attributes
    ----------
    t : float
        Area-difference threshold of eq. (5) (m^2).
    t_colli, t_theta : float
        Contact thresholds of eq. (6) and of the normal angle (rad).
    elevation_prior : ElevationPrior
        ``p(phi | g)`` of eq. (9).
    means : (C, 9) float64
        Cluster means ``mu_C`` in the layout of :data:`.features.FEATURE_NAMES`.
    scale : (9,) float64
        Per-feature scale of the distances of eq. (11).
    robustness : EllipseRobustness
        ``p(g | m_i, c)`` posteriors.
    support_vectors : (V, 9) float64
        The SVM's support vectors, in standardised features ``(x - offset) / scale``.
    dual_coef : (V,) float64
        Their dual coefficients ``y_v alpha_v``.
    intercept, gamma : float
        The SVM's intercept and RBF ``gamma``; the decision is
        ``sum_v dual_coef_v exp(-gamma |z - sv_v|^2) + intercept``, graspable when positive.
    offset : (9,) float64
        Feature means of the standardisation.
    step, steps : float, int
        Robustness sweep: step (m) and number of steps ``S``.
    voxel_size, seed_size : float
        Supervoxel grids (m).
    link_distance : float
        Ellipse centres closer than this are adjacent (m).
    feature_low, feature_high : (9,) float64, optional
        The range of the training features: the classifier decides only inside it (slightly
        widened, :meth:`in_domain`); far outside its support vectors an RBF-SVM returns its
        intercept, which a campaign with more successes than failures makes "graspable".
    info : dict
        Provenance: training objects, counts, timings.
    """

    t: float
    t_colli: float
    t_theta: float
    elevation_prior: ElevationPrior
    means: FloatArray
    scale: FloatArray
    robustness: EllipseRobustness
    support_vectors: FloatArray
    dual_coef: FloatArray
    intercept: float
    gamma: float
    offset: FloatArray
    step: float = 0.005
    steps: int = 3
    voxel_size: float = 0.004
    seed_size: float = 0.02
    link_distance: float = 0.03
    feature_low: FloatArray | None = None
    feature_high: FloatArray | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = len(FEATURE_NAMES)
        means = np.asarray(self.means, dtype=np.float64)
        sv = np.asarray(self.support_vectors, dtype=np.float64)
        if means.ndim != 2 or means.shape[1] != f or len(means) != self.robustness.n_clusters:
            raise ValidationError(
                f"means must be (C, {f}) with C = {self.robustness.n_clusters} clusters of the "
                f"robustness posterior, got {means.shape}"
            )
        if sv.ndim != 2 or sv.shape[1] != f or np.shape(self.dual_coef) != (len(sv),):
            raise ValidationError(
                f"support vectors (V, {f}) and dual coefficients (V,) must match, got "
                f"{sv.shape} and {np.shape(self.dual_coef)}"
            )
        for name in ("scale", "offset"):
            if np.shape(getattr(self, name)) != (f,):
                raise ValidationError(f"{name} must have {f} entries")
        for name in ("feature_low", "feature_high"):
            if getattr(self, name) is not None and np.shape(getattr(self, name)) != (f,):
                raise ValidationError(f"{name} must have {f} entries")
        if np.any(np.asarray(self.scale) <= 0.0) or not self.gamma > 0.0 or not self.t >= 0.0:
            raise ValidationError("scale and gamma must be positive, t non-negative")

    def svm_decision(self, features: ArrayLike) -> FloatArray:
        """(M,) RBF-SVM decision values of feature vectors (M, 9); > 0 means graspable."""
        x = np.asarray(features, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(FEATURE_NAMES) or not np.all(np.isfinite(x)):
            raise ValidationError(
                f"expected finite features (M, {len(FEATURE_NAMES)}), got {x.shape}"
            )
        z = (x - self.offset) / self.scale
        d2 = (
            np.sum(z * z, axis=1)[:, None]
            - 2.0 * z @ self.support_vectors.T
            + np.sum(self.support_vectors**2, axis=1)[None]
        )
        return np.exp(-self.gamma * np.maximum(d2, 0.0)) @ self.dual_coef + self.intercept

    @property
    def key(self) -> str:
        """Fingerprint of the clusters (their means and scale): trials recorded against one model's
        clusters update only a model with the same clusters (``kb.record_trial``)."""
        digest = hashlib.sha256()
        for a in (self.means, self.scale):
            digest.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        return digest.hexdigest()[:16]

    def with_robustness(self, robustness: EllipseRobustness) -> DecompositionModel:
        """The same model with another ``p(g | m_i, c)`` posterior (over the same clusters)."""
        if not isinstance(robustness, EllipseRobustness):
            raise ValidationError(
                f"robustness must be an EllipseRobustness, got {type(robustness).__name__}"
            )
        return dataclasses.replace(self, robustness=robustness)

    def in_domain(self, features: ArrayLike, slack: float = DOMAIN_SLACK) -> NDArray[np.bool_]:
        """(M,) whether feature vectors (M, 9) lie in the training range widened by ``slack``
        times its width on each side (all True for a model without a recorded range)."""
        x = np.asarray(features, dtype=np.float64).reshape(-1, len(FEATURE_NAMES))
        if self.feature_low is None or self.feature_high is None:
            return np.ones(len(x), dtype=bool)
        pad = slack * (self.feature_high - self.feature_low)
        return np.all((x >= self.feature_low - pad) & (x <= self.feature_high + pad), axis=1)

    # -- files -------------------------------------------------------------------------------------
    def save(self, directory: str | Path) -> Path:
        """Write ``model.npz`` and ``model.json`` into ``directory`` (created); returns it."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        np.savez(
            out / "model.npz",
            means=self.means, scale=self.scale, support_vectors=self.support_vectors,
            dual_coef=self.dual_coef, offset=self.offset,
            elevation_prior=self.elevation_prior.probabilities,
            **({} if self.feature_low is None else {"feature_low": self.feature_low,
                                                    "feature_high": self.feature_high}),
        )  # fmt: skip
        meta = {
            "kind": "decomposition_model",
            "version": 1,
            "features": list(FEATURE_NAMES),
            "t": self.t,
            "t_colli": self.t_colli,
            "t_theta": self.t_theta,
            "intercept": self.intercept,
            "gamma": self.gamma,
            "step": self.step,
            "steps": self.steps,
            "voxel_size": self.voxel_size,
            "seed_size": self.seed_size,
            "link_distance": self.link_distance,
            "robustness": self.robustness.to_dict(),
            "info": self.info,
        }
        (out / "model.json").write_text(json.dumps(meta, indent=1) + "\n")
        return out

    @classmethod
    def load(cls, directory: str | Path) -> DecompositionModel:
        """Read a model written by :meth:`save`."""
        path = Path(directory)
        missing = [f for f in MODEL_FILES if not (path / f).is_file()]
        if missing:
            raise FileFormatError(
                f"{path} holds no decomposition model (missing {missing}); train one with "
                "scripts/train_decomposition.py or load the default with DecompositionModel.default()"
            )
        meta = json.loads((path / "model.json").read_text())
        if meta.get("kind") != "decomposition_model" or meta.get("features") != list(FEATURE_NAMES):
            raise FileFormatError(
                f"{path / 'model.json'} is not a decomposition model of this version"
            )
        with np.load(path / "model.npz", allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        return cls(
            t=float(meta["t"]), t_colli=float(meta["t_colli"]), t_theta=float(meta["t_theta"]),
            elevation_prior=ElevationPrior(arrays["elevation_prior"]), means=arrays["means"],
            scale=arrays["scale"], robustness=EllipseRobustness.from_dict(meta["robustness"]),
            support_vectors=arrays["support_vectors"], dual_coef=arrays["dual_coef"],
            intercept=float(meta["intercept"]), gamma=float(meta["gamma"]),
            offset=arrays["offset"], step=float(meta["step"]), steps=int(meta["steps"]),
            voxel_size=float(meta["voxel_size"]), seed_size=float(meta["seed_size"]),
            link_distance=float(meta["link_distance"]), feature_low=arrays.get("feature_low"),
            feature_high=arrays.get("feature_high"), info=dict(meta.get("info", {})),
        )  # fmt: skip

    @classmethod
    def default(cls) -> DecompositionModel:
        """The model shipped in ``kb/decomposition`` (``gxprob._kb`` in a wheel), cached."""
        global _DEFAULT
        if _DEFAULT is None:
            _DEFAULT = cls.load(Path(str(resources.files("gxprob._kb") / "decomposition")))
        return _DEFAULT


_DEFAULT: DecompositionModel | None = None


# -- objects --------------------------------------------------------------------------------------
def _yaw(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(angle / 2.0), math.cos(angle / 2.0))


def training_objects(ycb_dir: str | Path | None = None, seed: int = 0) -> list[Any]:
    """Training objects as :class:`~gxprob.sim.jobs.ObjectSpec`: primitives of several sizes (some
    wider than the stroke, as negatives) at seeded yaws, and :data:`TRAIN_YCB` when ``ycb_dir``
    holds them."""
    from gxprob.sim.jobs import ObjectSpec

    rng = np.random.default_rng(seed)
    cyl = [
        (0.02, 0.10), (0.03, 0.15), (0.037, 0.22), (0.025, 0.06), (0.05, 0.12), (0.022, 0.04),
        (0.035, 0.05), (0.015, 0.20),
    ]  # fmt: skip
    box = [
        (0.04, 0.06, 0.12), (0.05, 0.09, 0.18), (0.07, 0.07, 0.07), (0.03, 0.12, 0.20),
        (0.06, 0.10, 0.05), (0.10, 0.10, 0.10), (0.045, 0.045, 0.22), (0.04, 0.05, 0.045),
        (0.06, 0.12, 0.03), (0.03, 0.03, 0.08), (0.05, 0.20, 0.035),
    ]  # fmt: skip
    out = [ObjectSpec.cylinder(r, h, name=f"cylinder_{r}_{h}") for r, h in cyl]
    out += [
        ObjectSpec.box(s, orientation=_yaw(float(rng.uniform(0, math.pi))), name=f"box_{i}")
        for i, s in enumerate(box)
    ]
    if ycb_dir is not None and Path(ycb_dir).is_dir():
        for name in TRAIN_YCB:
            if (Path(ycb_dir) / name / "model.urdf").is_file():
                out.append(ycb_object(ycb_dir, name, _yaw(float(rng.uniform(0, 2 * math.pi)))))
    return out


def holdout_primitives(seed: int = 1) -> list[Any]:
    """Primitives of sizes not in :func:`training_objects`, for evaluation."""
    from gxprob.sim.jobs import ObjectSpec

    rng = np.random.default_rng(seed)
    out = [
        ObjectSpec.cylinder(0.026, 0.12, name="test_cylinder_a"),
        ObjectSpec.cylinder(0.033, 0.18, name="test_cylinder_b"),
        ObjectSpec.cylinder(0.018, 0.16, name="test_cylinder_c"),
    ]
    for i, s in enumerate([(0.045, 0.08, 0.15), (0.055, 0.055, 0.10), (0.035, 0.10, 0.16)]):
        out.append(
            ObjectSpec.box(
                s, orientation=_yaw(float(rng.uniform(0, math.pi))), name=f"test_box_{i}"
            )
        )
    return out


def camera_azimuths(pairs: int = CAMERA_PAIRS) -> FloatArray:
    """(2 * pairs,) azimuths (rad) of ``pairs`` pairs of cameras facing each other, the pairs
    spread evenly over a half turn: one pair is ``(0, pi)`` (the paper's two Kinects, +-x), two
    pairs are ``(0, pi, pi/2, 3 pi/2)`` (+-x and +-y)."""
    if isinstance(pairs, bool) or not isinstance(pairs, int | np.integer) or pairs < 1:
        raise ValidationError(f"pairs must be a positive integer, got {pairs!r}")
    return (np.arange(pairs)[:, None] * math.pi / pairs + np.array([0.0, math.pi])).ravel()


def capture_views(
    scene: Any, body: int, *, seed: int = 0, pairs: int = CAMERA_PAIRS, distance: float = 0.65
) -> PointCloud:
    """Kinect-like views of ``body`` by ``pairs`` pairs of cameras facing each other
    (:func:`camera_azimuths`), 45 cm above its support and ``distance`` (m) from it, merged with
    per-view normals. The default rig is :data:`CAMERA_PAIRS` pairs (+-x and +-y); ``pairs=1`` is
    the paper's two calibrated Kinects."""
    az = camera_azimuths(pairs)
    scene.reset()
    lo, hi = scene.aabb(body)
    centre = (lo + hi) / 2.0
    eyes = np.column_stack(
        [
            centre[0] + distance * np.cos(az),
            centre[1] + distance * np.sin(az),
            np.full(len(az), scene.support_height + 0.45),
        ]
    )
    return scene.camera.capture_views(eyes, centre, body, seed=seed)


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
    area, shifted = shifted_areas(sv.voxel_points, el, step=step, steps=steps)
    colli = cp.colli[el.pair].max(axis=1)
    grasps = [Grasp(T, width=float(w)) for T, w in zip(poses, widths, strict=True)]
    return el, area, shifted, colli, cp.angle[el.pair], grasps


def collect(
    objects: Sequence[Any],
    *,
    gripper: GripperSpec = DEFAULT_GRIPPER,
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
    max_ellipses : int
        Most reachable ellipses tried per object (a seeded random subset).
    max_swept : int
        Most of them swept per object.
    step, steps : float, int
        The robustness sweep (m, S).
    pairs : int
        Pairs of opposite cameras (:func:`capture_views`); the model records them in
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
    from gxprob.sim.jobs import SceneSpec, TrialJob

    if isinstance(noise, str) and noise == "default":
        noise = GraspNoise()
    from gxprob.sim.robustness import sweep_jobs

    rng = np.random.default_rng(seed)
    spec = SceneSpec(gripper=gripper)
    approach = spec.config.pregrasp_distance
    rows: list[tuple[int, Ellipses, FloatArray, FloatArray, FloatArray, FloatArray]] = []
    base_jobs: list[Any] = []
    sweep_list: list[Any] = []
    swept_rows: list[int] = []
    t0 = time.perf_counter()
    n_rows = 0
    names = []
    for k, obj in enumerate(objects):
        names.append(obj.name or f"object{k}")
        scene = spec.build()
        try:
            body = obj.add_to(scene)
            cloud = capture_views(scene, body, seed=seed + k, pairs=pairs)
        except GxprobError as exc:
            logger.warning("training object %s skipped: %s", names[-1], exc)
            continue
        finally:
            scene.close()
        got = _object_ellipses(
            cloud, gripper, step, steps, approach, scene.support_height, rng, 4 * max_ellipses
        )
        if got is None:
            logger.info("training object %s: no reachable ellipse", names[-1])
            continue
        el, area, shifted, colli, angle, grasps = got
        if len(el) > max_ellipses:
            pick = np.sort(rng.choice(len(el), max_ellipses, replace=False))
            el, area, shifted, colli, angle = (el.select(pick), area[pick], shifted[pick],
                                               colli[pick], angle[pick])  # fmt: skip
            grasps = [grasps[int(i)] for i in pick]
        rows.append((k, el, area, shifted, colli, angle))
        jobs = [
            TrialJob(obj, g, seed=seed + n_rows + i, noise=noise, scene=spec)
            for i, g in enumerate(grasps)
        ]  # fmt: skip
        base_jobs += jobs
        for i in rng.choice(len(el), min(max_swept, len(el)), replace=False):
            sweep_list += sweep_jobs(jobs[int(i)], step=step, steps=steps)
            swept_rows.append(n_rows + int(i))
        n_rows += len(el)
    t_capture = time.perf_counter() - t0
    if not rows:
        raise ValidationError("no training object gave a reachable grasp ellipse")
    results = run_trials(
        base_jobs + sweep_list, backend=backend, workers=workers, progress=progress
    )
    t_trials = time.perf_counter() - t0 - t_capture
    ok = np.array([r.success for r in results])
    n_base = len(base_jobs)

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
        swept=np.asarray(swept_rows, dtype=np.int64),
        sweep_success=ok[n_base:].reshape(len(swept_rows), 6, steps),
        names=names,
        seconds={
            "capture_and_fit": t_capture,
            "trials": t_trials,
            "n_trials": float(len(ok)),
            "camera_pairs": float(pairs),
        },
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
    n_clusters: int = 6,
    seed: int = 0,
    backend: str = "process",
    workers: int | None = None,
    progress: bool = False,
    **collect_kw: Any,
) -> DecompositionModel:
    """:func:`collect` then :func:`fit`; the model's ``info["seconds"]["total"]`` is the time taken."""
    t0 = time.perf_counter()
    data = collect(objects, seed=seed, backend=backend, workers=workers, progress=progress,
                   **collect_kw)  # fmt: skip
    model = fit(data, n_clusters=n_clusters, step=collect_kw.get("step", 0.005), seed=seed)
    model.info["seconds"]["total"] = time.perf_counter() - t0
    return model
