"""The store: a SQLAlchemy engine on a SQLite file (WAL, foreign keys on) or a PostgreSQL URL.

It opens or creates the schema, refuses files that are not gxprob knowledge bases, and hands out
read and write transactions. On SQLite a write transaction starts with ``BEGIN IMMEDIATE`` so that
concurrent writers queue on the database lock instead of failing half-way.
"""

from __future__ import annotations

import contextlib
import json
import logging
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Connection, Engine
from sqlalchemy.pool import StaticPool

from gxprob.errors import KnowledgeBaseError, ValidationError
from gxprob.knowledge import schema

__all__ = ["Store", "url_from"]

log = logging.getLogger(__name__)

#: How long a writer waits for another process's write lock before giving up (s).
BUSY_TIMEOUT_S = 60.0


def url_from(path_or_url: str | Path) -> str:
    """The SQLAlchemy URL of a path, ``":memory:"`` or a URL (returned unchanged)."""
    if isinstance(path_or_url, Path):
        return f"sqlite:///{path_or_url.expanduser().resolve()}"
    if not isinstance(path_or_url, str) or not path_or_url:
        raise ValidationError(
            f"open() takes a file path, ':memory:' or a SQLAlchemy URL, got {path_or_url!r}"
        )
    if path_or_url == ":memory:":
        return "sqlite://"
    if "://" in path_or_url:
        return path_or_url
    return f"sqlite:///{Path(path_or_url).expanduser().resolve()}"


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    dbapi_connection.isolation_level = None  # we issue BEGIN ourselves
    cur = dbapi_connection.cursor()
    cur.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
    cur.execute("PRAGMA foreign_keys = ON")
    # NORMAL is durable against a crash of the process (the WAL is fsynced at checkpoints); only a
    # power loss may drop the newest transactions. FULL costs an fsync per commit.
    cur.execute("PRAGMA synchronous = NORMAL")
    cur.close()


def _sqlite_begin(conn: Connection) -> None:
    mode = "IMMEDIATE" if conn.get_execution_options().get("gx_write") else "DEFERRED"
    conn.exec_driver_sql(f"BEGIN {mode}")


class Store:
    """Owns the engine and the schema of one knowledge base.

    Parameters
    ----------
    path_or_url : str or Path
        A SQLite file path (created when missing), ``":memory:"`` or a SQLAlchemy URL
        (``postgresql+psycopg://user@host/db``).

    Raises
    ------
    KnowledgeBaseError
        The file is not a database, holds another application's tables, or has a schema this
        version of gxprob cannot read.
    """

    def __init__(self, path_or_url: str | Path) -> None:
        self.url = url_from(path_or_url)
        self.is_sqlite = self.url.startswith("sqlite")
        self.engine = self._make_engine()
        try:
            self._check_or_create_schema()
            if self.is_sqlite and self.url != "sqlite://":
                # WAL is a property of the file: set only once the file is known to be ours, so
                # that a foreign database handed to open() is not rewritten.
                raw = self.engine.raw_connection()
                try:
                    raw.driver_connection.execute("PRAGMA journal_mode = WAL")
                finally:
                    raw.close()
        except KnowledgeBaseError:
            self.engine.dispose()
            raise
        except sa.exc.DatabaseError as exc:
            self.engine.dispose()
            raise KnowledgeBaseError(
                f"{path_or_url!s} is not a gxprob knowledge base ({exc.orig}); "
                "give the path of a new file to create one, or restore the file from a backup"
            ) from exc

    # -- engine -----------------------------------------------------------------------------------
    def _make_engine(self) -> Engine:
        if self.is_sqlite:
            kwargs: dict[str, Any] = {"connect_args": {"check_same_thread": False}}
            if self.url == "sqlite://":
                kwargs["poolclass"] = StaticPool
            else:
                path = Path(self.url.removeprefix("sqlite:///"))
                if path.is_dir():
                    raise KnowledgeBaseError(
                        f"{path} is a folder; give the path of a knowledge-base file"
                    )
                if not path.parent.exists():
                    raise KnowledgeBaseError(
                        f"the folder {path.parent} does not exist; create it first"
                    )
            engine = sa.create_engine(self.url, **kwargs)
            sa.event.listen(engine, "connect", _sqlite_pragmas)
            sa.event.listen(engine, "begin", _sqlite_begin)
            return engine
        try:
            return sa.create_engine(self.url, pool_pre_ping=True)
        except (sa.exc.ArgumentError, sa.exc.NoSuchModuleError, ImportError) as exc:
            raise KnowledgeBaseError(
                f"cannot use the database URL {self.url!r} ({exc}); for PostgreSQL install the "
                "extra: pip install 'gxprob[postgres]'"
            ) from exc

    def _check_or_create_schema(self) -> None:
        inspector = sa.inspect(self.engine)
        present = set(inspector.get_table_names())
        ours = present & schema.TABLE_NAMES
        if not present:
            with self.write() as conn:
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
            return
        if schema.meta.name not in present:
            raise KnowledgeBaseError(
                f"{self.url} holds tables of another application ({sorted(present)[:5]}); "
                "gxprob does not write into foreign databases: give a new file or an empty database"
            )
        with self.read() as conn:
            rows = dict(conn.execute(sa.select(schema.meta.c.key, schema.meta.c.value)).all())
        version = int(rows.get("schema_version", "0"))
        if rows.get("application") != "gxprob":
            raise KnowledgeBaseError(
                f"{self.url} is not a gxprob knowledge base (no application tag)"
            )
        if version > schema.SCHEMA_VERSION:
            raise KnowledgeBaseError(
                f"{self.url} was written by a newer gxprob (schema {version}, this one reads up to "
                f"{schema.SCHEMA_VERSION}); upgrade gxprob"
            )
        if version < schema.SCHEMA_VERSION:
            raise KnowledgeBaseError(
                f"{self.url} has schema {version}, older than {schema.SCHEMA_VERSION}, and no "
                "migration is defined for it; export it with the gxprob version that wrote it"
            )
        missing = schema.TABLE_NAMES - ours
        if missing:
            raise KnowledgeBaseError(
                f"{self.url} lacks the tables {sorted(missing)}: it is damaged; restore a backup"
            )

    # -- transactions -----------------------------------------------------------------------------
    @contextlib.contextmanager
    def read(self) -> Iterator[Connection]:
        """A read transaction (a consistent snapshot of the database)."""
        with self.engine.connect() as conn, conn.begin():
            yield conn

    @contextlib.contextmanager
    def write(self) -> Iterator[Connection]:
        """A write transaction: everything inside commits together or not at all."""
        with self.engine.connect() as conn:
            conn = conn.execution_options(gx_write=True)
            with conn.begin():
                yield conn

    def dispose(self) -> None:
        """Close every pooled connection."""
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
