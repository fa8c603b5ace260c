"""``plan(kb, obj, task)``: the knowledge base's planning query (paper 000, eq. 8-11).

The wiring between the knowledge base and the planner: the object's latest view and frame, the
task's constraint, the admissible fractions for ``kb.gripper`` and the built-in dictionary go into
a :class:`~gxprob.planning.planner.Planner`; :meth:`KnowledgeBase.plan` calls :func:`plan`.
Moved here from ``gxprob.planning.api`` (which planning, below the knowledge base, must not
call back into); the old module name warns for one release.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from gxprob.errors import ValidationError
from gxprob.grasp import GraspSet
from gxprob.models.prototypes import PrototypeDictionary
from gxprob.planning.config import PlannerConfig
from gxprob.planning.planner import Planner

if TYPE_CHECKING:
    from gxprob.knowledge.base import KnowledgeBase
    from gxprob.knowledge.records import ObjectRecord

__all__ = ["builtin_dictionary", "plan"]

logger = logging.getLogger(__name__)

_BUILTIN: PrototypeDictionary | None = None


def builtin_dictionary() -> PrototypeDictionary:
    """The shipped dictionary (:meth:`PrototypeDictionary.builtin`), loaded once per process."""
    global _BUILTIN
    if _BUILTIN is None:
        _BUILTIN = PrototypeDictionary.builtin()
    return _BUILTIN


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
        Default: the built-in dictionary.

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
    record = kb.object(obj)
    cloud = kb.view(record)
    constraint = None if task is None else kb.task_constraint(task)  # UnknownTaskError: teach
    if dictionary is None:
        dictionary = builtin_dictionary()
    if not isinstance(dictionary, PrototypeDictionary):
        raise ValidationError(
            f"dictionary must be a PrototypeDictionary, got {type(dictionary).__name__}"
        )
    planner = Planner(
        cloud,
        record.frame,
        dictionary,
        constraint,
        gripper=kb.gripper,
        config=config,
        plane_z=plane_z,
        admissible=record.admissible_fractions(kb.gripper) if task else (0.0, 1.0),
    )
    out = planner.plan(k=k, proposals=proposals, seed=seed)
    out.info.update({"object": record.name, "task": task or ""})
    return out
