"""The task-grasp planner of Hjelm et al. 2014 (eq. 8-11): a thin facade over target, sampler and selection.

``Planner(cloud, frame, dictionary, constraint, gripper=..., config=...).plan(k, proposals, seed)``
builds the target of the view (:class:`~gxprob.planning.target.PlanTarget`: ``f1 f2 1[feasible]``),
draws particles with a sampler (:class:`~gxprob.planning.samplers.ImportanceSampler` by default,
any :class:`~gxprob.planning.samplers.Sampler`), picks ``k`` grasps
(:func:`~gxprob.planning.selection.select`) and escalates when the search falls short:

* no feasible pose on a section that is not round (its half-turn completion is a guess): the same
  search again on the relaxed target (:meth:`PlanTarget.relax`: the pads need only close on
  surface on both sides); on a round section no antipodal grasp means the object is too wide;
* the top grasp's ``f1`` far below the task's best admissible value: the whole search again with
  twice the budget, up to ``config.escalation.escalate`` times, keeping the run with the best top
  ``f1`` (:meth:`Planner.plan`).

Measured on simulated views of 12 objects: ESS of 3-11% of 1024 proposals.
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gxprob._validate import seed_value
from gxprob.errors import ValidationError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.se3 import rotation_angle
from gxprob.grasp import GraspSet
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.models.prototypes import PrototypeDictionary
from gxprob.models.task_constraint import TaskConstraint
from gxprob.planning import proposal as _proposal
from gxprob.planning.config import PlannerConfig
from gxprob.planning.pose_kernels import (
    point_frames,
)
from gxprob.planning.samplers import ImportanceSampler, Particles, Sampler
from gxprob.planning.selection import robust_log_f2, select
from gxprob.planning.target import Centres, PlanTarget

__all__ = [
    "MAX_PROPOSALS",
    "SEARCH_SHARE",
    "Planner",
    "PlannerConfig",
    "budget_seconds",
    "point_frames",
    "rotation_angle",
]  # PlannerConfig, point_frames and rotation_angle re-exported

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

MAX_PROPOSALS = 2**14
"""The most poses one plan may score (16,384): the proposal density's traces are a matrix of the
pooled rounds' poses by their centres, 8 bytes an entry (about 2 GB at this ceiling, 8 MB at the
default 1,024)."""

SEARCH_SHARE = 0.7
"""Share of a plan's time budget (``budget_ms``) the sampler may use; the selection (centring,
the robust re-ranking) takes the rest: 15-30 % of a plan on the simulated views of session 6."""


def budget_seconds(budget_ms: Any) -> float:
    """``budget_ms`` in seconds, or a ValidationError saying what to give."""
    if isinstance(budget_ms, bool) or not isinstance(budget_ms, int | float | np.number):
        raise ValidationError(f"budget_ms must be a number of milliseconds, got {budget_ms!r}")
    if not (math.isfinite(float(budget_ms)) and float(budget_ms) > 0.0):
        raise ValidationError(f"budget_ms must be a positive finite number, got {budget_ms!r}")
    return float(budget_ms) / 1e3


def search(
    target: PlanTarget,
    sampler: Sampler,
    budget: int,
    seed: int,
    deadline: float | None = None,
) -> tuple[PlanTarget, Particles, np.random.Generator]:
    """One search: ``sampler`` on ``target``, then on the relaxed target when nothing is feasible
    and the section is not round (each from a fresh generator seeded by ``seed``). With a
    ``deadline`` (``time.perf_counter()``) the sampler stops drawing once it has passed
    (:attr:`Particles.completed`).

    Returns the target searched last, its particles and the generator (for the selection).

    Raises
    ------
    ValidationError
        No feasible pose (on a round section: the object is too wide for the gripper).
    """

    def draw(t: PlanTarget, rng: np.random.Generator) -> Particles:
        if deadline is None:
            return sampler.sample(t, budget, rng)
        return sampler.sample(t, budget, rng, deadline=deadline)  # type: ignore[call-arg]

    rng = np.random.default_rng(seed)
    particles = draw(target, rng)
    model = target.model
    if not particles.found and not target.relaxed and not model.round_section:
        # the half-turn completion is a guess that fails on objects without that symmetry
        # (a drill, a banana); search again asking only that the pads close on the surface.
        # A round section's completion is reliable: no antipodal grasp means too wide.
        logger.info("no antipodal grasp on the completed view; relaxing to a closing test")
        target = target.relax()
        rng = np.random.default_rng(seed)
        particles = draw(target, rng)
    if not particles.found and model.round_section:
        d = target.density.locations - model.section_centre
        d -= (d @ model.axis)[:, None] * model.axis
        across = 2.0 * float(np.median(np.linalg.norm(d, axis=1)))
        raise ValidationError(
            f"no antipodal grasp fits: the object's round section is about {across:.3f} m "
            f"across and the gripper's stroke is {target.gripper.stroke} m (the open pads keep "
            f"{target.config.feasibility.finger_clearance} m clear of it); grasp it with a "
            "wider hand"
        )
    if not particles.found:
        raise ValidationError(
            "no collision-free pose matched a prototype on this view; check that the view "
            "shows the object (with normals), that the object fits the gripper's stroke "
            f"({target.gripper.stroke} m) and that the dictionary holds parts of a similar "
            "size, or raise proposals"
        )
    return target, particles, rng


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
        The hand (``kb.gripper`` through the knowledge base); required (omitting it is
        deprecated and falls back to the reference hand for one release).
    config : PlannerConfig
    plane_z : float, optional
        Height of the support plane (m); default the lowest point of the cloud.
    admissible : (float, float), optional
        With a task, f1 is zero outside this range of fractions (the palm must stay on the object,
        :meth:`ObjectRecord.admissible_fractions`); default the whole axis.
    sampler : Sampler, optional
        Default: :class:`ImportanceSampler` with ``config.proposal``.
    log_prior : callable, optional
        An extra ranking term of the selection, ``log_prior(poses (M, 4, 4), ids (M,)) -> (M,)``
        (:meth:`PlanTarget.with_prior`), such as the knowledge base's log success probability.
    candidates : (poses (S, 4, 4), ids (S,)), optional
        Poses the selection considers beside the sampler's (:meth:`PlanTarget.with_prior`), such
        as the grasps that succeeded on this object before.
    """

    def __init__(
        self,
        cloud: PointCloud,
        frame: ObjectFrame,
        dictionary: PrototypeDictionary,
        constraint: TaskConstraint | None = None,
        *,
        gripper: GripperSpec | None = None,
        config: PlannerConfig | None = None,
        plane_z: float | None = None,
        admissible: tuple[float, float] = (0.0, 1.0),
        sampler: Sampler | None = None,
        log_prior: Callable[[FloatArray, NDArray[np.int64]], FloatArray] | None = None,
        candidates: tuple[FloatArray, NDArray[np.int64]] | None = None,
    ) -> None:
        if gripper is None:  # release 0.2 defaulted to the reference hand
            warnings.warn(
                "Planner without gripper= is deprecated; pass the hand explicitly (kb.gripper, "
                "or gxprob.hand.DEFAULT_GRIPPER for the reference hand)",
                DeprecationWarning,
                stacklevel=2,
            )
            gripper = DEFAULT_GRIPPER
        self.config = cfg = config or PlannerConfig()
        self.target = PlanTarget(
            cloud,
            frame,
            dictionary,
            constraint,
            gripper=gripper,
            config=cfg,
            plane_z=plane_z,
            admissible=admissible,
        ).with_prior(log_prior, candidates)
        self.sampler: Sampler = sampler or ImportanceSampler(cfg.proposal)

    # -- the target's parts, read through ---------------------------------------------------------
    @property
    def model(self) -> Any:
        """The object model of the view (:class:`~gxprob.planning.object_model.ObjectModel`)."""
        return self.target.model

    @property
    def frame(self) -> ObjectFrame:
        return self.target.frame

    @property
    def cloud(self) -> PointCloud:
        return self.target.cloud

    @property
    def constraint(self) -> TaskConstraint | None:
        return self.target.constraint

    @property
    def gripper(self) -> GripperSpec:
        return self.target.gripper

    @property
    def dictionary(self) -> PrototypeDictionary:
        return self.target.dictionary

    @property
    def admissible(self) -> tuple[float, float]:
        return self.target.admissible

    @property
    def setup_time(self) -> float:
        return self.target.setup_time

    def best_log_f1(self, grid: int = 201) -> float:
        """See :meth:`PlanTarget.best_log_f1`."""
        return self.target.best_log_f1(grid)

    # -- planning ---------------------------------------------------------------------------------
    def plan(
        self,
        k: int = 5,
        proposals: int = 1024,
        seed: int = 0,
        *,
        budget_ms: float | None = None,
        start: float | None = None,
    ) -> GraspSet:
        """Top ``k`` grasps after sampling with ``proposals`` scored poses in all.

        When the top grasp's ``log f1`` lies more than ``config.escalation.escalate_f1`` below
        :meth:`best_log_f1`, the search was too thin where the task wants the hand (a narrow
        feasible band, such as a low grasp just above the table): it runs again with twice the
        budget, at most ``config.escalation.escalate`` times, and stops as soon as a run's top
        grasp is near enough. Of the runs, the one whose top grasp has the highest ``f1`` is
        returned; a run that finds no grasp at all is skipped. A grasp the geometry rules out
        near the mode costs the whole budget (1 + 2 + 4 = 7 times the first with two doublings).
        ``info["escalations"]`` counts the extra runs, ``info["proposals"]`` is the returned
        run's budget, ``info["proposals_total"]`` what all runs scored, and
        ``info["plan_time"]`` their time.

        Anytime: with ``budget_ms`` the plan returns within about that many milliseconds from
        ``start`` (a ``time.perf_counter()`` value; default: now), with the best grasps found
        by then. The sampler stops drawing at :data:`SEARCH_SHARE` of the budget (the selection
        needs the rest), after at least its first round; no escalation starts past that point.
        ``info["budget_ms"]`` echoes the budget, ``info["search_completed"]`` is the share of
        the returned run's proposals that were drawn (1.0: the whole search) and
        ``info["within_budget"]`` whether ``plan_time`` (from ``start``) kept to it. The sampler
        must take ``deadline=`` (both of gxprob's do).
        """
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise ValidationError(f"k must be a positive integer, got {k!r}")
        if isinstance(proposals, bool) or not isinstance(proposals, int | np.integer):
            raise ValidationError(f"proposals must be an integer, got {proposals!r}")
        least = getattr(self.sampler, "min_budget", lambda: 1)()
        if not least <= proposals <= MAX_PROPOSALS:
            raise ValidationError(
                f"proposals must lie in [{least}, {MAX_PROPOSALS}] (the planner's memory grows "
                f"with their square), got {proposals}"
            )
        seed = seed_value(seed)
        esc = self.config.escalation
        t0 = time.perf_counter() if start is None else float(start)
        deadline = None if budget_ms is None else t0 + SEARCH_SHARE * budget_seconds(budget_ms)
        best = self._plan_once(int(k), int(proposals), seed, deadline)
        runs, budget, total = 0, int(proposals), int(proposals)
        if self.target.constraint is not None:
            want = self.target.best_log_f1() - esc.escalate_f1
            while runs < esc.escalate and math.log(max(float(best.f1[0]), 1e-300)) < want:
                if deadline is not None and time.perf_counter() > deadline:
                    break
                runs, budget = runs + 1, 2 * budget
                total += budget
                try:
                    again = self._plan_once(int(k), budget, seed, deadline)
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
        if budget_ms is not None:
            best.info["budget_ms"] = float(budget_ms)
            best.info["within_budget"] = best.info["plan_time"] <= budget_seconds(budget_ms)
        return best

    def _plan_once(
        self, k: int, proposals: int, seed: int, deadline: float | None = None
    ) -> GraspSet:
        """One search and selection with ``proposals`` scored poses (see :meth:`plan`)."""
        t0 = time.perf_counter()
        target, particles, rng = search(self.target, self.sampler, proposals, seed, deadline)
        best_target = particles.best
        picked = select(target, particles, int(k), rng)
        best_target = max(best_target, picked.best)
        lw = particles.log_weights
        return GraspSet(
            poses=picked.poses,
            scores=np.exp(picked.log_f1 + picked.log_f2),
            f1=np.exp(picked.log_f1),
            f2=np.exp(picked.log_f2),
            fractions=target.frame.fraction(picked.poses[:, :3, 3]).reshape(-1),
            prototypes=picked.ids,
            ess=math.nan if lw is None else lw.ess,
            log_normalizer=math.nan if lw is None else lw.log_normalizer,
            width=target.gripper.stroke,
            info={
                "planner": self.sampler.name,
                "feasibility": "closing" if target.relaxed else "antipodal",
                "best_f1f2": math.exp(best_target) if np.isfinite(best_target) else 0.0,
                # what the grasps are ranked by: f1 times f2 averaged over jittered poses
                "ranking": picked.ranking.tolist(),
                "proposals": int(proposals),
                **({} if deadline is None else {"search_completed": particles.completed}),
                "rounds": particles.rounds,
                "seed": int(seed),
                "plan_time": time.perf_counter() - t0,
                "setup_time": target.setup_time,
                "config": asdict(self.config),
            },
        )

    # -- release 0.2 names, kept one release ------------------------------------------------------
    def __getattr__(self, name: str) -> Any:
        old = _DEPRECATED.get(name)
        if old is None or name.startswith("__"):
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        warnings.warn(
            f"Planner.{name} is deprecated; use {old[0]} (the old name goes in the next release)",
            DeprecationWarning,
            stacklevel=2,
        )
        return old[1](self)


def _pair_centres(p: Planner) -> Any:
    def pair_centres(n: int, rng: np.random.Generator, *, tilt: float | None = None) -> Centres:
        t = p.config.proposal.task_tilt if tilt is None else tilt
        return p.target.pair_centres(n, rng, tilt=t)

    return pair_centres


def _proposal_of(p: Planner) -> ImportanceSampler:
    return p.sampler if isinstance(p.sampler, ImportanceSampler) else ImportanceSampler()


_DEPRECATED: dict[str, tuple[str, Any]] = {
    "density": ("Planner.target.density", lambda p: p.target.density),
    "f2": ("Planner.target.f2 (or target.log_f2)", lambda p: p.target.f2),
    "usage": ("Planner.target.usage", lambda p: p.target.usage),
    "screen": ("Planner.target.screen", lambda p: p.target.screen),
    "evaluate": ("Planner.target.evaluate", lambda p: p.target.evaluate),
    "pair_centres": ("Planner.target.pair_centres", _pair_centres),
    "robust_log_f2": (
        "gxprob.planning.selection.robust_log_f2(target, ...)",
        lambda p: lambda *a: robust_log_f2(p.target, *a),
    ),
    "screened_centres": (
        "ImportanceSampler.screened_centres(target, ...)",
        lambda p: lambda *a, **kw: _proposal_of(p).screened_centres(p.target, *a, **kw),
    ),
    "perturb": (
        "gxprob.planning.proposal.perturb(config.proposal, ...)",
        lambda p: lambda *a: _proposal.perturb(p.config.proposal, *a),
    ),
    "log_proposal": (
        "gxprob.planning.proposal.log_proposal(config.proposal, ...)",
        lambda p: lambda *a: _proposal.log_proposal(p.config.proposal, *a),
    ),
    "_sigmas": (
        "gxprob.planning.proposal.kernel_sds(config.proposal, ...)",
        lambda p: lambda st, sr: _proposal.kernel_sds(p.config.proposal, st, sr),
    ),
}
