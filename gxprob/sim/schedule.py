"""The order in which a campaign's workers take their jobs: jobs of the scene a worker already
holds first, so that each scene is built (and its approach motion simulated) by as few workers as
possible.

A job may name its scene by a hashable ``cache_key`` (``TrialJob``: its (scene, object)
description, the key of the worker's :class:`~gxprob.sim.jobs.SceneCache`); a worker then takes
the next pending job of the key it ran last, else the first pending job of a key that no other
worker holds, else the first pending job. Jobs without a key go in order. Trials do not depend
on what their scene ran before (:meth:`Scene.reset <gxprob.sim.scene.Scene.reset>` parts the
bodies before restoring), so the order changes when each result arrives, not what it is.
"""

from __future__ import annotations

from collections import OrderedDict, deque
from collections.abc import Hashable, Sequence
from typing import Any

__all__ = ["JobQueue", "cache_key"]

_NONE = object()  # the group of the jobs without a key


def cache_key(job: Any) -> Hashable:
    """The job's ``cache_key`` (None when it has none or it is not hashable)."""
    key = getattr(job, "cache_key", None)
    try:
        hash(key)
    except TypeError:
        return None
    return key


class JobQueue:
    """The pending jobs of a campaign, by index, grouped by their scene's key (module docstring).

    Parameters
    ----------
    jobs : sequence
        The campaign's jobs; their ``cache_key`` is read once.
    """

    def __init__(self, jobs: Sequence[Any]) -> None:
        self.keys: list[Hashable] = [cache_key(j) for j in jobs]
        self._groups: OrderedDict[Hashable, deque[int]] = OrderedDict()
        for i, key in enumerate(self.keys):
            self._groups.setdefault(_NONE if key is None else key, deque()).append(i)

    def __bool__(self) -> bool:
        return bool(self._groups)

    def __len__(self) -> int:
        return sum(len(g) for g in self._groups.values())

    def pending(self, key: Hashable) -> bool:
        """Whether a job of scene key ``key`` is still pending (None: the jobs without a key)."""
        return (_NONE if key is None else key) in self._groups

    def put_back(self, index: int) -> None:
        """Return job ``index`` to the front of its group (a worker died before starting it)."""
        key = self.keys[index]
        group = _NONE if key is None else key
        self._groups.setdefault(group, deque()).appendleft(index)
        self._groups.move_to_end(group, last=False)

    def take(self, last: Hashable, held: set[Hashable] | frozenset[Hashable] = frozenset()) -> int:
        """The index of the next job for a worker that ran a job of key ``last`` (None: no job
        yet) while the other workers hold the keys ``held``; removes it from the queue.

        Raises
        ------
        IndexError
            No job is pending.
        """
        if not self._groups:
            raise IndexError("no pending job")
        group = last if last is not None and last in self._groups else None
        if group is None:
            group = next((g for g in self._groups if g is _NONE or g not in held), None)
        if group is None:
            group = next(iter(self._groups))
        queue = self._groups[group]
        index = queue.popleft()
        if not queue:
            del self._groups[group]
        return index
