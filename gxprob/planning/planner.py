"""The task-grasp planner of paper 000 (eq. 8-11) by importance sampling over SE(3) x prototypes.

Target (eq. 8-10): ``f(x, i) = f1(x | theta, O) f2(x | i, O) 1[x feasible]`` on SE(3) (Lebesgue
measure on positions times the Haar measure on rotations, of volume ``8 pi^2``) times the prototype
ids. Feasible: the open hand clears the cloud and the support plane (:mod:`.collision`).

Proposal (population Monte Carlo with deterministic-mixture weights). Round 0 draws ``M`` centres by
pairing an object surface sample ``(p, n) ~ q`` (half of them tilted towards high ``f1``) with a
kernel ``(v, m)`` of a prototype ``i`` drawn by its usage: ``c = F(p, n) Rz(theta) F(v, m)^-1`` with
``F`` the point frame (z along the normal) and ``theta ~ U(0, 2 pi)``. Each proposal is a centre
perturbed by an SE(3) Gaussian kernel ``K`` (``sigma_t`` on the position, ``sigma_r`` on the rotation
vector). The log weight is ``log f(x_k, i_k) - log((1 / M) sum_{m: i_m = i_k} K(x_k; c_m))``: unbiased
for ``Z = int f`` for any choice of centres, so the refinement rounds resample centres from the
previous weighted particles (systematic) and shrink the kernels. The result reports the final round's
ESS and log normaliser.

Selection: a first non-maximum suppression in SE(3) (position and rotation distance, modulo the
hand's half turn about its approach axis) picks diverse candidates among the particles of all rounds
by ``f1 f2``; each is turned so that its pads lie flat on the faces it closes on
(:meth:`ObjectModel.aligned <gxprob.planning.object_model.ObjectModel.aligned>`), re-centred so
that its closing axis crosses the object's axis estimated from the view
(:meth:`ObjectModel.centred <gxprob.planning.object_model.ObjectModel.centred>`), and joined by
copies a few millimetres deeper along its approach
(:meth:`ObjectModel.advanced <gxprob.planning.object_model.ObjectModel.advanced>`); all are
ranked by ``f1`` times ``f2`` averaged over a few jittered poses (broad maxima survive execution
noise) times a lever term, and a final suppression keeps ``k``. When the top grasp's ``f1`` lies
far below the task's best admissible value, the search runs again with twice the budget
(:meth:`Planner.plan`).

Feasibility (``1[x feasible]``): the open hand, grown by ``hand_clearance``, clears the view and
its guessed far side (a half turn about the section's centre, :mod:`.section`,
:func:`~gxprob.planning.collision.symmetric_completion`) and the support plane, at the grasp and at
the pre-grasp ``pregrasp`` back along the approach and all along the path between them (the
swept boxes); the pads close on at least
``min_closing_points`` of that surface and meet it within the friction cone on both sides
(antipodal, :func:`~gxprob.planning.collision.closing_contacts`); the approach lies within
``max_view_angle`` of the line of sight (nothing behind the object is checked); with a task, the
fraction lies in the admissible range (the palm stays on the object). Round 0 draws half its pool
from antipodal pairs of the completed surface (:mod:`.antipodal`) and keeps the feasible
candidates. When no pose passes on a section that is not round (its completion is a guess), the
planner falls back to the closing test alone (the surface must still lie on both sides of the
grasp centre); on a round one it says the object is too wide.

The target's normaliser and ESS reported are those of all rounds pooled as one deterministic
mixture (AMIS-style). Measured on simulated views of 12 objects: ESS of 3-11% of 1024 proposals.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import CloudError, ValidationError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.se3 import as_pose_batch, exp_so3, inverse, log_so3, rot_z, rotation_angle
from gxprob.grasp import GraspSet
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.inference.importance import LogWeights
from gxprob.models.prototypes import PrototypeDictionary
from gxprob.models.task_constraint import TaskConstraint
from gxprob.planning.antipodal import antipodal_poses
from gxprob.planning.collision import collision_free
from gxprob.planning.config import PlannerConfig
from gxprob.planning.object_model import ObjectModel
from gxprob.planning.pose_kernels import (
    log_kernel,
    logsumexp0,
    logsumexp_pairs,
    pair_distances,
    point_frames,
    random_offsets,
    same_id_pairs,
)
from gxprob.planning.scores import CrossCorrelation, log_f1, object_density
from gxprob.planning.selection import select

__all__ = ["Planner", "PlannerConfig", "point_frames", "rotation_angle"]  # the latter re-exported

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


class Planner:
    """Plans grasps on one object view for one task (or none) with one prototype dictionary.

    Parameters
    ----------
    cloud : PointCloud
        The object's view in the world frame, with normals.
    frame : ObjectFrame
        Its object frame (g(x, O)).
    dictionary : PrototypeDictionary
        Non-empty.
    constraint : TaskConstraint, optional
        The task constraint t; ``None`` ranks by f2 alone.
    gripper : GripperSpec
    config : PlannerConfig
    plane_z : float, optional
        Height of the support plane (m); default the lowest point of the cloud.
    admissible : (float, float), optional
        With a task, f1 is zero outside this range of fractions (the palm must stay on the object,
        :meth:`ObjectRecord.admissible_fractions`); default the whole axis.
    """

    def __init__(
        self,
        cloud: PointCloud,
        frame: ObjectFrame,
        dictionary: PrototypeDictionary,
        constraint: TaskConstraint | None = None,
        *,
        gripper: GripperSpec = DEFAULT_GRIPPER,
        config: PlannerConfig | None = None,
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
        self.config = cfg = config or PlannerConfig()
        t0 = time.perf_counter()
        if not cloud.has_normals:
            if cloud.viewpoint is None:
                raise CloudError(
                    "the view has no normals and no viewpoint to orient estimated ones; give "
                    "PointCloud(points, normals=..., viewpoint=...) or estimate them first"
                )
            cloud = cloud.voxel_down_sample(0.003).estimate_normals()
        q = object_density(cloud, cfg.loc_h, cfg.ori_h, spacing=cfg.spacing)
        if len(q) < 10:
            raise CloudError(
                f"the view has {len(q)} surface kernels after voxelising at {cfg.spacing} m; "
                "capture a view that shows more of the object"
            )
        self.cloud, self.frame, self.constraint = cloud, frame, constraint
        self.gripper, self.dictionary = gripper, dictionary
        self.density = q
        self.f2 = CrossCorrelation(q, dictionary.parts, max_points=cfg.score_points)
        self.usage = dictionary.usage
        # the object beyond its visible surface, and the feasibility of a hand pose against it
        self.model = ObjectModel(
            cloud, frame, (q.locations, q.normals), gripper, cfg, plane_z=plane_z
        )
        self.setup_time = time.perf_counter() - t0

    # -- target -----------------------------------------------------------------------------------
    def _cheap(self, poses: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """``(log f1, ok)`` ``(M,)`` each: ``log f1`` is ``-inf`` outside the admissible range;
        ``ok`` also drops approaches out of view and hands whose box corners meet the plane."""
        lf1 = log_f1(self.frame, self.constraint, poses)
        if self.constraint is not None:
            y = self.frame.fraction(poses[:, :3, 3])
            lf1 = np.where((y >= self.admissible[0]) & (y <= self.admissible[1]), lf1, -np.inf)
        ok = np.isfinite(lf1)
        vp = self.cloud.viewpoint
        if self.config.max_view_angle is not None and vp is not None:
            sight = poses[:, :3, 3] - vp
            sight /= np.linalg.norm(sight, axis=1, keepdims=True)
            cos = math.cos(self.config.max_view_angle)
            ok &= np.einsum("mi,mi->m", sight, poses[:, :3, 2]) > cos
        if np.any(ok):  # the plane alone: 24 box corners per pose, cheaper than f2
            ok[ok] = collision_free(poses[ok], np.zeros((0, 3)), self.model.plane_z, self.gripper)
        return lf1, ok

    def screen(self, poses: FloatArray) -> FloatArray:
        """The cheap factors of the target, ``(M,)``: ``log f1`` (``-inf`` outside the admissible
        range), ``-inf`` where the approach is out of view or the hand box corners meet the plane."""
        lf1, ok = self._cheap(poses)
        return np.where(ok, lf1, -np.inf)

    def screened_centres(
        self, n: int, rng: np.random.Generator, pool: int = 4, defensive: float = 0.1
    ) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
        """``n`` centres resampled from a pool of ``pool * n`` candidates by their cheap factors
        (:meth:`screen`) and feasibility (the hand clears the completed cloud at the grasp and
        the pre-grasp, and closes on antipodal contacts), mixed with a ``defensive`` share drawn
        uniformly from the pool. Half the pool pairs object samples with prototype kernels (the
        paper's proposal, :meth:`pair_centres`), half closes across antipodal pairs of the
        completed cloud (:func:`~gxprob.planning.antipodal.antipodal_poses`) with a prototype drawn
        by its usage. The deterministic-mixture weights stay unbiased for any choice of centres."""
        half = pool * n // 2
        c, ids, anch = self.pair_centres(pool * n - half, rng)
        if self.config.antipodal:
            w = self._seed_weights(self.model.points, self.model.normals)
            a = antipodal_poses(
                self.model.points,
                self.model.normals,
                half,
                rng,
                weights=w,
                gripper=self.gripper,
                friction=self.config.friction,
                clearance=self.config.finger_clearance,
            )
            a_ids = rng.choice(len(self.usage), a.shape[0], p=self.usage).astype(np.int64)
            c = np.concatenate([c, a])
            ids = np.concatenate([ids, a_ids])
            anch = np.concatenate([anch, np.broadcast_to(np.eye(4), a.shape).copy()])
        s = self.screen(c)
        fin = np.isfinite(s)
        if np.any(fin):
            feasible = self.model.feasible(c[fin])
            s[np.flatnonzero(fin)[~feasible]] = -np.inf
        if not np.any(np.isfinite(s)):
            pick = rng.choice(c.shape[0], n, replace=True)
            return c[pick], ids[pick], anch[pick]
        w = np.exp(s - s[np.isfinite(s)].max())
        w = (1.0 - defensive) * w / w.sum() + defensive / w.shape[0]
        pick = rng.choice(w.shape[0], n, replace=True, p=w)
        return c[pick], ids[pick], anch[pick]

    def _seed_weights(self, points: FloatArray, normals: FloatArray) -> FloatArray:
        """Seed-point probabilities ``(P,)`` of the antipodal sampler: half uniform, half on
        points whose normals lie parallel to the support (their pairs close parallel to it, so
        the hand can come from above, as the support leaves it room to), then tilted towards
        high ``f1`` by ``task_tilt`` with a task."""
        flank = np.clip(1.0 - np.abs(normals[:, 2]), 0.0, None)
        w = 0.5 / points.shape[0] + 0.5 * flank / max(float(flank.sum()), 1e-12)
        tilt = self.config.task_tilt
        if self.constraint is None or tilt <= 0.0:
            return w
        lf = log_f1(self.frame, self.constraint, as_pose_batch(points))
        f = np.exp(lf - lf.max())
        return (1.0 - tilt) * w + tilt * w * f / float((w * f).sum())

    def evaluate(self, poses: FloatArray, ids: NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
        """``(log f1, log f2)`` ``(M,)`` each; ``log f2 = -inf`` where the hand collides."""
        lf1, ok = self._cheap(poses)
        lf2 = np.full(poses.shape[0], -np.inf)
        if np.any(ok):
            lf2[ok] = self.f2(poses[ok], ids[ok])
        ok &= np.isfinite(lf2)  # only poses that touch the surface need the collision check
        if np.any(ok):
            sub = lf2[ok]
            sub[~self.model.feasible(poses[ok])] = -np.inf
            lf2[ok] = sub
        return lf1, lf2

    def robust_log_f2(
        self, poses: FloatArray, ids: NDArray[np.int64], lf2: FloatArray, rng: np.random.Generator
    ) -> FloatArray:
        """log of f2 times feasibility averaged over ``robust_draws`` jittered copies of each
        pose (``(M,)``), an estimate of the target under execution noise: ranks broad maxima of
        f2 that stay feasible when the hand lands a few millimetres off (a pad that clears the
        surface by a millimetre, an approach that grazes an edge) above narrow ones. A jittered
        pose that is not feasible counts ``robust_infeasible`` times its f2, so that a pose all of
        whose copies fail still ranks by its shape match. Infeasible poses stay ``-inf``."""
        cfg = self.config
        S = cfg.robust_draws
        if S < 1 or poses.shape[0] == 0:
            return lf2
        # common random numbers: every pose gets the same S offsets, in its own frame, so that
        # the ranking compares poses, not the luck of their draws
        E = random_offsets(S, cfg.robust_t, cfg.robust_r, rng)
        jit = (poses[:, None] @ E[None]).reshape(-1, 4, 4)
        lj = self.f2(jit, np.repeat(ids, S))
        fin = np.isfinite(lj)
        if np.any(fin):
            feasible = np.zeros(lj.shape[0], dtype=bool)
            feasible[fin] = self.model.feasible(jit[fin])
            lj = np.where(feasible, lj, lj + math.log(cfg.robust_infeasible))
        avg = logsumexp0(lj.reshape(-1, S).T) - math.log(S)  # log of the mean over the copies
        return np.where(np.isfinite(lf2), avg, -np.inf)

    # -- proposals --------------------------------------------------------------------------------
    def pair_centres(
        self, n: int, rng: np.random.Generator, *, tilt: float | None = None
    ) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
        """``n`` centre poses from object samples paired with prototype kernels, their prototype
        ids and their anchors: the prototype point's frame in the grasp frame ``(n, 4, 4)``."""
        q, f2 = self.density, self.f2
        tilt = self.config.task_tilt if tilt is None else tilt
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

    def _sigmas(self, st: float, sr: float) -> tuple[FloatArray, FloatArray]:
        """Per-axis kernel sds in the anchor frame (z = surface normal) for the round's scale."""
        cfg = self.config
        k = st / cfg.sigma_t
        return (
            np.array([st, st, cfg.sigma_normal * k]),
            np.array([cfg.sigma_tilt * k, cfg.sigma_tilt * k, sr]),
        )

    def perturb(
        self,
        centres: FloatArray,
        st: float,
        sr: float,
        rng: np.random.Generator,
        anchors: FloatArray | None = None,
    ) -> FloatArray:
        """Draws from the SE(3) kernel around each centre ``(n, 4, 4)``.

        Isotropic (no anchors, or ``anisotropic=False``): ``R exp(sr eps)`` and ``t + st eps``.
        Anisotropic: the perturbation ``E`` acts in the anchor (contact point) frame ``A``,
        ``x = c A E A^-1``: wide along the surface and about its normal, narrow along the normal
        and in tilt, matching the ridge the target follows over a surface.
        """
        n = centres.shape[0]
        if anchors is None or not self.config.anisotropic:
            out = centres.copy()
            out[:, :3, :3] = centres[:, :3, :3] @ exp_so3(sr * rng.standard_normal((n, 3)))
            out[:, :3, 3] += st * rng.standard_normal((n, 3))
            return out
        sig_t, sig_r = self._sigmas(st, sr)
        E = random_offsets(n, sig_t, sig_r, rng)
        return centres @ anchors @ E @ inverse(anchors)

    def log_proposal(
        self,
        poses: FloatArray,
        ids: NDArray[np.int64],
        centres: FloatArray,
        cids: NDArray[np.int64],
        st: float,
        sr: float,
        anchors: FloatArray | None = None,
    ) -> FloatArray:
        """Deterministic-mixture log density ``log (1/M) sum_{m: i_m = i} K(x; c_m)``, ``(N,)``.

        Only the (pose, centre) pairs of one prototype are evaluated
        (:func:`~gxprob.planning.pose_kernels.same_id_pairs`).
        """

        n, m = same_id_pairs(ids, cids)
        if anchors is None or not self.config.anisotropic:
            angle, d2 = pair_distances(poses, centres, n, m)
            lk = log_kernel(angle, d2, st, sr)
        else:
            sig_t, sig_r = self._sigmas(st, sr)
            W = inverse(centres @ anchors)  # (M, 4, 4)
            Rw, tw, Ra, ta = W[:, :3, :3], W[:, :3, 3], anchors[:, :3, :3], anchors[:, :3, 3]
            const = -np.log(sig_t).sum() - np.log(sig_r).sum() - 3.0 * math.log(2.0 * math.pi)
            dense = np.empty((poses.shape[0], centres.shape[0]))
            rows = max(1, (1 << 18) // max(centres.shape[0], 1))
            for a in range(
                0, poses.shape[0], rows
            ):  # blocks of poses bound the (n, M, 3, 3) arrays
                Rx, tx = poses[a : a + rows, :3, :3], poses[a : a + rows, :3, 3]
                R = np.einsum("mij,njk,mkl->nmil", Rw, Rx, Ra, optimize=True)
                t = np.einsum("mij,nmj->nmi", Rw, np.einsum("nij,mj->nmi", Rx, ta) + tx[:, None])
                t += tw[None]
                w, th = log_so3(R)
                lj = 2.0 * np.log(np.sinc(th / (2.0 * math.pi)))
                dense[a : a + rows] = (
                    -0.5 * ((t / sig_t) ** 2).sum(-1)
                    - 0.5 * ((w / sig_r) ** 2).sum(-1)
                    + const
                    - lj
                )
            lk = dense[n, m]
        shape = (poses.shape[0], centres.shape[0])
        return logsumexp_pairs(lk, n, m, shape) - math.log(centres.shape[0])

    # -- planning ---------------------------------------------------------------------------------
    def plan(self, k: int = 5, proposals: int = 1024, seed: int = 0) -> GraspSet:
        """Top ``k`` grasps after importance sampling with ``proposals`` scored poses in all.

        When the top grasp's ``log f1`` lies more than ``config.escalate_f1`` below
        :meth:`best_log_f1`, the search was too thin where the task wants the hand (a narrow
        feasible band, such as a low grasp just above the table): it runs again with twice the
        budget, at most ``config.escalate`` times, and stops as soon as a run's top grasp is near
        enough. Of the runs, the one whose top grasp has the highest ``f1`` is returned; a run
        that finds no grasp at all is skipped. A grasp the geometry rules out near the mode costs
        the whole budget (1 + 2 + 4 = 7 times the first with two doublings).
        ``info["escalations"]`` counts the extra runs, ``info["proposals"]`` is the returned
        run's budget, ``info["proposals_total"]`` what all runs scored, and
        ``info["plan_time"]`` their time.
        """
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise ValidationError(f"k must be a positive integer, got {k!r}")
        if isinstance(proposals, bool) or not isinstance(proposals, int | np.integer):
            raise ValidationError(f"proposals must be an integer, got {proposals!r}")
        cfg = self.config
        if proposals < 16 * cfg.rounds:
            raise ValidationError(f"proposals must be at least {16 * cfg.rounds}, got {proposals}")
        t0 = time.perf_counter()
        best = self._plan_once(int(k), int(proposals), seed)
        runs, budget, total = 0, int(proposals), int(proposals)
        if self.constraint is not None:
            want = self.best_log_f1() - cfg.escalate_f1
            while runs < cfg.escalate and math.log(max(float(best.f1[0]), 1e-300)) < want:
                runs, budget = runs + 1, 2 * budget
                total += budget
                try:
                    again = self._plan_once(int(k), budget, seed)
                except ValidationError as exc:  # a larger search found nothing: keep the first
                    logger.info("escalated search with %d proposals failed: %s", budget, exc)
                    continue
                logger.info(
                    "top f1 %.3g far below the task's best: %d proposals gave %.3g",
                    best.f1[0],
                    budget,
                    again.f1[0],
                )
                if again.f1[0] > best.f1[0]:
                    best = again
        best.info["escalations"] = runs
        best.info["proposals_total"] = total
        best.info["plan_time"] = time.perf_counter() - t0
        return best

    def best_log_f1(self, grid: int = 201) -> float:
        """Largest ``log f1`` over the planner's admissible fractions (those ``log f1`` is cut
        to, :attr:`admissible`, within [0, 1]) on ``grid`` evenly spaced fractions; 0 without a
        task. A grasp between grid points can lie up to about 1e-3 nats above it."""
        if self.constraint is None:
            return 0.0
        lo, hi = np.clip(self.admissible, 0.0, 1.0)
        f = np.linspace(lo, hi, int(grid))
        return float(np.max(np.asarray(self.constraint.log_prob(f), dtype=np.float64)))

    def _plan_once(self, k: int, proposals: int, seed: int) -> GraspSet:
        """One importance-sampling search with ``proposals`` scored poses (see :meth:`plan`)."""
        cfg = self.config
        t0 = time.perf_counter()
        rng = np.random.default_rng(seed)
        n0 = round(int(proposals) * (cfg.first_share if cfg.rounds > 1 else 1.0))
        sizes = [n0, *_split(proposals - n0, cfg.rounds - 1)]
        centres, cids, anch = self.screened_centres(sizes[0], rng)
        st, sr = cfg.sigma_t, cfg.sigma_r
        all_x, all_i, all_f1, all_f2 = [], [], [], []
        all_c: list[tuple[FloatArray, NDArray[np.int64], float, float, FloatArray]] = []
        own: list[FloatArray] = []  # each round's log proposal density at its own particles
        rounds = []
        lw = LogWeights(np.zeros(0))
        good: tuple[FloatArray, NDArray[np.int64], LogWeights, FloatArray] | None = None
        for r, n in enumerate(sizes):
            if r > 0:
                st, sr = st * cfg.shrink, sr * cfg.shrink
                if good is None:  # nothing found yet: pair afresh instead of refining
                    centres, cids, anch = self.screened_centres(n, rng)
                else:
                    # tempered resampling keeps more of the target's modes alive; any choice of
                    # centres leaves the deterministic-mixture weights unbiased
                    tempered = LogWeights(cfg.temper * good[2].values)
                    pick = tempered.resample(n, seed=int(rng.integers(2**31)))
                    centres, cids, anch = good[0][pick], good[1][pick], good[3][pick]
            x = self.perturb(centres, st, sr, rng, anch)
            ids = cids
            all_c.append((centres, cids, st, sr, anch))
            lf1, lf2 = self.evaluate(x, ids)
            lq = self.log_proposal(x, ids, centres, cids, st, sr, anch)
            own.append(lq)
            lw = LogWeights(lf1 + lf2 - lq)
            rounds.append(
                {"n": n, "ess": lw.ess, "log_normalizer": lw.log_normalizer, "sigma_t": st}
            )
            all_x.append(x), all_i.append(ids), all_f1.append(lf1), all_f2.append(lf2)
            if np.any(np.isfinite(lw.values)):
                good = (x, ids, lw, anch)
        if good is None and not self.model.relaxed and not self.model.round_section:
            # the half-turn completion is a guess that fails on objects without that symmetry
            # (a drill, a banana); search again asking only that the pads close on the surface.
            # A round section's completion is reliable: no antipodal grasp means too wide.
            logger.info("no antipodal grasp on the completed view; relaxing to a closing test")
            self.model.relaxed = True
            try:
                return self._plan_once(k, proposals, seed)
            finally:
                self.model.relaxed = False
        if good is None and self.model.round_section:
            d = self.density.locations - self.model.section_centre
            d -= (d @ self.model.axis)[:, None] * self.model.axis
            across = 2.0 * float(np.median(np.linalg.norm(d, axis=1)))
            raise ValidationError(
                f"no antipodal grasp fits: the object's round section is about {across:.3f} m "
                f"across and the gripper's stroke is {self.gripper.stroke} m (the open pads keep "
                f"{self.config.finger_clearance} m clear of it); grasp it with a wider hand"
            )
        if good is None:
            raise ValidationError(
                "no collision-free pose matched a prototype on this view; check that the view "
                "shows the object (with normals), that the object fits the gripper's stroke "
                f"({self.gripper.stroke} m) and that the dictionary holds parts of a similar "
                "size, or raise proposals"
            )
        X, ID = np.concatenate(all_x), np.concatenate(all_i)
        LF1, LF2 = np.concatenate(all_f1), np.concatenate(all_f2)
        # all rounds as one deterministic mixture (AMIS-style reweighting of every particle)
        # (a round's own particles reuse the density computed for their weights)
        lq = np.stack(
            [
                np.concatenate(
                    [
                        own[r] if s_ == r else self.log_proposal(x_s, i_s, c, ci, s_t, s_r, an)
                        for s_, (x_s, i_s) in enumerate(zip(all_x, all_i, strict=True))
                    ]
                )
                + math.log(c.shape[0] / X.shape[0])
                for r, (c, ci, s_t, s_r, an) in enumerate(all_c)  # one term per round (a few)
            ]
        )
        pooled = LogWeights(LF1 + LF2 - logsumexp0(lq))
        best_target = float(np.max(LF1 + LF2))
        picked = select(self, X, ID, LF1, LF2, int(k), rng)
        best_target = max(best_target, picked.best)
        elapsed = time.perf_counter() - t0
        return GraspSet(
            poses=picked.poses,
            scores=np.exp(picked.log_f1 + picked.log_f2),
            f1=np.exp(picked.log_f1),
            f2=np.exp(picked.log_f2),
            fractions=self.frame.fraction(picked.poses[:, :3, 3]).reshape(-1),
            prototypes=picked.ids,
            ess=pooled.ess,
            log_normalizer=pooled.log_normalizer,
            width=self.gripper.stroke,
            info={
                "planner": "importance",
                "feasibility": "closing" if self.model.relaxed else "antipodal",
                "best_f1f2": math.exp(best_target) if np.isfinite(best_target) else 0.0,
                # what the grasps are ranked by: f1 times f2 averaged over jittered poses
                "ranking": picked.ranking.tolist(),
                "proposals": int(proposals),
                "rounds": rounds,
                "seed": int(seed),
                "plan_time": elapsed,
                "setup_time": self.setup_time,
                "config": asdict(cfg),
            },
        )


def _split(n: int, parts: int) -> list[int]:
    if parts <= 0:
        return []
    base = [n // parts] * parts
    for i in range(n - sum(base)):
        base[i] += 1
    return base
