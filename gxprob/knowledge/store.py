"""The store: a SQLAlchemy engine on a SQLite file (WAL, foreign keys on) or a PostgreSQL URL.

It opens, creates or upgrades the schema, refuses files that are not gxprob knowledge bases, and
hands out read and write transactions. Writers are serialised, so that each one catches up with the
event log and appends to it under one lock and event ids grow in commit order:

- SQLite: a write transaction starts with ``BEGIN IMMEDIATE``, so concurrent writers queue on the
  database lock (up to :data:`BUSY_TIMEOUT_S`) instead of failing at commit. Readers never block
  (WAL) and see the database as of their first read.
- PostgreSQL: a write transaction (READ COMMITTED) first takes a transaction-scoped advisory lock
  keyed by the knowledge base's schema; a read transaction is REPEATABLE READ and read-only, so all
  its statements see one snapshot.

SQL is built with SQLAlchemy constructs and bound parameters only; the few literal statements
(``BEGIN``, pragmas, the lock timeout) are constants.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Connection, Engine
from sqlalchemy.pool import StaticPool

from gxprob.errors import KnowledgeBaseError, ValidationError
from gxprob.knowledge import files, migrations, schema

__all__ = ["BUSY_TIMEOUT_S", "SYNCHRONOUS", "Store", "url_from"]

log = logging.getLogger(__name__)

#: How long a writer waits for another writer's lock before giving up (s).
BUSY_TIMEOUT_S = 60.0

_SQLITE_PRAGMAS = (
    f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}",
    "PRAGMA foreign_keys = ON",
    # SQL functions named inside a file's schema (views, triggers, defaults) may not have effects
    "PRAGMA trusted_schema = OFF",
)
#: ``synchronous`` of :class:`Store`: NORMAL is durable against a crash of the process (the WAL is
#: fsynced at checkpoints), only a power loss may drop the newest transactions; FULL fsyncs the WAL
#: at every commit (durable against power loss, slower: see tests/benchmarks/bench_kb.py).
SYNCHRONOUS = {"normal": "PRAGMA synchronous = NORMAL", "full": "PRAGMA synchronous = FULL"}
_SQLITE_QUERY_ONLY = "PRAGMA query_only = ON"
_SQLITE_BEGIN = {True: "BEGIN IMMEDIATE", False: "BEGIN DEFERRED"}
_SQLITE_CODE_OBJECTS = sa.text(
    "SELECT type, name FROM sqlite_master WHERE type IN ('trigger', 'view') ORDER BY name"
)
_PG_LOCK_TIMEOUT = f"SET LOCAL lock_timeout = '{int(BUSY_TIMEOUT_S * 1000)}ms'"
_PG_CURRENT_SCHEMA = sa.text("SELECT current_schema()")


def url_from(path_or_url: str | Path) -> str:
    """The SQLAlchemy URL of a path, ``":memory:"`` or a URL.

    ``postgresql://`` and ``postgres://`` URLs use the psycopg (3) driver of the ``postgres`` extra.
    """
    if "\x00" in str(path_or_url):
        raise ValidationError(
            f"open() got a path with a NUL character, which no file system takes: {path_or_url!r}"
        )
    if isinstance(path_or_url, Path):
        return f"sqlite:///{path_or_url.expanduser().resolve()}"
    if not isinstance(path_or_url, str) or not path_or_url:
        raise ValidationError(
            f"open() takes a file path, ':memory:' or a SQLAlchemy URL, got {path_or_url!r}"
        )
    if path_or_url == ":memory:":
        return "sqlite://"
    for prefix in ("postgresql://", "postgres://"):
        if path_or_url.startswith(prefix):
            return "postgresql+psycopg://" + path_or_url.removeprefix(prefix)
    if "://" in path_or_url:
        return path_or_url
    return f"sqlite:///{Path(path_or_url).expanduser().resolve()}"


def _redacted(url: str) -> str:
    if url.startswith("sqlite"):
        return url
    try:
        return sa.engine.make_url(url).render_as_string(hide_password=True)
    except sa.exc.ArgumentError:
        return "<unparsable database URL>"


@contextlib.contextmanager
def _bad_values() -> Iterator[None]:
    """Turn the drivers' refusals of a bound value into a :class:`ValidationError`."""
    try:
        yield
    except UnicodeEncodeError as exc:
        raise ValidationError(
            f"the text {exc.object[max(0, exc.start - 10) : exc.end + 10]!r} holds characters "
            "that are not valid Unicode (lone surrogates) and cannot be stored or looked up; "
            "pass valid text"
        ) from exc
    except sa.exc.DataError as exc:
        raise ValidationError(
            f"the database refused a value ({exc.orig}); text must not hold NUL characters "
            "and must fit its column (names 256 characters, sources 512)"
        ) from exc


def _sqlite_pragmas(extra: tuple[str, ...]) -> Callable[[Any, Any], None]:
    def on_connect(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None  # we issue BEGIN ourselves
        cur = dbapi_connection.cursor()
        for pragma in (*_SQLITE_PRAGMAS, *extra):
            cur.execute(pragma)
        cur.close()

    return on_connect


def _sqlite_begin(conn: Connection) -> None:
    conn.exec_driver_sql(_SQLITE_BEGIN[bool(conn.get_execution_options().get("gx_write"))])


class Store:
    """Owns the engine and the schema of one knowledge base.

    Parameters
    ----------
    path_or_url : str or Path
        A SQLite file path (created when missing), ``":memory:"`` or a SQLAlchemy URL
        (``postgresql://user:password@host/db``; a ``?options=-csearch_path%3D<schema>`` query keeps
        several knowledge bases in one database).
    create : bool, optional
        None: a missing SQLite file is created, an existing empty one (0 bytes, or an SQLite
        database without tables) refused. True: an empty file is made a knowledge base too.
        False: a missing file is refused. (``":memory:"`` and PostgreSQL always create.)
    read_only : bool
        Open for reading only: every write raises :class:`KnowledgeBaseError`. A SQLite file this
        process may not write is opened so anyway (:mod:`gxprob.knowledge.files`).
    synchronous : {"normal", "full"}
        SQLite's ``synchronous`` (:data:`SYNCHRONOUS`).

    Attributes
    ----------
    url : str
        The URL with any password masked (safe to log and print).
    path : Path or None
        The SQLite file, None for ``":memory:"`` and PostgreSQL.
    read_only : str or None
        Why the store is read-only (a sentence), None when it is writable.

    Raises
    ------
    KnowledgeBaseError
        The file is not a database, holds another application's tables or SQL triggers, has a
        schema this version of gxprob cannot read or upgrade, or the server cannot be reached.
    """

    def __init__(
        self,
        path_or_url: str | Path,
        *,
        create: bool | None = None,
        read_only: bool = False,
        synchronous: str = "normal",
    ) -> None:
        if synchronous not in SYNCHRONOUS:
            raise ValidationError(
                f"synchronous must be one of {sorted(SYNCHRONOUS)}, got {synchronous!r}"
            )
        self._synchronous = synchronous
        self._url = url_from(path_or_url)
        self.url = _redacted(self._url)
        self.is_sqlite = self._url.startswith("sqlite")
        self.path: Path | None = None
        if self.is_sqlite and self._url != "sqlite://":
            self.path = Path(self._url.removeprefix("sqlite:///"))
        self.read_only: str | None = "it was opened with read_only=True" if read_only else None
        self._create = create
        self._in_place = False  # a new file made in place (no hard links): its tables are made here
        self._lock_key = 0
        if self.path is not None:
            self._prepare_file()
        self.engine = self._make_engine()
        try:
            if not self.is_sqlite:
                self._lock_key = self._pg_lock_key()
            self._check_or_create_schema()
            if self.path is not None and self.read_only is None:
                # WAL is a property of the file: set only once the file is known to be ours, so
                # that a foreign database handed to open() is not rewritten.
                self._enable_wal()
        except KnowledgeBaseError:
            self.engine.dispose()
            raise
        except sa.exc.OperationalError as exc:
            self.engine.dispose()
            if self.is_sqlite:
                raise KnowledgeBaseError(
                    f"{self.url} cannot be opened ({exc.orig}); check that the file is a gxprob "
                    "knowledge base and that you may read it and its folder"
                ) from exc
            raise KnowledgeBaseError(
                f"cannot reach the database {self.url} ({exc.orig}); check that the server runs "
                "and that the URL, user and password are right"
            ) from exc
        except sa.exc.DatabaseError as exc:
            self.engine.dispose()
            raise KnowledgeBaseError(
                f"{path_or_url if self.is_sqlite else self.url} is not a gxprob knowledge base "
                f"({exc.orig}); give the path of a new file to create one, or restore the file "
                "from a backup"
            ) from exc

    def _prepare_file(self) -> None:
        """Before the engine (:func:`files.prepare`): refuse a folder or a missing file not to be
        created, make a new file atomically, and find whether the file is read-only."""
        assert self.path is not None
        refuse = self._create is False or self.read_only is not None
        self._in_place, reason = files.prepare(self.path, self._build, refuse_missing=refuse)
        self.read_only = self.read_only or reason

    def __repr__(self) -> str:
        return f"Store({self.url!r})"

    # -- engine -----------------------------------------------------------------------------------
    def _enable_wal(self) -> None:
        files.enable_wal(self.engine, self.url, BUSY_TIMEOUT_S)

    def _make_engine(self) -> Engine:
        if self.is_sqlite:
            kwargs: dict[str, Any] = {"connect_args": {"check_same_thread": False}}
            url = self._url
            if self.path is None:
                kwargs["poolclass"] = StaticPool
            else:
                url = files.sqlite_url(self.path, read_only=self.read_only is not None)
            extra = (SYNCHRONOUS[self._synchronous],)
            if self.read_only is not None:
                extra += (_SQLITE_QUERY_ONLY,)
            engine = sa.create_engine(url, **kwargs)
            sa.event.listen(engine, "connect", _sqlite_pragmas(extra))
            sa.event.listen(engine, "begin", _sqlite_begin)
            return engine
        try:
            return sa.create_engine(self._url, pool_pre_ping=True)
        except (sa.exc.ArgumentError, sa.exc.NoSuchModuleError, ImportError) as exc:
            raise KnowledgeBaseError(
                f"cannot use the database URL {self.url!r} ({exc}); for PostgreSQL install the "
                "extra: pip install 'gxprob[postgres]'"
            ) from exc

    def _pg_lock_key(self) -> int:
        """The advisory-lock key of this knowledge base: a hash of its PostgreSQL schema's name."""
        with self.engine.connect() as conn:
            name = conn.execute(_PG_CURRENT_SCHEMA).scalar()
        if name is None:
            raise KnowledgeBaseError(
                f"{self.url}: the search_path names no existing schema; create the schema first "
                "(CREATE SCHEMA ...) or drop the search_path option"
            )
        digest = hashlib.sha256(f"gxprob:{name}".encode()).digest()
        return int.from_bytes(digest[:8], "big", signed=True)

    # -- schema -----------------------------------------------------------------------------------
    def _table_names(self, conn: Connection | None = None) -> set[str]:
        return set(sa.inspect(self.engine if conn is None else conn).get_table_names())

    def _check_or_create_schema(self) -> None:
        present = self._table_names()
        if not present and self.read_only is not None:
            raise KnowledgeBaseError(
                f"{self.url} holds no knowledge base (no tables), and it is read-only "
                f"({self.read_only}): nothing to read"
            )
        if not present and self.path is not None and not (self._create or self._in_place):
            raise KnowledgeBaseError(
                f"{self.path} is an empty file or an SQLite database without tables, not a "
                "knowledge base; check the path, or make one in it with "
                "KnowledgeBase.open(path, create=True) (in the CLI --create)"
            )
        if not present:
            with self.write() as conn:
                # another process may have created it while this one waited for the lock
                if not self._table_names(conn):
                    self._build(conn)
                    return
            present = self._table_names()
        if schema.meta.name not in present:
            raise KnowledgeBaseError(
                f"{self.url} holds tables of another application ({sorted(present)[:5]}); "
                "gxprob does not write into foreign databases: give a new file or an empty database"
            )
        if self.is_sqlite:
            self._refuse_code_objects()
        with self.read() as conn:
            rows = dict(conn.execute(sa.select(schema.meta.c.key, schema.meta.c.value)).all())
        if rows.get("application") != "gxprob":
            raise KnowledgeBaseError(
                f"{self.url} is not a gxprob knowledge base (no application tag)"
            )
        try:
            version = int(rows.get("schema_version", "0"))
        except ValueError:
            raise KnowledgeBaseError(
                f"{self.url} records the schema version {rows.get('schema_version')!r}, which is "
                "not a number: the file is damaged; restore a backup"
            ) from None
        if version > schema.SCHEMA_VERSION:
            raise KnowledgeBaseError(
                f"{self.url} was written by a newer gxprob (schema {version}, this one reads up to "
                f"{schema.SCHEMA_VERSION}); upgrade gxprob"
            )
        if version < schema.SCHEMA_VERSION:
            if self.read_only is not None:
                raise KnowledgeBaseError(
                    f"{self.url} has the schema {version} of an older gxprob and is read-only "
                    f"({self.read_only}); open it once writable to upgrade it to schema "
                    f"{schema.SCHEMA_VERSION}"
                )
            migrations.upgrade(self, version)
        self._check_columns()

    def _build(self, conn: Connection) -> None:
        schema.metadata.create_all(conn)
        conn.execute(
            schema.meta.insert(),
            [
                {"key": "schema_version", "value": str(schema.SCHEMA_VERSION)},
                {"key": "created_at", "value": json.dumps(time.time())},
                {"key": "application", "value": "gxprob"},
            ],
        )
        log.info("created knowledge base %s", self.url)

    def _refuse_code_objects(self) -> None:
        with self.read() as conn:
            found = conn.execute(_SQLITE_CODE_OBJECTS).all()
        if found:
            names = [f"{kind} {name}" for kind, name in found[:5]]
            raise KnowledgeBaseError(
                f"{self.url} holds SQL triggers or views ({names}) that gxprob never creates and "
                "that could change data behind its back; refusing to open it. Restore a backup "
                "or export the knowledge base from a trusted copy"
            )

    def _check_columns(self) -> None:
        inspector = sa.inspect(self.engine)
        present = set(inspector.get_table_names())
        missing = schema.TABLE_NAMES - present
        if missing:
            raise KnowledgeBaseError(
                f"{self.url} lacks the tables {sorted(missing)}: it is damaged; restore a backup"
            )
        for table in schema.metadata.sorted_tables:
            found = {c["name"] for c in inspector.get_columns(table.name)}
            expected = {c.name for c in table.columns}
            if found != expected:
                raise KnowledgeBaseError(
                    f"{self.url}: table {table.name} has the columns {sorted(found)}, schema "
                    f"{schema.SCHEMA_VERSION} defines {sorted(expected)}: the file is damaged or "
                    "was changed by another program; restore a backup"
                )

    # -- transactions -----------------------------------------------------------------------------
    @contextlib.contextmanager
    def read(self) -> Iterator[Connection]:
        """A read transaction: every statement in it sees the same state of the database.

        Values the database cannot hold raise :class:`ValidationError`; other database failures
        raise :class:`KnowledgeBaseError`.
        """
        with self._connect() as conn:
            if not self.is_sqlite:
                conn = conn.execution_options(
                    isolation_level="REPEATABLE READ", postgresql_readonly=True
                )
            try:
                with _bad_values(), conn.begin():
                    yield conn
            except sa.exc.DBAPIError as exc:
                raise KnowledgeBaseError(
                    f"could not read {self.url} ({exc.orig}); check the database"
                ) from exc

    @contextlib.contextmanager
    def write(self) -> Iterator[Connection]:
        """A write transaction holding the writers' lock: it commits whole or not at all.

        Values the database cannot hold (text that is not valid Unicode; on PostgreSQL also NUL
        characters and over-long strings) raise :class:`ValidationError` after the rollback.
        """
        if self.read_only is not None:
            raise self._read_only_error()
        with self._connect() as conn:
            conn = conn.execution_options(gx_write=True)
            try:
                tx = conn.begin()
                if not self.is_sqlite:
                    conn.exec_driver_sql(_PG_LOCK_TIMEOUT)
                    conn.execute(sa.select(sa.func.pg_advisory_xact_lock(self._lock_key)))
            except sa.exc.OperationalError as exc:
                if "readonly" in str(exc.orig):
                    raise self._read_only_error(str(exc.orig)) from exc
                raise KnowledgeBaseError(
                    f"could not take the write lock of {self.url} within {BUSY_TIMEOUT_S:.0f} s "
                    f"({exc.orig}); another process holds it: retry later"
                ) from exc
            try:
                with _bad_values(), tx:
                    yield conn
            except sa.exc.OperationalError as exc:
                if "readonly" in str(exc.orig):  # e.g. a read-only mount that root may not write
                    raise self._read_only_error(str(exc.orig)) from exc
                raise

    def _read_only_error(self, why: str | None = None) -> KnowledgeBaseError:
        return KnowledgeBaseError(
            f"{self.url} is read-only ({why or self.read_only}): nothing was written. Open a "
            "writable copy, or make the file and its folder writable and open it again"
        )

    @contextlib.contextmanager
    def _connect(self) -> Iterator[Connection]:
        try:
            conn = self.engine.connect()
        except sa.exc.OperationalError as exc:
            raise KnowledgeBaseError(f"cannot connect to {self.url} ({exc.orig})") from exc
        with conn:
            yield conn

    def dispose(self) -> None:
        """Checkpoint the WAL of a writable SQLite file (as much as readers allow, without
        waiting), then close every pooled connection."""
        if self.path is not None and self.read_only is None:
            files.checkpoint(self.engine, self.url)
        self.engine.dispose()

    # -- small helpers used by the facade -----------------------------------------------------------
    @staticmethod
    def append_event(conn: Connection, kind: str, payload: dict[str, Any]) -> int:
        """Append one event row and return its id."""
        result = conn.execute(
            schema.events.insert().values(kind=kind, payload=payload, created_at=time.time())
        )
        return int(result.inserted_primary_key[0])

    def put_snapshots(self, conn: Connection, event_id: int, states: dict[str, Any]) -> None:
        """Insert or replace snapshot rows ``key -> state`` as of ``event_id``."""
        if not states:
            return
        keys = list(states)
        conn.execute(schema.snapshots.delete().where(schema.snapshots.c.key.in_(keys)))
        conn.execute(
            schema.snapshots.insert(),
            [{"key": k, "event_id": event_id, "state": states[k]} for k in keys],
        )

    @staticmethod
    def head(conn: Connection) -> int:
        """Id of the newest event (0 for an empty log)."""
        value = conn.execute(sa.select(sa.func.max(schema.events.c.id))).scalar()
        return int(value or 0)
