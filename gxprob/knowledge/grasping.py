"""How the knowledge base grasps: its own prototype dictionary and the evidence of the trials of its
planned grasps. A mixin of :class:`~gxprob.knowledge.base.KnowledgeBase`.

The loop (``docs/concepts/learning.md``)::

    teach(pose) -> part under the hand -> the dictionary (an event and its snapshot)
    plan -> GraspSet whose grasps carry their provenance -> trial -> record_trial
         -> success posterior per (prototype, task) and the object's memory of tried poses
    ranking: f1 f2 P(success | prototype, task, nearby outcomes); explore=True: Thompson sampling
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from gxprob.knowledge.access import KnowledgeBaseAccess
from gxprob.models.grasp_success import GraspSuccess

if TYPE_CHECKING:
    from gxprob.models.prototypes import PrototypeDictionary

__all__ = ["GraspingMixin"]


class GraspingMixin(KnowledgeBaseAccess):
    """``prototypes``, ``prototype_dictionary`` and ``grasp_success``."""

    def prototypes(self) -> list[dict[str, Any]]:
        """The knowledge base's prototypes, each with its provenance and usage.

        Returns
        -------
        list of dict
            Per prototype: ``id``, ``origin`` (``"builtin"`` or ``"taught"``), ``opened_by`` (the
            demonstration that opened it, None for a built-in one), ``demonstrations`` (those whose
            parts joined it), ``count`` (parts assigned, the shipped training parts included),
            ``usage`` (posterior mean of the Dirichlet usage), ``points`` (kernels of its
            representative part) and ``success`` (per task with trials: successes, failures and
            the posterior mean).
        """
        self._check_open()
        with self._reading() as state:
            rows = state.book.rows()
            cells, _ = state.success.keys()
            for k, task in cells:
                s, f = state.success.counts(k, task)
                rows[k].setdefault("success", {})[task] = {
                    "successes": s,
                    "failures": f,
                    "mean": state.success.cell_mean(k, task),
                }
            for row in rows:
                row.setdefault("success", {})
            return rows

    def prototype_dictionary(self) -> PrototypeDictionary:
        """A copy of the knowledge base's dictionary, what ``kb.plan`` scores ``f2`` and draws its
        proposals with (:meth:`~gxprob.knowledge.prototype_book.PrototypeBook.planning_dictionary`:
        the shipped training parts weigh as a prior of bounded mass beside the taught ones)."""
        self._check_open()
        with self._reading() as state:
            return state.book.planning_dictionary()

    def grasp_success(self) -> GraspSuccess:
        """A copy of the success posteriors and the memories of tried poses."""
        self._check_open()
        with self._reading() as state:
            return GraspSuccess.from_dict(state.success.to_dict())
