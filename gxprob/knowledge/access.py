"""What the parts of :class:`~gxprob.knowledge.base.KnowledgeBase` share: the lock, the read and
write transactions that first catch up with the event log, event commits, and the lookup of objects
and tasks by record, name or id.

Each part is a mixin on :class:`KnowledgeBaseAccess` (:mod:`~gxprob.knowledge.observing`,
:mod:`~gxprob.knowledge.simulated`, :mod:`~gxprob.knowledge.teaching`,
:mod:`~gxprob.knowledge.trials`); :mod:`gxprob.knowledge.base` combines them with opening, closing,
synchronisation and the integrity checks.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any

import numpy as np
import sqlalchemy as sa

from gxprob.attributes.registry import Attribute
from gxprob.errors import (
    GxprobError,
    KnowledgeBaseError,
    UnknownObjectError,
    UnknownTaskError,
    ValidationError,
)
from gxprob.hand import GripperSpec
from gxprob.knowledge import loading
from gxprob.knowledge.records import ObjectRecord, validate_name
from gxprob.knowledge.state import KnowledgeState, TaskState
from gxprob.knowledge.store import Store

__all__ = ["KnowledgeBaseAccess"]


class KnowledgeBaseAccess:
    """The state and helpers every part of a knowledge base uses (set by ``KnowledgeBase``)."""

    _store: Store
    _gripper: GripperSpec
    _attribute_names: list[str]
    _attributes: list[Attribute]
    _prototypes: str
    _lock: threading.RLock
    _state: KnowledgeState
    _load_pending: bool
    _closed: bool

    if TYPE_CHECKING:

        def _sync(self, conn: sa.Connection) -> bool:
            """Catch up with the log (:meth:`gxprob.knowledge.base.KnowledgeBase._sync`)."""
            ...

    def _new_state(self) -> KnowledgeState:
        """An empty state with this knowledge base's attributes and prototype start."""
        return KnowledgeState(self._attributes, self._prototypes, self._gripper)

    def _check_open(self) -> None:
        if self._closed:
            raise KnowledgeBaseError(
                "this knowledge base is closed; open it again with KnowledgeBase.open"
            )

    def _reading(self) -> _Reading:
        return _Reading(self)

    def _writing(self) -> _Writing:
        return _Writing(self)

    def _commit_event(
        self, conn: sa.Connection, state: KnowledgeState, kind: str, payload: dict[str, Any]
    ) -> int:
        event_id = self._store.append_event(conn, kind, payload)
        try:
            changed = state.apply(event_id, kind, payload)
        except BaseException:
            # the event may have half-changed the models: have the failed write rebuild them
            state.head = -1
            raise
        self._store.put_snapshots(conn, event_id, state.snapshot(changed))
        loading.write_head(conn, event_id, kind, payload)
        return event_id

    def _object_id(self, state: KnowledgeState, obj: ObjectRecord | str | int) -> int:
        if isinstance(obj, ObjectRecord):  # a record of another knowledge base must not alias
            known = state.objects.get(obj.id)
            oid = obj.id if known is not None and known.name == obj.name else None
        elif isinstance(obj, bool):
            oid = None
        elif isinstance(obj, int | np.integer):
            oid = int(obj) if int(obj) in state.objects else None
        elif isinstance(obj, str):
            oid = state.names.get(obj.strip())
        else:
            raise ValidationError(
                f"an object is named by an ObjectRecord, a name or an id, got {type(obj).__name__}"
            )
        if oid is None:
            known = sorted(state.names)[:10]
            raise UnknownObjectError(
                f"unknown object {getattr(obj, 'name', obj)!r}; observe it first with kb.observe(cloud, name) "
                f"(known objects: {known})"
            )
        return oid

    def _task(self, state: KnowledgeState, task: str) -> TaskState:
        name = validate_name(task, "task")
        found = state.tasks.get(name)
        if found is None:
            raise UnknownTaskError(
                f"task {name!r} has not been taught; teach a gxprob.Demonstration(task={name!r}, ...) "
                f"first (known tasks: {sorted(state.tasks)})"
            )
        return found

    @staticmethod
    def _record(state: KnowledgeState, oid: int) -> ObjectRecord:
        obj = state.objects[oid]
        posterior = obj.belief.get()
        return ObjectRecord(
            id=oid,
            name=obj.name,
            n_views=obj.n_views,
            frame=obj.frame,
            attributes={k: np.array(v[0]) for k, v in posterior.items()},
            attribute_std={k: np.array(v[1]) for k, v in posterior.items()},
        )


class _Reading:
    """Context: lock, catch up with the log, yield the state."""

    def __init__(self, kb: KnowledgeBaseAccess) -> None:
        self.kb = kb

    def __enter__(self) -> KnowledgeState:
        self.kb._lock.acquire()
        try:
            with self.kb._store.read() as conn:
                self.kb._sync(conn)
        except BaseException:
            self.kb._lock.release()
            raise
        return self.kb._state

    def __exit__(self, *exc: object) -> None:
        self.kb._lock.release()


class _Writing:
    """Context: lock, one write transaction, catch up; on failure the models are rebuilt."""

    def __init__(self, kb: KnowledgeBaseAccess) -> None:
        self.kb = kb
        self._tx: Any = None
        self._synced_head = 0

    def __enter__(self) -> tuple[sa.Connection, KnowledgeState]:
        self.kb._lock.acquire()
        try:
            self._tx = self.kb._store.write()
            conn = self._tx.__enter__()
            self.kb._sync(conn)
            self._synced_head = self.kb._state.head
        except BaseException:
            self._tx = None
            self.kb._lock.release()
            raise
        return conn, self.kb._state

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> bool:
        try:
            try:
                self._tx.__exit__(exc_type, exc, tb)
            except BaseException:
                self._reset()
                raise
            if exc_type is not None:
                self._reset()
                if isinstance(exc, sa.exc.DBAPIError) and not isinstance(exc, GxprobError):
                    raise KnowledgeBaseError(
                        f"the knowledge base could not be written ({exc.orig}); nothing was changed"
                    ) from exc
        finally:
            self.kb._lock.release()
        return False

    def _reset(self) -> None:
        # The transaction rolled back. If the in-memory models already applied its event, rebuild
        # them from the log on the next call; a failure before that (a bad argument) costs nothing.
        if self.kb._state.head != self._synced_head:
            self.kb._state = self.kb._new_state()
            self.kb._load_pending = True
