"""KnowledgeBase: the facade users teach and query (observe, teach, affords, task_constraint, ...).

Every write is one transaction that appends an event, writes the records it creates and the
snapshots of the posteriors it changes. The in-memory models are a materialised view of the event
log: before each call the knowledge base applies the events other processes appended, so several
processes (or threads) can teach one knowledge base at once.

Opening loads the models from the stored snapshots when they describe the end of the log
(:mod:`gxprob.knowledge.loading`) and replays the whole log otherwise.

This module holds opening, closing, synchronisation with the log and the integrity checks; the
queries live in mixins, one concept each: :mod:`~gxprob.knowledge.observing` (views and objects),
:mod:`~gxprob.knowledge.simulated` (simulated counterparts), :mod:`~gxprob.knowledge.teaching`
(demonstrations and task queries), :mod:`~gxprob.knowledge.trials` (trials and robustness), on the
shared transactions of :mod:`~gxprob.knowledge.access`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import threading
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from gxprob import attributes as attribute_registry
from gxprob._validate import optional_count, optional_name
from gxprob.errors import GxprobError, KnowledgeBaseError, ValidationError
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.knowledge import integrity, loading, schema
from gxprob.knowledge.explain import ExplainMixin
from gxprob.knowledge.grasping import GraspingMixin
from gxprob.knowledge.observing import (
    VIEW_VOXEL,  # noqa: F401 (scripts import it from here)
    ObservingMixin,
)
from gxprob.knowledge.practice import PracticeMixin
from gxprob.knowledge.prototype_book import PROTOTYPE_STARTS
from gxprob.knowledge.records import Event
from gxprob.knowledge.simulated import SimulatedMixin
from gxprob.knowledge.state import snapshot_close
from gxprob.knowledge.store import Store
from gxprob.knowledge.suggest import SuggestMixin
from gxprob.knowledge.teaching import TeachingMixin
from gxprob.knowledge.trials import TrialsMixin

__all__ = ["KnowledgeBase"]

log = logging.getLogger(__name__)


def _check_settings(gripper: Any, attributes: Any) -> None:
    """The ``gripper`` and ``attributes`` of :meth:`KnowledgeBase.open`, or a ValidationError."""
    if gripper is not None and not isinstance(gripper, GripperSpec):
        raise ValidationError(
            f"gripper must be a GripperSpec (gxprob.hand.GripperSpec(...), or "
            f"gxprob.hand.DEFAULT_GRIPPER), got {gripper!r}"
        )
    if attributes is None:
        return
    if isinstance(attributes, str) or not all(isinstance(a, str) for a in attributes):
        raise ValidationError(f"attributes must be a list of attribute names, got {attributes!r}")
    names = list(attributes)
    if not names or len(set(names)) != len(names):
        raise ValidationError(
            f"attributes must name at least one attribute, each once, got {names}"
        )
    attribute_registry.registered(names)  # unknown names raise here


class KnowledgeBase(
    PracticeMixin,
    SuggestMixin,
    ExplainMixin,
    GraspingMixin,
    TrialsMixin,
    TeachingMixin,
    SimulatedMixin,
    ObservingMixin,
):
    """A persistent, incrementally updated knowledge base of objects, tasks and demonstrations.

    Open one with :meth:`open`; use it as a context manager or call :meth:`close`.
    """

    #: read each task's demonstrations when first needed after an open from the snapshots (False:
    #: all of them at open, the eager load the benchmarks compare with)
    _lazy_tasks = True

    def __init__(
        self,
        store: Store,
        gripper: GripperSpec,
        attributes: Sequence[str],
        *,
        replay: bool = False,
        prototypes: str = "builtin",
    ) -> None:
        self._store = store
        self._gripper = gripper
        self._attribute_names = list(attributes)
        self._attributes = attribute_registry.registered(self._attribute_names)
        self._prototypes = prototypes
        self._id = self._identity(store)
        self._lock = threading.RLock()
        self._state = self._new_state()
        #: try the snapshots before replaying into the (empty) state
        self._load_pending = not replay
        self._closed = False
        with self._store.read() as conn:
            loaded = self._sync(conn)
        if not loaded and not replay and self._state.head > 0 and store.read_only is None:
            self._mark_snapshots()

    # -- opening and closing ----------------------------------------------------------------------
    @classmethod
    def open(
        cls,
        path_or_url: str | Path = ":memory:",
        *,
        gripper: GripperSpec | None = None,
        attributes: Sequence[str] | None = None,
        replay: bool = False,
        prototypes: str | None = None,
        create: bool | None = None,
        read_only: bool = False,
        synchronous: str = "normal",
        check: bool = True,
    ) -> KnowledgeBase:
        """Open (or create) a knowledge base.

        The models are loaded from the stored snapshots when those describe the end of the event
        log (reading the objects, tasks and current demonstrations, updating no model; see
        :mod:`gxprob.knowledge.loading`); otherwise the whole log is replayed, and when that replay
        agrees with the stored snapshots they are marked as current, so that the next open is fast.

        Parameters
        ----------
        path_or_url : str or Path
            A SQLite file (created when missing), ``":memory:"`` for a throwaway, or a SQLAlchemy URL.
        gripper : GripperSpec, optional
            The gripper whose palm height scales the task constraints. Stored in a new knowledge
            base; an existing one keeps its own and refuses a different one.
        attributes : sequence of str, optional
            Attribute names to measure (default: :func:`gxprob.attributes.defaults`, every
            registered attribute that is not optional). Stored likewise.
        replay : bool
            Ignore the snapshots and replay the whole event log (as :meth:`rebuild` does).
        prototypes : {"builtin", "empty"}, optional
            What a new knowledge base's prototype dictionary starts from: the shipped one
            (the default) or none, so that only the grasps taught here shape ``f2``. Stored
            likewise; a knowledge base made before this setting existed starts from the
            built-in one.
        create : bool, optional
            None (the default): a SQLite file that does not exist is created, an existing empty
            one (0 bytes, or an SQLite database without tables) refused. True: such an empty file
            is made a knowledge base too. False: a missing file is refused.
        read_only : bool
            Open for reading only; every write raises :class:`KnowledgeBaseError`. A SQLite file
            (or folder) this process may not write is opened read-only anyway
            (:mod:`gxprob.knowledge.files`); :attr:`read_only` says why.
        synchronous : {"normal", "full"}
            SQLite's durability: ``"normal"`` survives a crash of the process, ``"full"`` also a
            power loss, at the cost of an fsync per write (measured in
            ``tests/benchmarks/bench_kb.py``). Ignored for PostgreSQL.
        check : bool
            Run the cheap integrity check (:func:`gxprob.knowledge.integrity.open_problems`: row
            counts against the log, the snapshot head against its event); False opens a damaged
            knowledge base anyway, e.g. to run :meth:`verify` on it.

        Raises
        ------
        KnowledgeBaseError
            A corrupt or foreign file, an empty file without ``create=True``, a failed integrity
            check, or a gripper / attribute set that differs from the stored one.
        """
        _check_settings(gripper, attributes)  # before the store: a refused open creates nothing
        if not all(isinstance(flag, bool) for flag in (replay, read_only, check)) or (
            create is not None and not isinstance(create, bool)
        ):
            raise ValidationError("replay, read_only, check and create take True or False")
        with loading.gc_paused():  # a few bounded queries (the replay, if any, is not paused)
            store = Store(path_or_url, create=create, read_only=read_only, synchronous=synchronous)
        try:
            if check:
                with store.read() as conn, loading.gc_paused():
                    problems = integrity.open_problems(conn)
                if problems:
                    raise KnowledgeBaseError(
                        f"{store.url} is damaged: {'; '.join(problems[:3])}; restore it from a "
                        "backup, or open it with check=False and run kb.verify() to see more"
                    )
            gripper, names, start = cls._settings(store, gripper, attributes, prototypes)
            return cls(store, gripper, names, replay=replay, prototypes=start)
        except GxprobError:
            store.dispose()
            raise
        except (ValueError, TypeError, KeyError, IndexError, AttributeError, RecursionError) as exc:
            store.dispose()  # what the file holds does not read: damage, not a bug of the call
            raise KnowledgeBaseError(
                f"{store.url} is damaged: its settings, events or snapshots do not read "
                f"({type(exc).__name__}: {str(exc)[:120]}); restore it from a backup (kb.verify() "
                "on a copy that opens names what is wrong)"
            ) from exc
        except BaseException:
            store.dispose()
            raise

    @staticmethod
    def _settings(
        store: Store,
        gripper: GripperSpec | None,
        attributes: Sequence[str] | None,
        prototypes: str | None = None,
    ) -> tuple[GripperSpec, list[str], str]:
        with store.read() as conn:
            rows = dict(conn.execute(sa.select(schema.meta.c.key, schema.meta.c.value)).all())
        wanted_names = None if attributes is None else list(attributes)
        if prototypes is not None and prototypes not in PROTOTYPE_STARTS:
            raise ValidationError(
                f"prototypes must be one of {PROTOTYPE_STARTS} (what a new knowledge base's "
                f"prototype dictionary starts from), got {prototypes!r}"
            )
        if "gripper" in rows:
            stored = GripperSpec.from_dict(json.loads(rows["gripper"]))
            names = json.loads(rows["attributes"])
            if gripper is not None and gripper != stored:
                raise KnowledgeBaseError(
                    f"this knowledge base was built for the gripper {stored}; open it without a "
                    "gripper argument, or start a new knowledge base for another gripper"
                )
            if wanted_names is not None and wanted_names != names:
                raise KnowledgeBaseError(
                    f"this knowledge base measures the attributes {names}; open it without an "
                    "attributes argument, or start a new one"
                )
            start = str(rows.get("prototypes", "builtin"))
            if prototypes is not None and prototypes != start:
                raise KnowledgeBaseError(
                    f"this knowledge base's prototype dictionary started {start!r}; open it "
                    "without a prototypes argument, or start a new knowledge base"
                )
            return stored, names, start
        chosen = gripper or DEFAULT_GRIPPER
        start = prototypes or "builtin"
        names = wanted_names or attribute_registry.defaults()
        try:
            with store.write() as conn:
                conn.execute(
                    schema.meta.insert(),
                    [
                        {"key": "gripper", "value": json.dumps(chosen.to_dict())},
                        {"key": "attributes", "value": json.dumps(names)},
                        {"key": "prototypes", "value": start},
                        {"key": "kb_id", "value": str(uuid.uuid4())},
                    ],
                )
        except sa.exc.IntegrityError:  # another process stored its settings first: check those
            return KnowledgeBase._settings(store, gripper, attributes, prototypes)
        return chosen, names, start

    @staticmethod
    def _identity(store: Store) -> str:
        """The knowledge base's id: ``gx_meta.kb_id`` (a UUID written when it was made), or, for
        one made before ids existed, a digest of its first event (nothing is written at open)."""
        with store.read() as conn:
            found = conn.execute(
                sa.select(schema.meta.c.value).where(schema.meta.c.key == "kb_id")
            ).scalar()
            if found is not None:
                return str(found)
            e = schema.events
            first = conn.execute(
                sa.select(e.c.id, e.c.kind, e.c.created_at).order_by(e.c.id).limit(1)
            ).first()
        seed = store.url if first is None else f"{first.id}/{first.kind}/{first.created_at!r}"
        return "log-" + hashlib.sha256(seed.encode()).hexdigest()[:24]

    @property
    def id(self) -> str:
        """This knowledge base's id: the grasps it plans carry it, and a trial of a grasp planned
        by another knowledge base is refused."""
        return self._id

    def close(self) -> None:
        """Release the database; further calls raise."""
        with self._lock:
            if not self._closed:
                self._store.dispose()
                self._closed = True

    def __enter__(self) -> KnowledgeBase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"KnowledgeBase({self._store.url!r}, objects={len(self._state.objects)}, tasks={sorted(self._state.tasks)})"

    @property
    def url(self) -> str:
        """The SQLAlchemy URL of the store."""
        return self._store.url

    @property
    def read_only(self) -> str | None:
        """Why this knowledge base is read-only (a sentence), or None when it may be written."""
        return self._store.read_only

    @property
    def gripper(self) -> GripperSpec:
        """The gripper this knowledge base scales its task constraints by."""
        return self._gripper

    @property
    def attribute_names(self) -> list[str]:
        """Names of the attributes measured on every view."""
        return list(self._attribute_names)

    # -- synchronisation --------------------------------------------------------------------------
    def _sync(self, conn: sa.Connection) -> bool:
        """Catch up with the log; an empty state is first loaded from the snapshots when they are
        current. Returns whether it was so loaded."""
        loaded = False
        if self._load_pending:
            self._load_pending = False
            # a task's demonstrations are read when first needed, in a read transaction of their
            # own (not in ":memory:", whose one connection is the one in use here)
            lazy = self._lazy_tasks and (self._store.path is not None or not self._store.is_sqlite)
            read = self._store.read if lazy else None
            state, reason = loading.load_state(conn, self._new_state(), read)
            if state is not None:
                self._state, loaded = state, True
            log.info("%s: %s", self._store.url, reason)
        rows = conn.execute(
            sa.select(schema.events.c.id, schema.events.c.kind, schema.events.c.payload)
            .where(schema.events.c.id > self._state.head)
            .order_by(schema.events.c.id)
        ).all()
        if rows:
            self._state.replay((int(r[0]), r[1], r[2]) for r in rows)
            log.debug("%s: replayed events %d to %d", self._store.url, rows[0][0], rows[-1][0])
        return loaded

    def _mark_snapshots(self) -> None:
        """After a full replay at open: when the stored snapshots equal the replayed state, record
        them as current (a knowledge base written before the snapshot head existed, or by a writer
        that did not keep it), so that the next open loads them. The head is kept only if loading
        then succeeds; disagreeing snapshots are left alone for :meth:`verify` to report."""
        state = self._state
        replayed = state.snapshot(state.all_snapshot_keys())
        stored = self.stored_snapshots()
        if set(replayed) != set(stored) or not all(
            snapshot_close(replayed[k], stored[k]) for k in replayed
        ):
            log.warning(
                "%s: the stored snapshots differ from a replay of the event log; every open "
                "replays the log until they agree (see KnowledgeBase.verify)",
                self._store.url,
            )
            return
        try:
            with self._store.write() as conn:
                if self._store.head(conn) != state.head:
                    return  # another process wrote meanwhile; it marked its own snapshots
                e = schema.events
                row = conn.execute(
                    sa.select(e.c.kind, e.c.payload).where(e.c.id == state.head)
                ).one()
                loading.write_head(conn, state.head, row.kind, row.payload)
                loaded, reason = loading.load_state(conn, self._new_state())
                if loaded is None:
                    raise _Unmarked(reason)
        except _Unmarked as exc:  # rolled back: the snapshots agree, the tables do not
            log.warning("%s: every open replays the event log (%s)", self._store.url, exc)
        except (KnowledgeBaseError, sa.exc.DBAPIError) as exc:  # e.g. a read-only file
            log.info("%s: could not mark the snapshots as current (%s)", self._store.url, exc)

    def history(self, *, kind: str | None = None, limit: int | None = None) -> list[Event]:
        """The event log, oldest first (the newest ``limit`` events when given)."""
        self._check_open()
        kind, limit = optional_name(kind, "kind"), optional_count(limit, "limit")
        query = sa.select(schema.events).order_by(schema.events.c.id.desc())
        if kind is not None:
            query = query.where(schema.events.c.kind == kind)
        if limit is not None:
            query = query.limit(int(limit))
        with self._store.read() as conn:
            rows = conn.execute(query).all()
        return [
            Event(id=int(r.id), kind=r.kind, payload=r.payload, created_at=float(r.created_at))
            for r in reversed(rows)
        ]

    # -- integrity --------------------------------------------------------------------------------
    def rebuild(self) -> dict[str, Any]:
        """Replay the whole event log into fresh models; return their snapshot states."""
        self._check_open()
        with self._store.read() as conn:
            rows = conn.execute(
                sa.select(
                    schema.events.c.id, schema.events.c.kind, schema.events.c.payload
                ).order_by(schema.events.c.id)
            ).all()
        return self._replayed((int(r[0]), r[1], r[2]) for r in rows)

    def _replayed(self, events: Any) -> dict[str, Any]:
        """The snapshot states of a fresh state that applied ``events`` ``(id, kind, payload)``."""
        fresh = self._new_state()
        fresh.replay(events)
        return fresh.snapshot(fresh.all_snapshot_keys())

    def stored_snapshots(self) -> dict[str, Any]:
        """The snapshot states stored in the database."""
        self._check_open()
        with self._store.read() as conn:
            return {
                k: s
                for k, s in conn.execute(
                    sa.select(schema.snapshots.c.key, schema.snapshots.c.state)
                ).all()
            }

    def verify(self) -> list[str]:
        """What is not sound, empty when all is: the keys whose stored snapshot differs from a
        rebuild from the event log, then sentences for the rows (:mod:`~gxprob.knowledge.
        integrity`): events whose payload does not parse, rows without their event and events
        without their row, view clouds whose bytes differ from their event's digest. Never
        raises for what it finds; a log that cannot be replayed is reported too."""
        self._check_open()
        with self._store.read() as conn:
            events, problems = integrity.event_payloads(conn)
            problems += integrity.row_problems(conn, events)
            stored, unread = integrity.snapshot_states(conn)
        if problems or unread:  # a replay of a damaged log would fail or mislead: report it
            return problems + unread
        try:
            rebuilt = self._replayed(events)
        except Exception as exc:
            return [f"the event log does not replay: {type(exc).__name__}: {exc}"]
        keys = set(rebuilt) | set(stored)
        return sorted(k for k in keys if not snapshot_close(rebuilt.get(k), stored.get(k)))

    # -- packs ------------------------------------------------------------------------------------
    def load_pack(
        self,
        name: str | Path,
        scenario: str | None = None,
        *,
        asset_roots: Sequence[str | Path] | None = None,
    ) -> dict[str, int]:
        """Import a knowledge pack (``kb/<name>`` shipped with gxprob, or a folder); idempotent.

        ``asset_roots``: folders besides the pack's whose meshes and URDFs its simulated
        counterparts may name (also ``GXPROB_ASSET_ROOTS``; :mod:`gxprob.knowledge.assets`).

        Returns
        -------
        dict
            Counts of what was new: ``{"objects": ..., "views": ..., "demonstrations": ...}``.
        """
        from gxprob.knowledge.packs import load_pack

        return load_pack(self, name, scenario=scenario, asset_roots=asset_roots)


class _Unmarked(Exception):  # noqa: N818 (not an error: a reason to roll back)
    """The snapshots agree with the log but would not load; the head is not written."""
