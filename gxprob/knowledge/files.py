"""A knowledge base's SQLite file: when to open it read-only, and how a new one is made.

Read-only
    A file this process may not write (``chmod 444``, another user's file, a read-only mount), or
    whose folder it may not write (SQLite keeps its ``-wal`` and ``-shm`` files there), is opened
    read-only, as is one opened with ``read_only=True``: through SQLite's ``mode=ro`` URI with
    ``PRAGMA query_only`` on, so that no statement can write; in a folder this process cannot write,
    and with no ``-wal`` file beside it, with ``immutable=1`` too (SQLite could not create its
    shared-memory file there). A file without any write permission bit counts as read-only even
    for root, who may write anything: ``chmod 444`` says "do not write this".

A new file
    is built under a temporary name in the same folder (schema and ``gx_meta`` committed) and then
    hard-linked to its name, which fails when the name exists: two processes creating the same new
    file at once both succeed, one creating it and the other opening what the first made, and no
    process ever sees a half-made knowledge base. A file system without hard links falls back to
    creating the file in place. An existing file that is empty (0 bytes, or an SQLite database
    without tables) is never taken for a new knowledge base unless ``create=True`` asks for it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sqlite3
import time
import urllib.parse
import uuid
from collections.abc import Callable
from pathlib import Path

import sqlalchemy as sa

from gxprob.errors import KnowledgeBaseError

__all__ = [
    "checkpoint",
    "create_new",
    "enable_wal",
    "prepare",
    "read_only_reason",
    "sqlite_url",
]

log = logging.getLogger(__name__)


def _unwritable(path: Path) -> bool:
    try:
        return not os.access(path, os.W_OK) or not path.stat().st_mode & 0o222
    except OSError:
        return True


def read_only_reason(path: Path) -> str | None:
    """Why the existing file ``path`` must be opened read-only, or None when it may be written."""
    if _unwritable(path):
        return f"{path} is not writable"
    if _unwritable(path.parent):
        return f"the folder of {path} is not writable"
    return None


def sqlite_url(path: Path, *, read_only: bool) -> str:
    """The SQLAlchemy URL of the file ``path``: a ``mode=ro`` URI when ``read_only``."""
    if not read_only:
        return f"sqlite:///{path}"
    immutable = not os.access(path.parent, os.W_OK) and not Path(f"{path}-wal").exists()
    query = "mode=ro" + ("&immutable=1" if immutable else "")
    return f"sqlite:///file:{urllib.parse.quote(str(path))}?{query}&uri=true"


def create_new(path: Path, build: Callable[[sa.Connection], None]) -> bool:
    """Make the knowledge base ``path`` (missing) with ``build(conn)`` in a write transaction.

    Returns
    -------
    bool
        Whether this call made it: False when another process made it first (then it is complete,
        open it) or when the file system has no hard links (then the caller creates it in place).
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.new")
    engine = sa.create_engine(f"sqlite:///{tmp}")
    try:
        with engine.begin() as conn:
            build(conn)
        engine.dispose()
        try:
            os.link(tmp, path)
        except FileExistsError:
            log.info("%s was created by another process meanwhile; opening it", path)
            return False
        except OSError as exc:  # no hard links here
            log.info("%s: no hard link (%s); creating the knowledge base in place", path, exc)
            return False
        return True
    finally:
        engine.dispose()
        for leftover in (tmp, Path(f"{tmp}-journal")):
            with contextlib.suppress(OSError):
                leftover.unlink()


def prepare(
    path: Path, build: Callable[[sa.Connection], None], *, refuse_missing: bool
) -> tuple[bool, str | None]:
    """Before a store's engine is made on ``path``: refuse a folder, refuse a missing file when
    ``refuse_missing`` or create it (:func:`create_new`).

    Returns
    -------
    (bool, str or None)
        Whether the caller must create the knowledge base in place (no hard links), and why the
        existing file is read-only (:func:`read_only_reason`).
    """
    if path.is_dir():
        raise KnowledgeBaseError(f"{path} is a folder; give the path of a knowledge-base file")
    if path.exists():
        return False, read_only_reason(path)
    if refuse_missing:
        raise KnowledgeBaseError(
            f"no knowledge base at {path}; check the path, or create one "
            "(KnowledgeBase.open(path, create=True); in the CLI --create)"
        )
    if not path.parent.is_dir():
        raise KnowledgeBaseError(f"the folder {path.parent} does not exist; create it first")
    try:
        create_new(path, build)
    except (sa.exc.OperationalError, OSError) as exc:
        raise KnowledgeBaseError(
            f"cannot create the knowledge base {path} ({exc}); check that you may write its folder"
        ) from exc
    return not path.exists(), None


def enable_wal(engine: sa.Engine, url: str, timeout_s: float) -> None:
    """Switch the file to WAL once. Changing the journal mode needs the file to itself, which the
    busy timeout does not wait for: while another handle opens, upgrades or writes it, retry until
    ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    raw = engine.raw_connection()
    try:
        con = raw.driver_connection
        while True:
            try:
                mode = con.execute("PRAGMA journal_mode").fetchone()[0]
                if str(mode).lower() != "wal":
                    con.execute("PRAGMA journal_mode = WAL")
                return
            except sqlite3.OperationalError as exc:
                if "locked" not in str(exc) or time.monotonic() > deadline:
                    raise KnowledgeBaseError(
                        f"{url} could not be switched to WAL mode ({exc}); another process holds "
                        "it: retry, or check for a hung process"
                    ) from exc
                time.sleep(0.05)
    finally:
        raw.close()


def checkpoint(engine: sa.Engine, url: str) -> None:
    """Copy the WAL into the database file as far as readers allow, without waiting (at close:
    a WAL file lost afterwards then loses nothing that was checkpointed)."""
    try:
        raw = engine.raw_connection()
        try:
            raw.driver_connection.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
        finally:
            raw.close()
    except (sa.exc.DBAPIError, sqlite3.Error) as exc:
        log.info("%s: no checkpoint at close (%s)", url, exc)
