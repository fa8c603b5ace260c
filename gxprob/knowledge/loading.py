"""Opening a knowledge base from its snapshots instead of replaying its whole event log.

Every write transaction stores, beside its event and the snapshots it changed, the *snapshot head*
in ``gx_meta``: the id of that event and a digest of it. While the head names the newest event of
the log and the digest matches that event, the snapshots are the models' state at the end of the
log, and :func:`load_state` assembles the in-memory state from them and the record tables, reading
O(objects + tasks) rows (and each task's current demonstrations when it is first used) and
updating no model:

- an object's attribute belief (and its view count) from ``belief/<id>``, its frame from its
  latest view row, its simulated counterpart from ``simulated/<id>``;
- a task's relevance statistics from ``relevance/<task>`` and the running sums of its mixture from
  ``task/<task>``, checked against the count of its current demonstration rows; its current
  labels, grasp components and the rule's examples from those rows, read when first needed (a
  :class:`DemonstrationLoader`, as of the version opened) or at once (``read=None``); the rule
  is built on first use, see :attr:`~gxprob.knowledge.state.TaskState.affordance`;
- the decomposition-trial evidence from ``robustness/<model>``;
- the prototype dictionary: the shipped (or empty) start with every prototype a demonstration
  touched from ``prototype/<k>`` (a taught one with its part); the grasp-success evidence from
  ``success/<prototype>/<task>`` and the memories of tried poses from ``memory/<object>/<task>``.

Anything else (no head, a head behind the log or naming another event, a snapshot missing, newer
than the head or disagreeing with the tables) makes :func:`load_state` decline with the reason, and
the knowledge base replays the whole log instead. ``kb.rebuild()`` and ``kb.verify()`` always
replay.
"""

from __future__ import annotations

import contextlib
import gc
import hashlib
import json
import logging
import sys
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Any

import numpy as np
import sqlalchemy as sa

from gxprob.errors import GxprobError, KnowledgeBaseError
from gxprob.geometry.frame import ObjectFrame
from gxprob.knowledge import schema
from gxprob.knowledge.state import KnowledgeState, ObjectState, PendingExample, TaskState
from gxprob.models.attribute_belief import AttributeBelief
from gxprob.models.ellipse_robustness import EllipseRobustness
from gxprob.models.relevance import RelevanceModel

__all__ = [
    "HEAD_KEY",
    "DemonstrationLoader",
    "event_digest",
    "gc_paused",
    "load_state",
    "read_head",
    "write_head",
]

log = logging.getLogger(__name__)

#: ``read()``: a context manager giving a read transaction (:meth:`gxprob.knowledge.store.Store.read`)
Reader = Callable[[], contextlib.AbstractContextManager[sa.Connection]]

#: ``gx_meta`` key of the snapshot head: ``{"event_id": ..., "digest": ...}``.
HEAD_KEY = "snapshot_head"


class _StaleError(Exception):
    """The stored snapshots do not describe the end of the log (the message says why)."""


def event_digest(event_id: int, kind: str, payload: Mapping[str, Any]) -> str:
    """A sha256 of one event (id, kind and canonical JSON payload)."""
    text = json.dumps([int(event_id), str(kind), payload], sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def write_head(conn: sa.Connection, event_id: int, kind: str, payload: Mapping[str, Any]) -> None:
    """Record that the snapshots are the state after ``event_id`` (inside its write transaction)."""
    value = json.dumps({"event_id": int(event_id), "digest": event_digest(event_id, kind, payload)})
    m = schema.meta
    updated = conn.execute(m.update().where(m.c.key == HEAD_KEY).values(value=value)).rowcount
    if not updated:
        conn.execute(m.insert().values(key=HEAD_KEY, value=value))


def read_head(conn: sa.Connection) -> tuple[int, str] | None:
    """The stored snapshot head ``(event id, digest)``, or None (none stored, or unreadable)."""
    m = schema.meta
    text = conn.execute(sa.select(m.c.value).where(m.c.key == HEAD_KEY)).scalar()
    if text is None:
        return None
    try:
        data = json.loads(text)
        return int(data["event_id"]), str(data["digest"])
    except (ValueError, TypeError, KeyError):
        return None


def load_state(
    conn: sa.Connection, empty: KnowledgeState, read: Reader | None = None
) -> tuple[KnowledgeState | None, str]:
    """The state at the end of the log, from the snapshots, when they describe it.

    Parameters
    ----------
    conn : Connection
        A read (or write) transaction: everything is read from one state of the database.
    empty : KnowledgeState
        A new state with the knowledge base's settings, to be filled.
    read : callable, optional
        Gives a read transaction of the same database (:meth:`~gxprob.knowledge.store.Store.read`):
        the tasks' demonstrations are then read when first needed, as of the version ``conn``
        sees (:class:`DemonstrationLoader`). None reads them now, in ``conn``.

    Returns
    -------
    (KnowledgeState or None, str)
        The state, or None and the reason the snapshots cannot be used.
    """
    head = read_head(conn)
    if head is None:
        return None, "no snapshot head is stored"
    at, digest = head
    last = int(conn.execute(sa.select(sa.func.max(schema.events.c.id))).scalar() or 0)
    if at != last:
        return None, f"the snapshots are as of event {at} but the log ends at event {last}"
    e = schema.events
    row = conn.execute(sa.select(e.c.kind, e.c.payload).where(e.c.id == at)).first()
    if row is None or event_digest(at, row.kind, row.payload) != digest:
        return None, f"event {at} of the log is not the one the snapshots were taken after"
    try:
        with gc_paused():
            state = _assemble(conn, empty, at, read)
        return state, f"loaded from the snapshots at event {at}"
    except _StaleError as exc:
        return None, str(exc)
    except (GxprobError, KeyError, TypeError, ValueError, IndexError) as exc:
        return None, f"a snapshot could not be read ({type(exc).__name__}: {exc})"


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector during a load, which makes many small objects that form
    no cycles (decoded snapshots, rows): each collection it triggers walks every object of the
    process (the imported libraries' too), a third of a fresh process's open."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


_SNAPSHOT_KINDS = {
    "belief",
    "relevance",
    "task",
    "robustness",
    "simulated",
    "prototype",
    "success",
    "memory",
}


def _snapshots(conn: sa.Connection, at: int) -> dict[str, dict[str, Any]]:
    s = schema.snapshots
    by_kind: dict[str, dict[str, Any]] = defaultdict(dict)
    for key, event_id, state in conn.execute(sa.select(s.c.key, s.c.event_id, s.c.state)).all():
        if int(event_id) > at:
            raise _StaleError(f"snapshot {key!r} is newer (event {event_id}) than the head ({at})")
        kind, _, ident = key.partition("/")
        if kind not in _SNAPSHOT_KINDS:
            raise _StaleError(f"unknown snapshot {key!r}")
        by_kind[kind][ident] = state
    return by_kind


def _assemble(
    conn: sa.Connection, state: KnowledgeState, at: int, read: Reader | None
) -> KnowledgeState:
    """The models at event ``at`` from the snapshots and the record tables (fast open), into the
    empty ``state``."""
    snaps = _snapshots(conn, at)
    means = _assemble_objects(conn, state, snaps)
    _assemble_tasks(conn, state, snaps, means, read)
    for key, data in snaps.get("robustness", {}).items():
        state.robustness[key] = EllipseRobustness.from_dict(data)
    _assemble_grasping(state, snaps)
    state.head = at
    return state


def _assemble_grasping(state: KnowledgeState, snaps: dict[str, dict[str, Any]]) -> None:
    """The taught prototypes and the grasp-success evidence, from their snapshots."""
    try:
        if snaps.get("prototype"):
            state.book.restore(snaps["prototype"])
        for ident, data in snaps.get("success", {}).items():
            k, _, task = ident.partition("/")
            state.success.set_cell(int(k), task, int(data["successes"]), int(data["failures"]))
        for ident, rows in snaps.get("memory", {}).items():
            oid, _, task = ident.partition("/")
            if int(oid) not in state.objects:
                raise _StaleError(f"snapshot memory/{ident} names no observed object")
            state.success.set_memory(int(oid), task, rows)
    except (KeyError, TypeError, ValueError, GxprobError) as exc:
        raise _StaleError(f"a prototype or grasp-success snapshot does not load: {exc}") from exc


def _assemble_objects(
    conn: sa.Connection, state: KnowledgeState, snaps: dict[str, dict[str, Any]]
) -> dict[int, Mapping[str, Any]]:
    """Put the observed objects (beliefs, latest frames, simulated counterparts) into ``state``;
    returns each object's mean attributes."""
    o, v = schema.objects, schema.views
    names = dict(conn.execute(sa.select(o.c.id, o.c.name)).all())
    counts = dict(
        conn.execute(sa.select(v.c.object_id, sa.func.count()).group_by(v.c.object_id)).all()
    )
    latest = (
        sa.select(v.c.object_id, sa.func.max(v.c.id).label("view_id"))
        .group_by(v.c.object_id)
        .subquery()
    )
    frames = dict(
        conn.execute(
            sa.select(v.c.object_id, v.c.frame).join(latest, v.c.id == latest.c.view_id)
        ).all()
    )
    beliefs = snaps.get("belief", {})
    if set(beliefs) != {str(i) for i in counts}:
        raise _StaleError("the belief snapshots and the objects with views differ")
    means: dict[int, Mapping[str, Any]] = {}
    for oid in sorted(int(i) for i in counts):
        belief = AttributeBelief.from_dict(beliefs[str(oid)], state.attributes)
        if belief.n_views != counts[oid] or oid not in names:
            raise _StaleError(f"object {oid}: its belief snapshot does not match its views")
        obj = ObjectState(
            id=oid,
            name=str(names[oid]),
            belief=belief,
            frame=ObjectFrame.from_dict(frames[oid]),
            n_views=int(counts[oid]),
        )
        state.objects[oid] = obj
        state.names[obj.name] = oid
        means[oid] = belief.mean
    for ident, spec in snaps.get("simulated", {}).items():
        if int(ident) not in state.objects or not isinstance(spec, dict):
            raise _StaleError(f"snapshot simulated/{ident} names no observed object")
        state.objects[int(ident)].simulated = spec

    return means


def _assemble_tasks(
    conn: sa.Connection,
    state: KnowledgeState,
    snaps: dict[str, dict[str, Any]],
    means: dict[int, Mapping[str, Any]],
    read: Reader | None,
) -> None:
    """Put the taught tasks (their summaries and relevance statistics) into ``state``, their
    demonstrations to be read by a :class:`DemonstrationLoader` (now when ``read`` is None); no
    model is built (:class:`~gxprob.knowledge.state.TaskState` builds them on first use)."""
    t, d = schema.tasks, schema.demonstrations
    task_names = {i: str(n) for i, n in conn.execute(sa.select(t.c.id, t.c.name)).all()}
    counts = dict(
        conn.execute(
            sa.select(d.c.task_id, sa.func.count())
            .where(d.c.superseded_by.is_(None))
            .group_by(d.c.task_id)
        ).all()
    )
    taught = {task_names[i] for i in counts}
    relevance, summaries = snaps.get("relevance", {}), snaps.get("task", {})
    if not taught == set(relevance) == set(summaries):
        raise _StaleError("the task snapshots and the taught tasks differ")
    bad = sa.select(sa.func.count()).where(d.c.superseded_by.is_(None), _bad(d))
    if conn.execute(bad).scalar():
        raise _StaleError(
            "a grasp component is out of range (a current demonstration's fraction outside "
            "[0, 1] or its length ratio not positive)"
        )
    bound = int(conn.execute(sa.select(sa.func.max(d.c.id))).scalar() or 0)
    loader = DemonstrationLoader(
        read or (lambda: contextlib.nullcontext(conn)), bound, state, means
    )
    for task_id in sorted(counts):
        name = task_names[task_id]
        summary = summaries[name]
        if int(summary["n_current"]) != int(counts[task_id]):
            raise _StaleError(f"task {name!r}: its snapshot does not match its demonstrations")
        task = TaskState(name=name, _demos=None, _loader=loader, _n_current=int(counts[task_id]))
        task.n_components = int(summary["n_components"])
        task.weight_total = float(summary["weight_total"])
        task.weighted_fraction_total = float(summary["weighted_fraction_total"])
        RelevanceModel.from_dict(relevance[name], state.attributes)  # refuse a malformed one now
        task._pending = (relevance[name], None, state.attributes)
        state.tasks[name] = task
        loader.pending[name] = task_id
    if loader.pending:
        state._loader = loader
        for obj in state.objects.values():
            obj._owner = state
    if read is None and loader.pending:
        loader.fill(list(loader.pending))


class DemonstrationLoader:
    """Reads the current demonstrations of the tasks of a state loaded from the snapshots, as of
    the version of the database that was opened, whenever they are first needed.

    The version is the newest demonstration id at open, ``bound``: demonstration rows are only
    appended (ids grow in commit order: writers are serialised) and a later write changes a stored
    row only to set its ``superseded_by`` to a newer id, so the demonstrations current at open are
    the rows ``id <= bound`` not superseded by a row ``<= bound``, whatever was written since. A
    task is loaded before any event that changes it is applied (the state asks for it), so that
    the catch-up with those events starts from the opened version, as with an eager load.

    Parameters
    ----------
    read : callable
        Gives a read transaction (each load reads in its own).
    bound : int
        The newest demonstration id at open.
    state : KnowledgeState
        The state the tasks belong to.
    means : dict
        Each object's belief mean at open (the rule's example values).
    """

    def __init__(
        self,
        read: Reader,
        bound: int,
        state: KnowledgeState,
        means: dict[int, Mapping[str, Any]],
    ) -> None:
        self._read = read
        self.bound = bound
        self._state = state
        self._means = means
        #: name -> id of the tasks not loaded yet
        self.pending: dict[str, int] = {}

    def _current(self) -> Any:
        d = schema.demonstrations
        return sa.and_(
            d.c.id <= self.bound,
            sa.or_(d.c.superseded_by.is_(None), d.c.superseded_by > self.bound),
        )

    def load(self, names: Iterable[str]) -> None:
        """Load these tasks (those already loaded are skipped) in one read transaction.

        Raises
        ------
        KnowledgeBaseError
            The demonstrations read do not match the task's snapshot (the file was changed
            behind gxprob's back).
        """
        wanted = [n for n in names if n in self.pending]
        if not wanted:
            return
        try:
            with gc_paused():
                self.fill(wanted)
        except _StaleError as exc:
            raise KnowledgeBaseError(
                f"the knowledge base is damaged: {exc}; open it with replay=True to rebuild the "
                "models from the event log, and run kb.verify() to see what is wrong"
            ) from exc

    def load_labelling(self, object_id: int) -> None:
        """Load every task not loaded yet in which the object has a current label."""
        if not self.pending:
            return
        d = schema.demonstrations
        with self._read() as conn:
            ids = set(
                conn.execute(
                    sa.select(d.c.task_id)
                    .where(d.c.object_id == int(object_id), self._current())
                    .distinct()
                ).scalars()
            )
        self.load([name for name, task_id in self.pending.items() if task_id in ids])

    def fill(self, names: list[str]) -> None:
        """Read and put the tasks' demonstrations into the state (all of them or none);
        :class:`_StaleError` when they do not match the snapshots."""
        d = schema.demonstrations
        ids = {self.pending[n]: n for n in names}
        where = [self._current()]
        negative = [d.c.id <= self.bound, sa.not_(d.c.afforded)]
        if len(ids) < len(self.pending):
            where.append(d.c.task_id.in_(sorted(ids)))
            negative.append(d.c.task_id.in_(sorted(ids)))
        cols = (d.c.id, d.c.task_id, d.c.object_id, d.c.afforded, d.c.fraction, d.c.length_ratio)
        with self._read() as conn:
            rows = conn.execute(sa.select(*cols).where(*where).order_by(d.c.id)).all()
            negatives = {
                (task_id, oid)  # plain tuples: Row objects hash and compare slowly
                for task_id, oid in conn.execute(
                    sa.select(d.c.task_id, d.c.object_id).where(*negative).distinct()
                ).all()
            }
        by_task: dict[int, list[Any]] = defaultdict(list)
        for r in rows:
            by_task[r[1]].append(r)
        filled = [self._task(ids[i], i, by_task[i], negatives) for i in sorted(ids)]
        _check_components([c[1:] for f in filled for c in f[1]])
        state = self._state
        for (name, components, examples, demos), task_id in zip(filled, sorted(ids), strict=True):
            task = state.tasks[name]
            for demo_id, (oid, *_) in demos.items():
                state.objects[oid]._labels[name] = demo_id
            task._demos, task._components = demos, components
            assert task._pending is not None
            task._pending = (task._pending[0], examples, task._pending[2])
            task._loader = None
            del self.pending[name]
            log.debug("loaded the %d demonstrations of task %r (id %d)", len(demos), name, task_id)
        if not self.pending:
            state._loader = None

    def _task(
        self, name: str, task_id: int, rows: list[Any], negatives: set[tuple[int, int]]
    ) -> tuple[str, list[tuple[str, Any, Any]], list[PendingExample], dict[int, Any]]:
        """One task's components, rule examples and demonstrations, checked against its snapshot."""
        objects, means = self._state.objects, self._means
        task = self._state.tasks[name]
        examples: list[PendingExample] = []
        components: list[tuple[str, Any, Any]] = []
        demos: dict[int, tuple[int, bool, float | None, float | None]] = {}
        seen: set[int] = set()
        for demo_id, _, oid, afforded, fraction, ratio in rows:
            if oid not in objects or oid in seen:
                raise _StaleError(
                    f"task {name!r}: demonstration {demo_id} does not fit the objects"
                )
            seen.add(oid)
            afforded = bool(afforded)
            demos[demo_id] = (oid, afforded, fraction, ratio)
            key = str(oid)
            if fraction is not None:
                components.append((key, fraction, ratio))
            examples.append((key, means[oid], afforded, (task_id, oid) in negatives))
        if task._n_current != len(demos) or task.n_components != len(components):
            raise _StaleError(f"task {name!r}: its snapshot does not match its demonstrations")
        return name, components, examples, demos


def _bad(d: sa.Table) -> Any:
    """SQL: a demonstration row's grasp component is one the constraint model refuses (what
    :func:`_check_components` checks; NaN is stored as NULL by SQLite, and compares greater than
    every number in PostgreSQL)."""
    ok = sa.and_(
        d.c.fraction >= 0.0,
        d.c.fraction <= 1.0,
        d.c.length_ratio > 0.0,
        d.c.length_ratio <= sys.float_info.max,
    )
    return sa.and_(d.c.fraction.is_not(None), sa.or_(d.c.length_ratio.is_(None), sa.not_(ok)))


def _check_components(rows: list[tuple[Any, Any]]) -> None:
    """Refuse (as stale) grasp components the constraint model would refuse when it is built:
    a fraction outside [0, 1] or a length ratio that is not positive (one vectorised check)."""
    try:
        values = np.asarray(rows, dtype=np.float64).reshape(-1, 2)
    except (TypeError, ValueError) as exc:
        raise _StaleError(f"a grasp component is not numeric: {exc}") from exc
    fraction, ratio = values[:, 0], values[:, 1]
    ok = np.isfinite(values).all(axis=1) & (fraction >= 0.0) & (fraction <= 1.0) & (ratio > 0.0)
    if not ok.all():
        raise _StaleError(f"a grasp component is out of range: {values[~ok][0].tolist()}")
