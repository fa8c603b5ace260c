"""Schema versions of a knowledge base: a fingerprint of each released schema and the steps that
upgrade an older knowledge base to the current one.

Opening a knowledge base whose schema is older than :data:`~gxprob.knowledge.schema.SCHEMA_VERSION`
runs the steps from its version up, inside one write transaction that also records the new version,
so an upgrade happens completely or not at all. A SQLite file is first copied next to itself
(``kb.sqlite`` -> ``kb.schema1.bak.sqlite``) with SQLite's online-backup API, which gives a
consistent copy even while other processes read it. On PostgreSQL the DDL is transactional as well;
no copy is made there: dump the database (``pg_dump``) before upgrading gxprob. A version with no
path to the current one is refused with a message that says so, and nothing is written.

Adding a schema version: change ``schema.py``, bump ``SCHEMA_VERSION``, append a :class:`Migration`
from the previous version to :data:`MIGRATIONS`, and add the new :func:`fingerprint` to
:data:`FINGERPRINTS` (a test fails until all three agree).
"""

from __future__ import annotations

import hashlib
import json
import logging
import sqlite3
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import sqlalchemy as sa
from sqlalchemy.engine import Connection

from gxprob.errors import KnowledgeBaseError
from gxprob.knowledge import schema

if TYPE_CHECKING:
    from gxprob.knowledge.store import Store

__all__ = [
    "FINGERPRINTS",
    "MIGRATIONS",
    "Migration",
    "backup_path",
    "backup_sqlite",
    "fingerprint",
    "plan",
    "upgrade",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Migration:
    """One upgrade step, from schema ``from_version`` to ``from_version + 1``.

    Attributes
    ----------
    from_version : int
        The schema this step reads.
    description : str
        What it changes (logged and recorded in ``gx_meta``).
    upgrade : callable
        ``upgrade(conn)`` runs the DDL and data changes on an open write transaction; it must not
        commit. Write it with SQLAlchemy constructs or constant SQL only (no formatted strings).
    """

    from_version: int
    description: str
    upgrade: Callable[[Connection], None]

    @property
    def to_version(self) -> int:
        return self.from_version + 1


#: Upgrade steps in version order. Schema 1 is the first released schema, so none exist yet.
MIGRATIONS: tuple[Migration, ...] = ()

#: :func:`fingerprint` of every released schema.
FINGERPRINTS: dict[int, str] = {
    1: "81a268e77d28e55e6499329bc15d4440a464f8810426f743f1fdb03e73b80430",
}


def _type_name(col: sa.Column[Any]) -> str:
    t = col.type
    length = getattr(t, "length", None)
    return type(t).__name__ + (f"({length})" if length else "")


def fingerprint(metadata: sa.MetaData | None = None) -> str:
    """A sha256 of the tables, columns (name, type, nullability, keys) and indexes of a schema.

    Type names come from the SQLAlchemy type classes, not from a dialect, so the fingerprint is the
    same for SQLite and PostgreSQL and stable across SQLAlchemy releases.
    """
    metadata = schema.metadata if metadata is None else metadata
    description = []
    for table in sorted(metadata.tables.values(), key=lambda t: t.name):
        columns = [
            [
                c.name,
                _type_name(c),
                bool(c.nullable),
                bool(c.primary_key),
                bool(c.unique),
                sorted(fk.target_fullname for fk in c.foreign_keys),
            ]
            for c in table.columns
        ]
        indexes = sorted(
            [i.name or "", [c.name for c in i.columns], bool(i.unique)] for i in table.indexes
        )
        description.append([table.name, columns, indexes])
    return hashlib.sha256(json.dumps(description, sort_keys=True).encode()).hexdigest()


def plan(version: int, target: int | None = None) -> list[Migration]:
    """The steps from ``version`` to ``target`` (default: the current schema), in order.

    Raises
    ------
    KnowledgeBaseError
        Some step on the way is not defined.
    """
    target = schema.SCHEMA_VERSION if target is None else target
    steps = {m.from_version: m for m in MIGRATIONS}
    out = []
    for v in range(version, target):
        if v not in steps:
            raise KnowledgeBaseError(
                f"the knowledge base has schema {version} and this gxprob reads schema {target}, "
                f"but no upgrade from schema {v} is defined; open it with the gxprob version that "
                "wrote it and export its demonstrations, or restore a newer backup"
            )
        out.append(steps[v])
    return out


def backup_path(path: Path, version: int) -> Path:
    """Where the copy of ``path`` made before upgrading it from ``version`` goes (never overwritten)."""
    candidate = path.with_name(f"{path.stem}.schema{version}.bak{path.suffix}")
    n = 1
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.stem}.schema{version}.bak{n}{path.suffix}")
    return candidate


def backup_sqlite(path: Path, version: int, timeout_s: float = 60.0) -> Path:
    """Copy a SQLite knowledge base with the online-backup API; return the copy's path.

    The copy is a single self-contained file (rollback journal, not WAL).
    """
    dest = backup_path(path, version)
    src = sqlite3.connect(path, timeout=timeout_s)
    try:
        out = sqlite3.connect(dest, timeout=timeout_s)
        try:
            src.backup(out)
            out.execute("PRAGMA journal_mode = DELETE")
        finally:
            out.close()
    finally:
        src.close()
    log.info("copied %s to %s before upgrading it from schema %d", path, dest, version)
    return dest


def _stored_version(conn: Connection) -> int:
    value = conn.execute(
        sa.select(schema.meta.c.value).where(schema.meta.c.key == "schema_version")
    ).scalar()
    return int(value or 0)


def upgrade(store: Store, version: int) -> Path | None:
    """Upgrade ``store`` from schema ``version`` to the current one; return the backup's path.

    The version is read again inside the write transaction, so when several processes open an old
    knowledge base at once exactly one of them upgrades it (and makes the copy).

    Raises
    ------
    KnowledgeBaseError
        No upgrade path, or a step failed (then nothing was changed; the copy stays).
    """
    target = schema.SCHEMA_VERSION
    plan(version, target)  # refuse before writing anything
    backup: Path | None = None
    try:
        with store.write() as conn:
            found = _stored_version(conn)
            if found >= target:
                return None
            steps = plan(found, target)
            if store.path is not None:
                backup = backup_sqlite(store.path, found)
            for step in steps:
                log.info(
                    "upgrading %s: schema %d -> %d (%s)",
                    store.url,
                    step.from_version,
                    step.to_version,
                    step.description,
                )
                step.upgrade(conn)
            conn.execute(
                schema.meta.update()
                .where(schema.meta.c.key == "schema_version")
                .values(value=str(target))
            )
            history_row = conn.execute(
                sa.select(schema.meta.c.value).where(schema.meta.c.key == "migrations")
            ).scalar()
            history = json.loads(history_row) if history_row else []
            history += [
                {
                    "from": s.from_version,
                    "to": s.to_version,
                    "description": s.description,
                    "at": time.time(),
                    "backup": None if backup is None else str(backup),
                }
                for s in steps
            ]
            if history_row is None:
                conn.execute(
                    schema.meta.insert().values(key="migrations", value=json.dumps(history))
                )
            else:
                conn.execute(
                    schema.meta.update()
                    .where(schema.meta.c.key == "migrations")
                    .values(value=json.dumps(history))
                )
    except KnowledgeBaseError:
        raise
    except Exception as exc:
        where = "" if backup is None else f"; a copy made before the upgrade is at {backup}"
        raise KnowledgeBaseError(
            f"upgrading {store.url} from schema {version} to {target} failed ({exc}); the "
            f"knowledge base was left unchanged{where}"
        ) from exc
    log.info("upgraded %s from schema %d to %d", store.url, version, target)
    return backup
