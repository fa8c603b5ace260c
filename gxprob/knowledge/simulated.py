"""Simulated counterparts: the simulated object (e.g. a :class:`gxprob.sim.jobs.ObjectSpec`) that
an object's views were taken of, kept in the event log. A mixin of
:class:`~gxprob.knowledge.base.KnowledgeBase`; ``observe(..., simulated=spec)`` sets it too.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

from gxprob.knowledge.access import KnowledgeBaseAccess
from gxprob.knowledge.records import ObjectRecord, validate_simulated

__all__ = ["SimulatedMixin"]


class SimulatedMixin(KnowledgeBaseAccess):
    """``set_simulated`` and ``simulated`` of a knowledge base."""

    def set_simulated(self, obj: ObjectRecord | str | int, spec: Mapping[str, Any] | Any) -> None:
        """Record the simulated object that ``obj``'s views were taken of (an event of the log).

        Parameters
        ----------
        obj : ObjectRecord, str or int
            A known object.
        spec : mapping or dataclass
            A JSON object with a ``kind`` (for :mod:`gxprob.sim`: an ``ObjectSpec`` or its
            fields); it replaces any earlier counterpart.

        Raises
        ------
        UnknownObjectError
            ``obj`` was never observed.
        ValidationError
            ``spec`` is not a JSON object with a ``kind`` (nothing is written).
        """
        self._check_open()
        data = validate_simulated(spec)
        with self._writing() as (conn, state):
            oid = self._object_id(state, obj)
            self._commit_event(conn, state, "simulated", {"object_id": oid, "spec": data})

    def simulated(self, obj: ObjectRecord | str | int) -> dict[str, Any] | None:
        """The simulated counterpart of ``obj`` as stored (a copy), or None when it has none."""
        self._check_open()
        with self._reading() as state:
            found = state.objects[self._object_id(state, obj)].simulated
            return None if found is None else copy.deepcopy(found)
