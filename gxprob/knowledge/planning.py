"""``plan(kb, obj, task)``: the knowledge base's planning query (Hjelm et al. 2014, eq. 8-11).

The wiring between the knowledge base and the planner: the object's latest view and frame, the
task's constraint, the admissible fractions for ``kb.gripper`` and the knowledge base's own
prototype dictionary go into a :class:`~gxprob.planning.planner.Planner`;
:meth:`KnowledgeBase.plan` calls :func:`plan`.

The evidence of trials closes the loop: when the knowledge base holds trials of the task, the
planner's selection ranks its candidates by ``f1 f2`` times the posterior predictive success of
their prototype and pose (:mod:`gxprob.models.grasp_success`; the target's ``log_prior``), or,
with ``explore=True``, times a draw from that posterior (Thompson sampling, for practice).
Without such evidence the plan is the planner's own, to the bit. Every grasp of a
task's plan carries its provenance (``Grasp.info["provenance"]``: the knowledge base, object,
task, prototype, planner seed and pose features), so that ``kb.record_trial(scene.trial(g, task))``
attributes the outcome.
Moved here from ``gxprob.planning.api`` (which planning, below the knowledge base, must not
call back into); the old module name warns for one release.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from gxprob._validate import seed_value
from gxprob.errors import ValidationError
from gxprob.grasp import PROVENANCE, GraspSet
from gxprob.knowledge.prototype_book import builtin_dictionary  # re-exported: its old home
from gxprob.models.grasp_success import (
    GraspSuccess,
    frame_symmetries,
    local_pose,
    pose_features,
)
from gxprob.models.prototypes import PrototypeDictionary
from gxprob.planning.config import PlannerConfig
from gxprob.planning.planner import MAX_PROPOSALS, Planner, budget_seconds
from gxprob.planning.samplers import Sampler

if TYPE_CHECKING:
    from gxprob.knowledge.base import KnowledgeBase
    from gxprob.knowledge.records import ObjectRecord

__all__ = ["builtin_dictionary", "plan"]

logger = logging.getLogger(__name__)


def _checked(
    seed: object, proposals: object, explore: object, budget_ms: object, sampler: object
) -> int:
    """The seed, once the arguments of :func:`plan` are known good (ValidationErrors first: no
    work is done on bad ones)."""
    if not isinstance(explore, bool):
        raise ValidationError(f"explore must be True or False, got {explore!r}")
    if budget_ms is not None:
        budget_seconds(budget_ms)
    if sampler is not None and not callable(getattr(sampler, "sample", None)):
        raise ValidationError(
            f"sampler must have sample(target, budget, rng), got {type(sampler).__name__}; use "
            "gxprob.planning.samplers.ImportanceSampler() or MonteCarloSampler()"
        )
    checked = seed_value(seed)
    if isinstance(proposals, bool) or not isinstance(proposals, int | np.integer):
        raise ValidationError(f"proposals must be an integer, got {proposals!r}")
    if not 1 <= int(proposals) <= MAX_PROPOSALS:
        raise ValidationError(f"proposals must lie in [1, {MAX_PROPOSALS}], got {proposals}")
    return checked


def plan(
    kb: KnowledgeBase,
    obj: ObjectRecord | str | int,
    task: str | None = None,
    k: int = 5,
    seed: int = 0,
    proposals: int = 1024,
    dictionary: PrototypeDictionary | None = None,
    *,
    config: PlannerConfig | None = None,
    plane_z: float | None = None,
    explore: bool = False,
    budget_ms: float | None = None,
    sampler: Sampler | None = None,
) -> GraspSet:
    """Grasps on ``obj`` for ``task`` (eq. 8-11), best first; by f2 alone without a task.

    Parameters
    ----------
    kb : KnowledgeBase
    obj : ObjectRecord, name or id
        An observed object; its latest view is used.
    task : str, optional
        A task with at least one demonstrated grasp.
    k : int
        Grasps returned (after non-maximum suppression).
    seed : int
    proposals : int
        Poses scored in all rounds together.
    dictionary : PrototypeDictionary, optional
        Default: the knowledge base's own (:meth:`KnowledgeBase.prototype_dictionary`). With
        another one the plan neither reads nor carries the knowledge base's evidence: its
        prototype ids are that dictionary's.
    explore : bool
        Rank by a draw from the success posteriors (Thompson sampling, seeded by ``seed``)
        instead of their mean.
    budget_ms : float, optional
        A time budget (ms) from this call: the best grasps found within it (the search stops
        early; ``info["search_completed"]`` says how much of it ran, ``info["within_budget"]``
        whether the plan kept to it; :meth:`Planner.plan`). A robot asks for a plan within its
        cycle time. The view's set-up (its density and completion) counts; a budget shorter
        than the set-up and the first round returns what they give, late.
    sampler : Sampler, optional
        The search (:mod:`gxprob.planning.samplers`); the importance sampler by default,
        ``MonteCarloSampler()`` for the paper's plain Monte Carlo.

    Raises
    ------
    UnknownObjectError
        ``obj`` is not in the knowledge base.
    UnknownTaskError
        ``task`` has no demonstrated grasp (teach one).
    CloudError
        The stored view is degenerate (too few points, no normals).
    ValidationError
        An empty dictionary or bad arguments.
    """
    start = time.perf_counter()
    record = kb.object(obj)
    cloud = kb.view(record)
    constraint = None if task is None else kb.task_constraint(task)  # UnknownTaskError: teach
    seed = _checked(seed, proposals, explore, budget_ms, sampler)
    own = dictionary is None  # another dictionary's prototype ids are not the KB's: no evidence
    if dictionary is None:
        dictionary = kb.prototype_dictionary()
    if not isinstance(dictionary, PrototypeDictionary):
        raise ValidationError(
            f"dictionary must be a PrototypeDictionary, got {type(dictionary).__name__}"
        )
    # the evidence as of this plan, read once (a copy: other writers do not change it meanwhile)
    success = kb.grasp_success() if own and task is not None else None
    evidence = success is not None and (explore or success.has_evidence(record.id, task))
    planner = Planner(
        cloud,
        record.frame,
        dictionary,
        constraint,
        gripper=kb.gripper,
        config=config,
        plane_z=plane_z,
        admissible=record.admissible_fractions(kb.gripper) if task else (0.0, 1.0),
        log_prior=_success_prior(success, record, task, cloud.viewpoint, explore, seed)
        if evidence
        else None,
        candidates=_worked_before(success, record, task) if evidence else None,
        sampler=sampler,
    )
    out = planner.plan(k=k, proposals=proposals, seed=seed, budget_ms=budget_ms, start=start)
    out.info.update({"object": record.name, "task": task or ""})
    if task is None or len(out) == 0 or not own:
        return out
    features = pose_features(record.frame, out.poses, cloud.viewpoint)
    local = local_pose(record.frame, out.poses)
    if evidence:
        factor = success.predictive(out.prototypes, task, record.id, features)
        out.info["success"] = [float(v) for v in factor]
    out.info[PROVENANCE] = [
        {
            "kb": kb.id,
            "object_id": record.id,
            "object": record.name,
            "task": task,
            "prototype": int(p),
            "seed": int(seed),
            "features": [float(v) for v in f],
            "local": [float(v) for v in pose],
        }
        for p, f, pose in zip(out.prototypes, features, local, strict=True)
    ]
    return out


def _worked_before(
    success: GraspSuccess, record: ObjectRecord, task: str
) -> tuple[np.ndarray, np.ndarray] | None:
    """The grasps that succeeded on this object for ``task``, in its current frame: each local
    pose under every turn its frame cannot tell apart (:func:`frame_symmetries`), ``(S, 4, 4)``
    poses and ``(S,)`` prototype ids; None when none did. The selection centres and scores them
    on this view like its own candidates, so a lesson of one placement is tried on the next."""
    local, ids = success.successes(record.id, task)
    if not len(ids):
        return None
    turns = frame_symmetries(record.frame)
    poses = record.frame.pose @ turns[:, None] @ local[None]  # (turns, S, 4, 4)
    return poses.reshape(-1, 4, 4), np.tile(ids, turns.shape[0])


def _success_prior(
    success: GraspSuccess,
    record: ObjectRecord,
    task: str,
    viewpoint: Any,
    explore: bool,
    seed: int,
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The selection's ranking term: ``log P(success)`` of poses ``(M, 4, 4)`` of prototypes
    ``(M,)`` (a Thompson draw when exploring, with one seed for the whole plan)."""
    frame = record.frame

    def log_prior(poses: np.ndarray, ids: np.ndarray) -> np.ndarray:
        x = pose_features(frame, poses, viewpoint)
        if explore:
            p = success.thompson(ids, task, record.id, x, seed)
        else:
            p = success.predictive(ids, task, record.id, x)
        with np.errstate(divide="ignore"):
            return np.log(p)

    return log_prior
