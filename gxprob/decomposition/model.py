"""The trained decomposition model of the graspability paper and its files (the shipped one in ``kb/decomposition``).

A :class:`DecompositionModel` holds everything :func:`~gxprob.decomposition.decompose.decompose`
learns in training (:mod:`gxprob.decomposition.campaign`): the contact thresholds of eq. (6)-(7),
the elevation prior ``p(phi | g)`` of eq. (9), the area threshold ``t`` of eq. (5), the ellipse
clusters of eq. (10)-(11) with their ``p(g | m_i, c)`` posterior
(:class:`~gxprob.models.ellipse_robustness.EllipseRobustness`) and the RBF-SVM of graspable versus
not, re-evaluated in numpy (:meth:`DecompositionModel.svm_decision`). It saves to a folder as
``model.npz`` (arrays, loaded with ``allow_pickle=False``) and ``model.json``. This module imports
neither the simulator nor scikit-learn.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.decomposition.elevation import ElevationPrior
from gxprob.decomposition.features import FEATURE_NAMES
from gxprob.errors import FileFormatError, ValidationError
from gxprob.models.ellipse_robustness import EllipseRobustness

__all__ = ["DOMAIN_SLACK", "MODEL_FILES", "DecompositionModel"]

FloatArray = NDArray[np.float64]

MODEL_FILES = ("model.npz", "model.json")
"""The files of a saved model."""
DOMAIN_SLACK = 0.1
"""How far beyond the training range (a fraction of its width) the classifier still decides."""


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
