"""The planner's target on one view (Hjelm et al. 2014, eq. 8-10), and the ingredients of its proposals.

``f(x, i) = f1(x | theta, O) f2(x | i, O) 1[x feasible]`` on SE(3) (Lebesgue measure on positions
times the Haar measure on rotations) times the prototype ids:

* :meth:`PlanTarget.log_f1`: the task constraint at the grasp's main-axis fraction, ``-inf``
  outside the admissible fractions (the palm stays on the object);
* :meth:`PlanTarget.log_f2`: the SE(3) cross-correlation of a prototype with the object's surface
  density (:class:`~gxprob.distributions.cross_correlation.CrossCorrelation`);
* :meth:`PlanTarget.feasible`: the open hand clears the completed view and the support, and its
  pads close on antipodal contacts (:class:`~gxprob.planning.object_model.ObjectModel`); a
  *relaxed* target asks only that the pads close on surface on both sides
  (:meth:`PlanTarget.relax`, the fallback where the half-turn completion is a guess).

:meth:`PlanTarget.evaluate` puts them together in the order that skips work (cheap factors first,
collision last). The samplers (:mod:`gxprob.planning.samplers`) draw from the target's proposal
ingredients: object samples paired with prototype kernels (:meth:`PlanTarget.pair_centres`) and
hands closing across antipodal pairs of the completed cloud (:meth:`PlanTarget.antipodal_centres`).
A target is immutable once built: relaxing it returns a new target sharing the heavy parts.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.distributions.cross_correlation import CrossCorrelation
from gxprob.errors import CloudError, ValidationError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.se3 import as_pose_batch, inverse, rot_z, validate_pose
from gxprob.hand import GripperSpec
from gxprob.models.prototypes import PrototypeDictionary
from gxprob.models.task_constraint import TaskConstraint
from gxprob.planning.antipodal import antipodal_poses
from gxprob.planning.collision import collision_free, lowest_corner_z
from gxprob.planning.config import PlannerConfig
from gxprob.planning.object_model import ObjectModel
from gxprob.planning.pose_kernels import point_frames
from gxprob.planning.scores import log_f1, object_density

__all__ = ["Centres", "PlanTarget"]

FloatArray = NDArray[np.float64]
Centres = tuple[FloatArray, NDArray[np.int64], FloatArray]
"""Centre poses ``(n, 4, 4)``, their prototype ids ``(n,)`` and anchors ``(n, 4, 4)``."""


class PlanTarget:
    """The target ``f1 f2 1[feasible]`` of one view, one task (or none) and one dictionary.

    Parameters
    ----------
    cloud : PointCloud
        The object's view in the world frame, with normals (or a viewpoint to estimate them).
    frame : ObjectFrame
        Its object frame (g(x, O)).
    dictionary : PrototypeDictionary
        Non-empty.
    constraint : TaskConstraint, optional
        The task constraint t; ``None``: ``f1 = 1``.
    gripper : GripperSpec
    config : PlannerConfig
        Its ``density`` and ``feasibility`` groups (and the object model's selection geometry).
    plane_z : float, optional
        Height of the support plane (m); default the bottom of the completed object.
    admissible : (float, float)
        With a task, f1 is zero outside this range of fractions
        (:meth:`ObjectRecord.admissible_fractions`).
    """

    def __init__(
        self,
        cloud: PointCloud,
        frame: ObjectFrame,
        dictionary: PrototypeDictionary,
        constraint: TaskConstraint | None,
        *,
        gripper: GripperSpec,
        config: PlannerConfig,
        plane_z: float | None = None,
        admissible: tuple[float, float] = (0.0, 1.0),
    ) -> None:
        lo, hi = (float(v) for v in admissible)
        if not (0.0 <= lo <= hi <= 1.0):
            raise ValidationError(f"admissible must satisfy 0 <= lo <= hi <= 1, got {admissible!r}")
        # a one-point range (an object shorter than the palm) keeps a band of half a palm step
        self.admissible = (lo - 0.02, hi + 0.02) if hi - lo < 0.04 else (lo, hi)
        if not isinstance(dictionary, PrototypeDictionary):
            raise ValidationError(
                f"dictionary must be a PrototypeDictionary, got {type(dictionary).__name__}"
            )
        dictionary.require()
        if not isinstance(cloud, PointCloud):
            raise ValidationError(f"plan needs a PointCloud view, got {type(cloud).__name__}")
        self.config = config
        dens = config.density
        t0 = time.perf_counter()
        if not cloud.has_normals:
            if cloud.viewpoint is None:
                raise CloudError(
                    "the view has no normals and no viewpoint to orient estimated ones; give "
                    "PointCloud(points, normals=..., viewpoint=...) or estimate them first"
                )
            cloud = cloud.voxel_down_sample(0.003).estimate_normals()
        q = object_density(cloud, dens.loc_h, dens.ori_h, spacing=dens.spacing)
        if len(q) < 10:
            raise CloudError(
                f"the view has {len(q)} surface kernels after voxelising at {dens.spacing} m; "
                "capture a view that shows more of the object"
            )
        self.cloud, self.frame, self.constraint = cloud, frame, constraint
        self.gripper, self.dictionary = gripper, dictionary
        self.density = q
        self.f2 = CrossCorrelation(q, dictionary.parts, max_points=dens.score_points)
        self.usage = dictionary.usage
        # the object beyond its visible surface, and the feasibility of a hand pose against it
        self.model = ObjectModel(
            cloud, frame, (q.locations, q.normals), gripper, config, plane_z=plane_z
        )
        self._relaxed = False
        #: an extra ranking term ``log_prior(poses (M, 4, 4), ids (M,)) -> (M,)`` of the selection
        #: (:meth:`with_prior`), None for the planner of Hjelm et al. 2014 alone
        self.log_prior: Callable[[FloatArray, NDArray[np.int64]], FloatArray] | None = None
        #: poses ``(S, 4, 4)`` and prototype ids ``(S,)`` the selection considers beside the
        #: sampler's (:meth:`with_prior`), None for none
        self.candidates: tuple[FloatArray, NDArray[np.int64]] | None = None
        self.setup_time = time.perf_counter() - t0

    @property
    def relaxed(self) -> bool:
        """Whether :meth:`feasible` asks only that the pads close on surface (no friction cone)."""
        return self._relaxed

    def with_prior(
        self,
        log_prior: Callable[[FloatArray, NDArray[np.int64]], FloatArray] | None,
        candidates: tuple[ArrayLike, ArrayLike] | None = None,
    ) -> PlanTarget:
        """The same target whose selection also ranks by ``log_prior(poses, ids) -> (M,)`` (a
        new object; this one is unchanged): the knowledge base's log success probability of a
        grasp (:mod:`gxprob.knowledge.planning`). The sampler's target and its weights stay
        ``f1 f2``; the prior reorders the candidates it found, and ``candidates`` (poses
        ``(S, 4, 4)``, prototype ids ``(S,)``: the grasps that succeeded on the object before,
        in this view's frame) join them in the selection, scored like the sampler's."""
        out = copy.copy(self)
        out.log_prior = log_prior
        out.candidates = None
        if candidates is not None:
            poses = validate_pose(candidates[0]).reshape(-1, 4, 4)
            ids = np.asarray(candidates[1], dtype=np.int64).reshape(-1)
            if ids.shape != (poses.shape[0],) or np.any((ids < 0) | (ids >= len(self.dictionary))):
                raise ValidationError(
                    f"candidates need one prototype id of the dictionary (0 .. "
                    f"{len(self.dictionary) - 1}) per pose; got {ids.shape[0]} ids for "
                    f"{poses.shape[0]} poses"
                )
            out.candidates = (poses, ids) if len(ids) else None
        return out

    def relax(self) -> PlanTarget:
        """The same target with the relaxed closing test (a new object; this one is unchanged)."""
        out = copy.copy(self)
        out._relaxed = True
        return out

    # -- the factors ------------------------------------------------------------------------------
    def log_f1(self, poses: FloatArray) -> FloatArray:
        """``log f1`` ``(M,)`` of poses ``(M, 4, 4)``; ``-inf`` outside the admissible range."""
        lf1 = log_f1(self.frame, self.constraint, poses)
        if self.constraint is not None:
            y = self.frame.fraction(poses[:, :3, 3])
            lf1 = np.where((y >= self.admissible[0]) & (y <= self.admissible[1]), lf1, -np.inf)
        return lf1

    def log_f2(self, poses: FloatArray, prototypes: NDArray[np.int64]) -> FloatArray:
        """``log f2`` ``(M,)`` of poses ``(M, 4, 4)`` with prototype ids ``(M,)`` (no feasibility)."""
        return self.f2(poses, prototypes)

    def feasible(self, poses: FloatArray, *, relaxed: bool | None = None) -> NDArray[np.bool_]:
        """``(M,)`` True where the hand clears the completed view and the plane along its
        approach and closes on the surface (antipodal, or on both sides when ``relaxed``;
        default: :attr:`relaxed`)."""
        return self.model.feasible(poses, relaxed=self._relaxed if relaxed is None else relaxed)

    def _cheap(self, poses: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """``(log f1, ok)`` ``(M,)`` each: ``ok`` also drops approaches out of view and hands
        whose box corners meet the plane."""
        lf1 = self.log_f1(poses)
        ok = np.isfinite(lf1)
        vp = self.cloud.viewpoint
        max_view = self.config.feasibility.max_view_angle
        if max_view is not None and vp is not None:
            sight = poses[:, :3, 3] - vp
            sight /= np.linalg.norm(sight, axis=1, keepdims=True)
            cos = math.cos(max_view)
            ok &= np.einsum("mi,mi->m", sight, poses[:, :3, 2]) > cos
        if np.any(ok):  # the plane alone: 24 box corners per pose, cheaper than f2
            ok[ok] = collision_free(poses[ok], np.zeros((0, 3)), self.model.plane_z, self.gripper)
        return lf1, ok

    def lifted(self, poses: FloatArray, max_lift: float = 0.02) -> FloatArray:
        """Poses whose open hand dips into the support plane by at most ``max_lift`` (m), raised
        straight up until every box corner clears it (by the collision test's 3 mm and 1 mm
        more); the others as they are. A grasp on an object lower than the pads reach below
        the closing line (a pencil, a spoon lying on the table) holds it with the pads' lower
        part, as a person's fingertips stop at the table; a proposal drawn at the object's
        centre height would otherwise meet the table and never be scored.

        Parameters
        ----------
        poses : (M, 4, 4) float array
        max_lift : float

        Returns
        -------
        (M, 4, 4) float array
        """
        out = np.array(poses, dtype=np.float64, copy=True)
        deficit = -self.plane_margin(out)
        up = (deficit > 0.0) & (deficit <= float(max_lift))
        out[up, 2, 3] += deficit[up]
        return out

    @property
    def low(self) -> bool:
        """Whether the object stands lower above its support than the pads are deep: a hand
        from above then meets the support before its pads pass the object's widest line, and
        :meth:`lifted` and :meth:`down_to_support` apply (a pencil, a spoon, a key)."""
        top = float(self.model.points[:, 2].max(initial=-np.inf))
        top = max(top, float(self.cloud.points[:, 2].max()))
        return top - self.model.plane_z < self.gripper.pad_depth

    def plane_margin(self, poses: FloatArray) -> FloatArray:
        """``(M,)`` height (m) of the open hand's lowest box corner above the support plane, less
        the collision test's 3 mm clearance and 1 mm more: negative where the hand meets it."""
        from gxprob.hand import hand_boxes

        if poses.shape[0] == 0:
            return np.zeros(0)
        return lowest_corner_z(poses, hand_boxes(self.gripper)) - (self.model.plane_z + 0.004)

    def down_to_support(self, poses: FloatArray, max_advance: float) -> FloatArray:
        """Poses approaching from above (at least 60 degrees down) moved along their approach
        until the fingertips stand just clear of the support, by at most ``max_advance`` (m);
        the others as they are. A hand closing on an object lower than its pads holds it best
        with the fingertips as deep as the table lets them (past a rod's widest line), which
        the fixed steps of the deeper copies miss by up to a step."""
        a_z = poses[:, 2, 2]
        room = self.plane_margin(poses)
        down = (a_z < -0.5) & (room > 0.0)
        d = np.where(down, np.minimum(room / np.maximum(-a_z, 1e-9), float(max_advance)), 0.0)
        return self.model.advanced(poses, d)

    def screen(self, poses: FloatArray) -> FloatArray:
        """The cheap factors of the target, ``(M,)``: ``log f1`` (``-inf`` outside the admissible
        range), ``-inf`` where the approach is out of view or the hand box corners meet the plane."""
        lf1, ok = self._cheap(poses)
        return np.where(ok, lf1, -np.inf)

    def evaluate(self, poses: FloatArray, ids: NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
        """``(log f1, log f2)`` ``(M,)`` each; ``log f2 = -inf`` where the hand is not feasible."""
        lf1, ok = self._cheap(poses)
        lf2 = np.full(poses.shape[0], -np.inf)
        if np.any(ok):
            lf2[ok] = self.f2(poses[ok], ids[ok])
        ok &= np.isfinite(lf2)  # only poses that touch the surface need the collision check
        if np.any(ok):
            sub = lf2[ok]
            sub[~self.feasible(poses[ok])] = -np.inf
            lf2[ok] = sub
        return lf1, lf2

    def best_log_f1(self, grid: int = 201) -> float:
        """Largest ``log f1`` over the admissible fractions (:attr:`admissible`, within [0, 1])
        on ``grid`` evenly spaced fractions; 0 without a task. A grasp between grid points can
        lie up to about 1e-3 nats above it."""
        if self.constraint is None:
            return 0.0
        lo, hi = np.clip(self.admissible, 0.0, 1.0)
        f = np.linspace(lo, hi, int(grid))
        return float(np.max(np.asarray(self.constraint.log_prob(f), dtype=np.float64)))

    # -- proposal ingredients ---------------------------------------------------------------------
    def pair_centres(self, n: int, rng: np.random.Generator, *, tilt: float = 0.0) -> Centres:
        """``n`` centre poses from object samples paired with prototype kernels, their prototype
        ids and their anchors (the prototype point's frame in the grasp frame): ``c = F(p, n)
        Rz(theta) F(v, m)^-1`` with ``(p, n) ~ q`` (a ``tilt`` share in proportion to ``f1``),
        ``(v, m)`` a kernel of a prototype drawn by its usage and ``theta ~ U(0, 2 pi)``."""
        q, f2 = self.density, self.f2
        w = q.weights
        if self.constraint is not None and tilt > 0.0:
            lf = log_f1(self.frame, self.constraint, as_pose_batch(q.locations))
            f = np.exp(lf - lf.max())
            w = (1.0 - tilt) * w + tilt * f / f.sum()
        j = rng.choice(len(q), n, p=w / w.sum())
        p = q.locations[j] + q.loc_h * rng.standard_normal((n, 3))
        obj = point_frames(p, q.normals[j])
        ids = rng.choice(len(self.usage), n, p=self.usage)
        u = np.exp(f2.log_u[ids])  # (n, L) kernel weights of each drawn prototype
        cdf = np.cumsum(u, axis=1)
        ell = (rng.random((n, 1)) * cdf[:, -1:] > cdf).sum(axis=1)
        ell = np.minimum(ell, u.shape[1] - 1)
        proto = point_frames(f2.points[ids, ell], f2.normals[ids, ell])
        rz = rot_z(rng.uniform(0.0, 2.0 * math.pi, n))
        return obj @ rz @ inverse(proto), ids.astype(np.int64), proto

    def antipodal_centres(self, n: int, rng: np.random.Generator, *, tilt: float = 0.0) -> Centres:
        """Up to ``n`` hands closing across antipodal pairs of the completed cloud
        (:func:`~gxprob.planning.antipodal.antipodal_poses`, seeds by :meth:`seed_weights`), a
        prototype drawn by its usage for each, identity anchors."""
        fz = self.config.feasibility
        w = self.seed_weights(tilt)
        a = antipodal_poses(
            self.model.points,
            self.model.normals,
            n,
            rng,
            weights=w,
            gripper=self.gripper,
            friction=fz.friction,
            clearance=fz.finger_clearance,
            index=self.model.wall_index(),
        )
        ids = rng.choice(len(self.usage), a.shape[0], p=self.usage).astype(np.int64)
        return a, ids, np.broadcast_to(np.eye(4), a.shape).copy()

    def seed_weights(self, tilt: float = 0.0) -> FloatArray:
        """Seed-point probabilities ``(P,)`` of the antipodal sampler on the completed cloud:
        half uniform, half on points whose normals lie parallel to the support (their pairs close
        parallel to it, so the hand can come from above), then tilted towards high ``f1`` by
        ``tilt`` with a task."""
        points, normals = self.model.points, self.model.normals
        flank = np.clip(1.0 - np.abs(normals[:, 2]), 0.0, None)
        w = 0.5 / points.shape[0] + 0.5 * flank / max(float(flank.sum()), 1e-12)
        if self.constraint is None or tilt <= 0.0:
            return w
        lf = log_f1(self.frame, self.constraint, as_pose_batch(points))
        f = np.exp(lf - lf.max())
        return (1.0 - tilt) * w + tilt * w * f / float((w * f).sum())
