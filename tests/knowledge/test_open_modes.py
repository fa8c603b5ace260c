"""How a knowledge base is opened (issue 18): read-only files, empty files that only an explicit
create makes a knowledge base, a race of two creators, the cheap integrity check at open, the WAL
checkpoint at close and the ``synchronous`` option."""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import shutil
import sqlite3
import time
from pathlib import Path

import pytest
import sqlalchemy as sa

import gxprob as gx
from gxprob.errors import KnowledgeBaseError, ValidationError
from gxprob.knowledge import integrity, schema
from tests.knowledge._support import table_state

IS_ROOT = os.geteuid() == 0


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def taught(tmp_path, can):
    """A closed knowledge-base file with a view and a demonstration."""
    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        kb.observe(can, "can")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.4))
    return path


def _refuses_writes(kb, can) -> None:
    before = table_state(kb)
    for write in (
        lambda: kb.observe(can, "other"),
        lambda: kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.6)),
        lambda: kb.set_simulated("can", {"kind": "box", "size": [0.1, 0.1, 0.1]}),
    ):
        with pytest.raises(KnowledgeBaseError, match="is read-only") as caught:
            write()
        assert "another process" not in str(caught.value)
        assert "nothing was written" in str(caught.value)
    assert table_state(kb) == before


def _reads(kb) -> None:
    assert [o.name for o in kb.objects()] == ["can"]
    assert [e.kind for e in kb.history()] == ["observe", "teach"]
    assert kb.demonstrations("pour")[0]["fraction"] == pytest.approx(0.4)
    assert kb.view("can") is not None and kb.verify() == []


# -- read-only --------------------------------------------------------------------------------------
def test_read_only_true_reads_and_refuses_every_write(location, can):
    _, url = location
    with gx.KnowledgeBase.open(url) as kb:
        kb.observe(can, "can")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.4))
    with gx.KnowledgeBase.open(url, read_only=True) as kb:
        assert kb.read_only == "it was opened with read_only=True"
        _reads(kb)
        _refuses_writes(kb, can)


def test_read_only_leaves_the_file_as_it_was_even_for_root(taught, can):
    before = _digest(taught)
    with gx.KnowledgeBase.open(taught, read_only=True) as kb:
        _reads(kb)
        _refuses_writes(kb, can)
        raw = pytest.raises(sa.exc.OperationalError, match="readonly")
        with kb._store.engine.connect() as conn, raw:  # query_only: not even raw SQL writes
            conn.exec_driver_sql("DELETE FROM gx_events")
    assert _digest(taught) == before


def test_a_file_without_write_permission_opens_read_only(taught, can):
    taught.chmod(0o444)  # root may still write it: the missing write bits are what counts
    try:
        with gx.KnowledgeBase.open(taught) as kb:
            assert "is not writable" in kb.read_only
            _reads(kb)
            _refuses_writes(kb, can)
    finally:
        taught.chmod(0o644)


def test_a_file_in_a_folder_without_write_permission_opens_read_only(taught, can):
    taught.parent.chmod(0o555)
    try:
        with gx.KnowledgeBase.open(taught) as kb:
            assert "folder" in kb.read_only and "not writable" in kb.read_only
            _reads(kb)
            _refuses_writes(kb, can)
    finally:
        taught.parent.chmod(0o755)


@pytest.mark.skipif(IS_ROOT, reason="root writes any folder: the immutable open is not reached")
def test_a_folder_this_user_cannot_write_opens_immutable(taught):
    taught.parent.chmod(0o555)
    try:
        with gx.KnowledgeBase.open(taught) as kb:
            _reads(kb)
        assert sorted(p.name for p in taught.parent.iterdir()) == ["kb.sqlite"]
    finally:
        taught.parent.chmod(0o755)


def test_read_only_refuses_what_it_would_have_to_write(tmp_path):
    with pytest.raises(KnowledgeBaseError, match="no knowledge base at"):
        gx.KnowledgeBase.open(tmp_path / "missing.sqlite", read_only=True)
    assert not (tmp_path / "missing.sqlite").exists()
    empty = tmp_path / "empty.sqlite"
    empty.touch()
    with pytest.raises(KnowledgeBaseError, match="read-only"):
        gx.KnowledgeBase.open(empty, read_only=True, create=True)
    assert empty.stat().st_size == 0


# -- explicit creation --------------------------------------------------------------------------------
def _empty_sqlite(path: Path) -> None:
    con = sqlite3.connect(path)
    con.execute("PRAGMA user_version = 7")  # writes the header page: a real, empty database
    con.commit()
    con.close()


@pytest.mark.parametrize("make", ["0 bytes", "empty sqlite"])
def test_an_empty_file_is_a_knowledge_base_only_when_created_explicitly(tmp_path, make):
    path = tmp_path / "kb.sqlite"
    path.touch() if make == "0 bytes" else _empty_sqlite(path)
    before = _digest(path)
    with pytest.raises(KnowledgeBaseError, match="create=True") as caught:
        gx.KnowledgeBase.open(path)
    assert "empty file or an SQLite database without tables" in str(caught.value)
    assert _digest(path) == before and sorted(os.listdir(tmp_path)) == ["kb.sqlite"]
    with gx.KnowledgeBase.open(path, create=True) as kb:
        assert kb.objects() == [] and kb.read_only is None
    with gx.KnowledgeBase.open(path) as kb:  # now it is one
        assert kb.history() == []


def test_create_false_refuses_a_missing_file(tmp_path):
    with pytest.raises(KnowledgeBaseError, match="no knowledge base at"):
        gx.KnowledgeBase.open(tmp_path / "kb.sqlite", create=False)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValidationError, match="True or False"):
        gx.KnowledgeBase.open(tmp_path / "kb.sqlite", create="yes")


def _open_at(path: str, barrier, out) -> None:
    barrier.wait()
    try:
        with gx.KnowledgeBase.open(path) as kb:
            out.put(kb.id)
    except BaseException as exc:  # report to the parent
        out.put(f"{type(exc).__name__}: {exc}")


def test_processes_creating_one_new_file_at_once_all_succeed(tmp_path):
    ctx = multiprocessing.get_context("fork")
    n = 4
    for trial in range(3):
        path = str(tmp_path / f"kb{trial}.sqlite")
        barrier, out = ctx.Barrier(n), ctx.Queue()
        procs = [ctx.Process(target=_open_at, args=(path, barrier, out)) for _ in range(n)]
        for p in procs:
            p.start()
        ids = [out.get(timeout=120) for _ in procs]
        for p in procs:
            p.join(timeout=60)
        assert all(p.exitcode == 0 for p in procs)
        assert len(set(ids)) == 1 and str(ids[0]).count("-") == 4, ids  # one kb_id (a UUID)
        assert not [f for f in os.listdir(tmp_path) if f.endswith(".new")]  # no temporary left


# -- the check at open ----------------------------------------------------------------------------
def _sql(kb_url: str, statement: sa.Executable) -> None:
    engine = sa.create_engine(gx.knowledge.store.url_from(kb_url))
    with engine.begin() as conn:
        conn.execute(statement)
    engine.dispose()


def _damaged(location, can, damage) -> str:
    _, url = location
    with gx.KnowledgeBase.open(url) as kb:
        kb.observe(can, "can")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.4))
        kb.teach(gx.Demonstration(task="shake", object="can", grasp=0.6))
    _sql(url, damage)
    return url


@pytest.mark.parametrize(
    ("damage", "said"),
    [
        (
            schema.demonstrations.delete().where(schema.demonstrations.c.id == 1),
            "1 demonstration rows but 2 teach events",
        ),
        (
            schema.events.delete().where(schema.events.c.id == 3),
            "taken after event 3, which the log lacks",
        ),
        (schema.views.delete(), "0 view rows but 1 observe events"),
    ],
)
def test_the_check_at_open_finds_rows_and_events_that_disagree(location, can, damage, said):
    url = _damaged(location, can, damage)
    with pytest.raises(KnowledgeBaseError, match="is damaged") as caught:
        gx.KnowledgeBase.open(url)
    assert said in str(caught.value) and "check=False" in str(caught.value)
    with gx.KnowledgeBase.open(url, check=False) as kb:  # to look at it
        assert kb.verify() != []


def test_the_check_at_open_is_cheap(tmp_path, can):
    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        kb.observe(can, "can")
        for i in range(200):
            kb.teach(gx.Demonstration(task=f"t{i % 5}", object="can", grasp=0.2 + 0.003 * i))

    with gx.KnowledgeBase.open(path) as kb, kb._store.read() as conn:
        start = time.perf_counter()
        assert integrity.open_problems(conn) == []
        assert time.perf_counter() - start < 0.5  # a few aggregate queries


# -- close and durability ---------------------------------------------------------------------------
def test_close_checkpoints_the_wal_so_a_lost_wal_loses_nothing(tmp_path, can):
    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        kb.observe(can, "can")
    reader = sqlite3.connect(path)  # another handle: SQLite does not checkpoint on its own close
    reader.execute("SELECT count(*) FROM gx_events").fetchall()
    try:
        with gx.KnowledgeBase.open(path) as kb:
            for i in range(5):
                kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.1 + 0.1 * i))
        copy = tmp_path / "copy.sqlite"  # the database file alone, as after a lost WAL
        shutil.copy(path, copy)
    finally:
        reader.close()
    with gx.KnowledgeBase.open(copy) as kb:
        assert len(kb.history(kind="teach")) == 5 and kb.verify() == []


@pytest.mark.parametrize(("mode", "code"), [("normal", 1), ("full", 2)])
def test_synchronous_is_an_option(tmp_path, mode, code):
    kb = gx.KnowledgeBase.open(tmp_path / "kb.sqlite", synchronous=mode)
    with kb, kb._store.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == code
    with pytest.raises(ValidationError, match="synchronous must be one of"):
        gx.KnowledgeBase.open(tmp_path / "other.sqlite", synchronous="extra")
    assert not (tmp_path / "other.sqlite").exists()
