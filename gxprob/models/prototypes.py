"""Grasp prototypes: the gripper constraints of Hjelm et al. 2014 sec. IV-C (after Detry et al. 2013).

A *part* is the object surface within the gripper's local region around a taught grasp, expressed
in the grasp frame, as a :class:`~gxprob.distributions.surface_density.SurfaceDensity`
(:func:`extract_part`). The region is the box the open hand sweeps (:func:`part_region`): across the
closing axis the stroke plus both fingers, along y the finger width plus a margin, along the approach
axis from the finger roots to a little beyond the fingertips.

:class:`PrototypeDictionary` groups parts by their cross-correlation similarity
(:func:`similarity`, the normalised SE(3) cross-correlation at the identity and at the hand's
half-turn symmetry about the approach axis, in [0, 1]) and keeps, per prototype, its representative
part (the first part that opened it) and that part's grasp.

Assignment rule (a MAP Chinese-restaurant-process step with a similarity likelihood): a new part
with similarities ``s_k`` to the representatives joins

    argmax_k  n_k * s_k**beta      over existing prototypes k with counts n_k,

unless ``alpha * tau**beta`` is larger, in which case it opens a new prototype. With the default
``beta = 40`` this is "join the most similar prototype if its similarity exceeds about ``tau``",
tilted towards popular prototypes. An update costs ``O(#prototypes)`` similarity evaluations and
never rebuilds the dictionary.

Usage posterior: prototype weights ``pi ~ Dirichlet(alpha0 * 1)`` over the prototypes opened so far,
assignments ``z ~ Categorical(pi)``; the posterior is ``Dirichlet(alpha0 + counts)`` (:meth:`get`),
which depends on the assignments only through their counts, so one-at-a-time updates equal a batch
fit (:meth:`usage_from_assignments`). :meth:`model` is the Pyro model.
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pyro
import pyro.distributions as dist
import torch
import yaml
from numpy.typing import ArrayLike, NDArray

from gxprob.distributions.surface_density import SurfaceDensity
from gxprob.errors import CloudError, FileFormatError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.pointcloud import PointCloud
from gxprob.grasp import Grasp, as_grasp
from gxprob.hand import GripperSpec

__all__ = [
    "MIN_PART_POINTS",
    "PrototypeDictionary",
    "extract_part",
    "part_region",
    "similarity",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

MIN_PART_POINTS = 20
"""Fewest surface points a part needs (fewer: the hand was not around the object)."""

_FORMAT = "gxprob-prototypes/1"


def part_region(gripper: GripperSpec) -> tuple[FloatArray, FloatArray]:
    """``(lo, hi)`` (3,) corners of the local region in the grasp frame (m)."""
    g = gripper
    half_x = 0.5 * g.stroke + g.finger_thickness
    half_y = 0.5 * g.finger_width + 0.02
    z_tip = 0.5 * g.pad_depth
    lo = np.array([-half_x, -half_y, z_tip - g.finger_length - 0.005])
    hi = np.array([half_x, half_y, z_tip + 0.015])
    return lo, hi


def extract_part(
    cloud: PointCloud,
    grasp: Grasp | ArrayLike,
    gripper: GripperSpec,
    *,
    loc_h: float = 0.004,
    ori_h: float = 0.3,
    spacing: float = 0.004,
) -> SurfaceDensity:
    """The part of ``cloud`` around ``grasp``, in the grasp frame (unprepared SurfaceDensity).

    Parameters
    ----------
    cloud : PointCloud
        The object's view in the world frame, with normals.
    grasp : Grasp or (4, 4) array_like
        Grasp pose in the world frame.
    spacing : float
        Voxel size (m) of the kernels.

    Raises
    ------
    CloudError
        The cloud has no normals, or fewer than :data:`MIN_PART_POINTS` points lie in the region.
    """
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"extract_part needs a PointCloud, got {type(cloud).__name__}")
    if not cloud.has_normals:
        raise CloudError(
            "a part needs surface normals; estimate them first (cloud.estimate_normals())"
        )
    T = as_grasp(grasp).pose
    local = cloud.transformed(se3.invert(T))
    lo, hi = part_region(gripper)
    inside = np.all((local.points >= lo) & (local.points <= hi), axis=1)
    if int(inside.sum()) < MIN_PART_POINTS:
        raise CloudError(
            f"only {int(inside.sum())} points of the cloud lie between the fingers of this grasp "
            f"(need {MIN_PART_POINTS}); teach a grasp whose hand encloses the object"
        )
    part = local.select(np.flatnonzero(inside)).voxel_down_sample(spacing)
    return SurfaceDensity.from_cloud(part, loc_h, ori_h)


def similarity(a: SurfaceDensity, b: SurfaceDensity) -> float:
    """Normalised cross-correlation ``CC(a, b) / sqrt(CC(a, a) CC(b, b))`` in [0, 1], the better
    of the identity and the half turn about the approach axis (the hand is symmetric):
    :func:`~gxprob.models.part_similarity.similarities` of one pair."""
    from gxprob.models.part_similarity import similarities

    return float(similarities(a, [b])[0])


class PrototypeDictionary:
    """Prototypes of grasped parts with a Dirichlet usage posterior (see the module docstring).

    Parameters
    ----------
    tau : float
        Similarity threshold in (0, 1) above which a part joins a prototype.
    alpha : float
        CRP concentration of the assignment rule.
    beta : float
        Sharpness of the similarity likelihood.
    alpha0 : float
        Dirichlet prior concentration of the usage posterior.
    gripper : GripperSpec
        The hand the grasps were taught for.
    metadata : dict, optional
        Plain-Python provenance (e.g. the training objects and the settings of the script that
        learned the dictionary); saved and loaded with it, never read by the planner.
    """

    def __init__(
        self,
        *,
        tau: float = 0.5,
        alpha: float = 1.0,
        beta: float = 40.0,
        alpha0: float = 1.0,
        gripper: GripperSpec,
        metadata: dict[str, Any] | None = None,
    ) -> None:
        if not 0.0 < float(tau) < 1.0:
            raise ValidationError(f"tau must lie in (0, 1), got {tau!r}")
        for name, v in (("alpha", alpha), ("beta", beta), ("alpha0", alpha0)):
            if not (math.isfinite(float(v)) and float(v) > 0.0):
                raise ValidationError(f"{name} must be positive and finite, got {v!r}")
        self.tau, self.alpha, self.beta = float(tau), float(alpha), float(beta)
        self.alpha0 = float(alpha0)
        self.gripper = gripper
        if metadata is not None and not isinstance(metadata, dict):
            raise ValidationError(f"metadata must be a dict, got {type(metadata).__name__}")
        self.metadata: dict[str, Any] = copy.deepcopy(dict(metadata or {}))
        self._parts: list[SurfaceDensity] = []
        self._grasps: list[FloatArray] = []
        self._counts: list[int] = []
        #: the usage posterior's concentration when it is not ``alpha0 + counts`` (a knowledge base
        #: weighs the shipped training parts as a prior of bounded mass beside its own
        #: demonstrations, :meth:`~gxprob.knowledge.prototype_book.PrototypeBook.planning_dictionary`)
        self.concentration: FloatArray | None = None

    # -- contents -------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._parts)

    def __repr__(self) -> str:
        return f"PrototypeDictionary({len(self)} prototypes, {self.n_parts} parts, tau={self.tau})"

    @property
    def parts(self) -> list[SurfaceDensity]:
        """Representative part of each prototype (grasp frame)."""
        return list(self._parts)

    @property
    def grasps(self) -> FloatArray:
        """``(K, 4, 4)`` grasp of each representative part, in its object's world frame."""
        return np.array(self._grasps).reshape(-1, 4, 4)

    @property
    def counts(self) -> NDArray[np.int64]:
        """``(K,)`` parts assigned to each prototype."""
        return np.asarray(self._counts, dtype=np.int64)

    @property
    def n_parts(self) -> int:
        return int(sum(self._counts))

    def require(self) -> None:
        """Raise :class:`ValidationError` when the dictionary is empty."""
        if not self._parts:
            raise ValidationError(
                "the prototype dictionary is empty; teach grasps (PrototypeDictionary.update with a "
                "part from extract_part) or use PrototypeDictionary.builtin()"
            )

    # -- the streaming posterior -----------------------------------------------------------------
    def assign(self, part: SurfaceDensity) -> tuple[int, FloatArray]:
        """``(k, s)``: the prototype the rule picks (``len(self)`` = a new one) and similarities."""
        from gxprob.models.part_similarity import similarities

        if not isinstance(part, SurfaceDensity):
            raise ValidationError(f"a part is a SurfaceDensity, got {type(part).__name__}")
        s = similarities(part, self._parts)  # one batched evaluation over the prototypes
        return self.assign_from_similarities(s), s

    def update(self, part: SurfaceDensity, grasp: Grasp | ArrayLike) -> int:
        """Add one taught part with its grasp; returns its prototype id. No rebuild."""
        pose = as_grasp(grasp).pose
        k, s = self.assign(part)
        if k == len(self._parts):
            logger.debug("new prototype %d (best similarity %s)", k, s.max() if s.size else None)
        self.add_assigned(k, part, pose)
        return k

    def assign_from_similarities(self, s: ArrayLike) -> int:
        """The prototype the rule picks for a part of similarities ``s (K,)`` to the
        representatives (``len(self)`` = a new one); :meth:`assign` computes ``s`` itself."""
        s = np.asarray(s, dtype=np.float64).reshape(-1)
        if s.shape != (len(self),):
            raise ValidationError(f"expected {len(self)} similarities, got {s.shape}")
        with np.errstate(divide="ignore"):
            score = np.log(self.counts) + self.beta * np.log(np.maximum(s, 0.0))
        new = math.log(self.alpha) + self.beta * math.log(self.tau)
        if s.size and float(score.max()) >= new:
            return int(np.argmax(score))
        return len(self._parts)

    def add_assigned(self, k: int, part: SurfaceDensity, pose: ArrayLike) -> None:
        """Count a part assigned to prototype ``k``, or open prototype ``k = len(self)`` with it
        as its representative and ``pose (4, 4)`` as its grasp."""
        self.concentration = None  # set for planning only; a change of the counts drops it
        if k == len(self._parts):
            self._parts.append(part)
            self._grasps.append(np.array(pose, dtype=np.float64).reshape(4, 4))
            self._counts.append(1)
        elif 0 <= k < len(self._parts):
            self._counts[k] += 1
        else:
            raise ValidationError(f"prototype {k} does not exist (0 .. {len(self._parts)})")

    def set_count(self, k: int, n: int) -> None:
        """Set prototype ``k``'s count (restoring a snapshot)."""
        if not 0 <= k < len(self._parts) or n < 1:
            raise ValidationError(f"cannot set prototype {k}'s count to {n}")
        self._counts[k] = int(n)

    def merge(self, other: PrototypeDictionary) -> PrototypeDictionary:
        """A new dictionary: this one's prototypes, then ``other``'s assigned by the same rule
        (their counts carried over). Pure."""
        out = self.copy()
        for part, grasp, n in zip(other._parts, other._grasps, other._counts, strict=True):
            k = out.update(part, grasp)
            out._counts[k] += n - 1
        return out

    def copy(self) -> PrototypeDictionary:
        out = PrototypeDictionary(
            tau=self.tau,
            alpha=self.alpha,
            beta=self.beta,
            alpha0=self.alpha0,
            gripper=self.gripper,
            metadata=self.metadata,
        )
        out._parts, out._grasps, out._counts = (
            list(self._parts),
            list(self._grasps),
            list(self._counts),
        )
        out.concentration = None if self.concentration is None else self.concentration.copy()
        return out

    def _concentration(self) -> FloatArray:
        if self.concentration is None:
            return self.alpha0 + self.counts
        if self.concentration.shape != (len(self),):
            raise ValidationError(
                f"the usage concentration has {self.concentration.shape[0]} entries for "
                f"{len(self)} prototypes; set it again after changing the dictionary"
            )
        return self.concentration

    def get(self) -> dist.Dirichlet:
        """The usage posterior ``Dirichlet(alpha0 + counts)`` over the prototypes (or of the
        :attr:`concentration` set on it)."""
        self.require()
        return dist.Dirichlet(torch.tensor(self._concentration(), dtype=torch.float64))

    def usage_from_assignments(self, assignments: ArrayLike) -> dist.Dirichlet:
        """Batch fit of the usage posterior from all assignments ``(n,)`` at once."""
        z = np.asarray(assignments, dtype=np.int64).reshape(-1)
        if z.size and (z.min() < 0 or z.max() >= len(self)):
            raise ValidationError(f"assignments must lie in [0, {len(self)}), got {z.tolist()}")
        c = np.bincount(z, minlength=len(self))
        return dist.Dirichlet(torch.tensor(self.alpha0 + c, dtype=torch.float64))

    @property
    def usage(self) -> FloatArray:
        """``(K,)`` posterior mean usage of each prototype."""
        c = self._concentration()
        return c / c.sum()

    def model(self, assignments: torch.Tensor | None = None, n: int = 1) -> torch.Tensor:
        """Pyro model of prototype usage: ``pi ~ Dirichlet``, ``z_j ~ Categorical(pi)``."""
        self.require()
        conc = torch.full((len(self),), self.alpha0, dtype=torch.float64)
        pi = pyro.sample("usage", dist.Dirichlet(conc))
        size = n if assignments is None else int(assignments.shape[0])
        with pyro.plate("parts", size):
            return pyro.sample("z", dist.Categorical(pi), obs=assignments)

    # -- persistence ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain-Python form (lists of floats), JSON- and YAML-serialisable."""
        return {
            "format": _FORMAT,
            "tau": self.tau,
            "alpha": self.alpha,
            "beta": self.beta,
            "alpha0": self.alpha0,
            "gripper": self.gripper.to_dict(),
            "metadata": dict(self.metadata),
            "prototypes": [
                {
                    "count": int(n),
                    "grasp": g.tolist(),
                    "loc_h": p.loc_h,
                    "ori_h": p.ori_h,
                    "points": p.locations.tolist(),
                    "normals": p.normals.tolist(),
                    "weights": p.weights.tolist(),
                }
                for p, g, n in zip(self._parts, self._grasps, self._counts, strict=True)
            ],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PrototypeDictionary:
        if not isinstance(data, dict) or data.get("format") != _FORMAT:
            raise FileFormatError(f"not a prototype dictionary (expected format {_FORMAT!r})")
        out = cls(
            tau=data["tau"],
            alpha=data["alpha"],
            beta=data["beta"],
            alpha0=data["alpha0"],
            gripper=GripperSpec.from_dict(data["gripper"]),
            metadata=data.get("metadata") or {},
        )
        for p in data["prototypes"]:
            out._parts.append(
                SurfaceDensity(p["points"], p["normals"], p["loc_h"], p["ori_h"], p["weights"])
            )
            out._grasps.append(np.asarray(p["grasp"], dtype=np.float64).reshape(4, 4))
            out._counts.append(int(p["count"]))
        return out

    def save(self, folder: str | Path) -> Path:
        """Write ``prototypes.yaml`` (settings, counts, grasps) and ``prototypes.npz`` (kernels)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        d = self.to_dict()
        arrays: dict[str, FloatArray] = {}
        meta = []
        for i, p in enumerate(d.pop("prototypes")):
            for key in ("points", "normals", "weights"):
                arrays[f"p{i}_{key}"] = np.asarray(p.pop(key), dtype=np.float64)
            meta.append(p)
        d["prototypes"] = meta
        np.savez_compressed(folder / "prototypes.npz", **arrays)
        (folder / "prototypes.yaml").write_text(yaml.safe_dump(d, sort_keys=False))
        return folder

    @classmethod
    def load(cls, folder: str | Path | Any) -> PrototypeDictionary:
        """Read what :meth:`save` wrote (``np.load(allow_pickle=False)``)."""
        folder = Path(str(folder)) if not hasattr(folder, "joinpath") else folder
        try:
            d = yaml.safe_load(folder.joinpath("prototypes.yaml").read_text())
            with folder.joinpath("prototypes.npz").open("rb") as fh:
                z = np.load(fh, allow_pickle=False)
                for i, p in enumerate(d["prototypes"]):
                    for key in ("points", "normals", "weights"):
                        p[key] = z[f"p{i}_{key}"]
        except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as exc:
            raise FileFormatError(
                f"cannot read a prototype dictionary from {folder}: {exc}; rebuild it with "
                "scripts/make_prototypes.py"
            ) from exc
        return cls.from_dict(d)

    @classmethod
    def builtin(cls) -> PrototypeDictionary:
        """The dictionary shipped in ``kb/prototypes`` (made by ``scripts/make_prototypes.py``)."""
        return cls.load(resources.files("gxprob._kb").joinpath("prototypes"))

    @classmethod
    def from_parts(
        cls, parts: Sequence[SurfaceDensity], grasps: Sequence[Grasp | ArrayLike], **kw: Any
    ) -> PrototypeDictionary:
        """A dictionary fitted to parts taught one after the other."""
        out = cls(**kw)
        for p, g in zip(parts, grasps, strict=True):
            out.update(p, g)
        return out
