"""The store: creating, reopening and refusing files (real SQLite files in tmp_path)."""

from __future__ import annotations

import sqlite3

import pytest

import gxprob as gx
from gxprob.errors import KnowledgeBaseError, ValidationError
from gxprob.knowledge import schema


def test_open_creates_a_missing_file_with_wal_and_foreign_keys(tmp_path):
    path = tmp_path / "new.sqlite"
    assert not path.exists()
    with gx.KnowledgeBase.open(path) as kb:
        assert kb.objects() == []
        with kb._store.read() as conn:
            assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    assert path.exists()
    tables = {
        r[0]
        for r in sqlite3.connect(path).execute("select name from sqlite_master where type='table'")
    }
    assert tables >= schema.TABLE_NAMES


def test_memory_knowledge_bases_are_independent():
    a, b = gx.KnowledgeBase.open(":memory:"), gx.KnowledgeBase.open(":memory:")
    with a._store.write() as conn:
        conn.execute(schema.tasks.insert().values(name="only-in-a"))
    with b._store.read() as conn:
        assert conn.execute(schema.tasks.select()).all() == []
    a.close()
    b.close()


def test_garbage_file_is_refused_and_left_untouched(tmp_path):
    path = tmp_path / "garbage.sqlite"
    payload = b"this is not a database" * 100
    path.write_bytes(payload)
    with pytest.raises(KnowledgeBaseError, match="not a gxprob knowledge base"):
        gx.KnowledgeBase.open(path)
    assert path.read_bytes() == payload


def test_truncated_knowledge_base_is_refused(tmp_path):
    path = tmp_path / "kb.sqlite"
    gx.KnowledgeBase.open(path).close()
    data = path.read_bytes()
    path.write_bytes(data[:1000])
    with pytest.raises(KnowledgeBaseError):
        gx.KnowledgeBase.open(path)


def test_foreign_sqlite_database_is_refused_without_writing(tmp_path):
    path = tmp_path / "foreign.db"
    con = sqlite3.connect(path)
    con.execute("create table customers (id integer primary key, name text)")
    con.commit()
    con.close()
    before = path.read_bytes()
    with pytest.raises(KnowledgeBaseError, match="another application"):
        gx.KnowledgeBase.open(path)
    tables = {r[0] for r in sqlite3.connect(path).execute("select name from sqlite_master")}
    assert tables == {"customers"}
    assert path.read_bytes() == before


def test_newer_schema_is_refused_with_upgrade_advice(tmp_path):
    path = tmp_path / "kb.sqlite"
    gx.KnowledgeBase.open(path).close()
    con = sqlite3.connect(path)
    con.execute("update gx_meta set value = '99' where key = 'schema_version'")
    con.commit()
    con.close()
    with pytest.raises(KnowledgeBaseError, match="upgrade gxprob"):
        gx.KnowledgeBase.open(path)


def test_a_folder_or_a_missing_parent_is_refused(tmp_path):
    with pytest.raises(KnowledgeBaseError, match="folder"):
        gx.KnowledgeBase.open(tmp_path)
    with pytest.raises(KnowledgeBaseError, match="does not exist"):
        gx.KnowledgeBase.open(tmp_path / "missing" / "kb.sqlite")


@pytest.mark.parametrize("bad", [None, 42, ""])
def test_open_rejects_non_paths(bad):
    with pytest.raises(ValidationError):
        gx.KnowledgeBase.open(bad)


def test_a_different_gripper_is_refused_on_reopen(tmp_path):
    path = tmp_path / "kb.sqlite"
    gx.KnowledgeBase.open(path).close()
    other = gx.GripperSpec(palm_height=0.09)
    with pytest.raises(KnowledgeBaseError, match="gripper"):
        gx.KnowledgeBase.open(path, gripper=other)
    with gx.KnowledgeBase.open(path) as kb:
        assert kb.gripper == gx.DEFAULT_GRIPPER


def test_closed_knowledge_base_raises():
    kb = gx.KnowledgeBase.open()
    kb.close()
    with pytest.raises(KnowledgeBaseError, match="closed"):
        kb.objects()
