"""Schema versions: the first released schema's fixture file, upgrades with a backup, refusals.

``fixtures/kb_v1.gxkb`` was written by ``fixtures/make_v1.py`` with schema 1; ``kb_v1.json`` holds
the answers it gave then. The fixture is always copied to tmp_path first (opening converts it to
WAL). Upgrades are exercised with a test-only schema 2 (a new index and a new table) patched in.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import threading
from pathlib import Path

import pytest
import sqlalchemy as sa

import gxprob as gx
from gxprob.errors import KnowledgeBaseError
from gxprob.knowledge import migrations, schema
from tests.knowledge.fixtures.make_v1 import answers

FIXTURES = Path(__file__).parent / "fixtures"
EXPECTED = json.loads((FIXTURES / "kb_v1.json").read_text())
#: Replaying the log with this gxprob must reproduce the fixture's answers to within 1e-9
#: (relative and absolute): the same arithmetic, stored floats read back exactly.
TOL = 1e-9


@pytest.fixture
def v1(tmp_path) -> Path:
    path = tmp_path / "kb.sqlite"
    shutil.copy(FIXTURES / "kb_v1.gxkb", path)
    return path


def assert_close(got, want, path="answers"):
    if isinstance(want, dict):
        assert isinstance(got, dict) and got.keys() == want.keys(), path
        for k in want:
            assert_close(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), path
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            assert_close(g, w, f"{path}[{i}]")
    elif isinstance(want, float) and not isinstance(want, bool):
        assert got == pytest.approx(want, rel=TOL, abs=TOL), path
    else:
        assert got == want, path


def stored_version(path: Path) -> str:
    con = sqlite3.connect(path)
    try:
        return con.execute("SELECT value FROM gx_meta WHERE key = 'schema_version'").fetchone()[0]
    finally:
        con.close()


def index_names(path: Path) -> set[str]:
    con = sqlite3.connect(path)
    try:
        return {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'index'")}
    finally:
        con.close()


def _add_kind_index(conn: sa.Connection) -> None:
    conn.exec_driver_sql("CREATE INDEX ix_test_events_kind ON gx_events (kind)")
    conn.exec_driver_sql("CREATE TABLE gx_test_notes (id INTEGER PRIMARY KEY, note TEXT)")


@pytest.fixture
def schema2(monkeypatch):
    """Pretend this gxprob writes schema 2, reached from 1 by a new index and table."""
    step = migrations.Migration(1, "index events by kind; notes table", _add_kind_index)
    monkeypatch.setattr(schema, "SCHEMA_VERSION", 2)
    monkeypatch.setattr(migrations, "MIGRATIONS", (step,))
    return step


def test_the_v1_fixture_opens_and_answers_as_when_it_was_made(v1):
    assert EXPECTED["schema_version"] == 1 == schema.SCHEMA_VERSION
    with gx.KnowledgeBase.open(v1) as kb:
        assert_close(
            answers(kb),
            {k: v for k, v in EXPECTED.items() if k not in {"schema_version", "fingerprint"}},
        )
        assert kb.verify() == []
    assert list(v1.parent.glob("*.bak*")) == []  # the current schema needs no upgrade


def test_the_current_schema_is_a_released_one():
    """Changing a table without bumping SCHEMA_VERSION and adding a migration fails here."""
    assert migrations.fingerprint() == migrations.FINGERPRINTS[schema.SCHEMA_VERSION]
    assert EXPECTED["fingerprint"] == migrations.FINGERPRINTS[1]
    assert [m.from_version for m in migrations.MIGRATIONS] == list(range(1, schema.SCHEMA_VERSION))


def test_the_fixture_has_exactly_the_tables_and_columns_of_schema_1(v1):
    engine = sa.create_engine(f"sqlite:///{v1}")
    inspector = sa.inspect(engine)
    assert set(inspector.get_table_names()) == schema.TABLE_NAMES
    for table in schema.metadata.sorted_tables:
        assert [c["name"] for c in inspector.get_columns(table.name)] == [
            c.name for c in table.columns
        ]
    engine.dispose()


def test_an_older_file_is_upgraded_after_a_backup_copy(v1, schema2):
    before = v1.read_bytes()
    with gx.KnowledgeBase.open(v1) as kb:
        assert_close(answers(kb)["affords"], EXPECTED["affords"])
        assert kb.verify() == []
    backup = v1.with_name("kb.schema1.bak.sqlite")
    assert backup.read_bytes()[:16] == b"SQLite format 3\x00"
    assert stored_version(backup) == "1" and stored_version(v1) == "2"
    assert "ix_test_events_kind" in index_names(v1)
    assert "ix_test_events_kind" not in index_names(backup)
    con = sqlite3.connect(backup)
    assert con.execute("SELECT count(*) FROM gx_demonstrations").fetchone()[0] == len(
        EXPECTED["demonstrations"]
    )
    con.close()
    con = sqlite3.connect(v1)
    (history,) = con.execute("SELECT value FROM gx_meta WHERE key = 'migrations'").fetchone()
    con.close()
    (entry,) = json.loads(history)
    assert (entry["from"], entry["to"], entry["backup"]) == (1, 2, str(backup))
    assert before != v1.read_bytes()
    with gx.KnowledgeBase.open(v1) as kb:  # opening again upgrades nothing and copies nothing
        assert kb.verify() == []
    assert sorted(p.name for p in v1.parent.glob("*.bak*")) == [backup.name]


def test_an_upgrade_on_either_backend_keeps_the_answers(
    location, schema2, monkeypatch, can, carton
):
    _, url = location
    with monkeypatch.context() as m:  # written by "the previous gxprob", schema 1
        m.setattr(schema, "SCHEMA_VERSION", 1)
        m.setattr(migrations, "MIGRATIONS", ())
        with gx.KnowledgeBase.open(url) as kb:
            kb.observe(can, "can")
            kb.observe(carton, "carton")
            kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
            kb.teach(gx.Demonstration(task="pour", object="carton", afforded=False))
            before = (kb.affords("carton", "pour"), kb.task_constraint("pour").components)
    with gx.KnowledgeBase.open(url) as kb:
        assert (kb.affords("carton", "pour"), kb.task_constraint("pour").components) == before
        assert kb.verify() == []
        with kb._store.read() as conn:
            version = conn.execute(
                sa.select(schema.meta.c.value).where(schema.meta.c.key == "schema_version")
            ).scalar()
            assert version == "2"
            assert "gx_test_notes" in sa.inspect(conn).get_table_names()


def test_a_failing_upgrade_leaves_the_file_unchanged(v1, schema2, monkeypatch):
    def half_then_fail(conn):
        _add_kind_index(conn)
        raise RuntimeError("step failed half-way (injected)")

    monkeypatch.setattr(
        migrations, "MIGRATIONS", (migrations.Migration(1, "broken", half_then_fail),)
    )
    with pytest.raises(KnowledgeBaseError, match=r"failed.*injected.*left unchanged.*copy"):
        gx.KnowledgeBase.open(v1)
    assert stored_version(v1) == "1"
    assert "ix_test_events_kind" not in index_names(v1)  # the DDL was rolled back too
    monkeypatch.undo()
    with gx.KnowledgeBase.open(v1) as kb:  # the file still opens with the gxprob that wrote it
        assert_close(answers(kb)["constraints"], EXPECTED["constraints"])


def test_a_schema_without_an_upgrade_path_is_refused_and_untouched(v1):
    con = sqlite3.connect(v1)
    con.execute("UPDATE gx_meta SET value = '0' WHERE key = 'schema_version'")
    con.commit()
    con.close()
    before = v1.read_bytes()
    with pytest.raises(KnowledgeBaseError, match=r"schema 0.*no upgrade from schema 0"):
        gx.KnowledgeBase.open(v1)
    assert v1.read_bytes() == before
    assert list(v1.parent.glob("*.bak*")) == []


def test_a_file_with_a_missing_column_is_called_damaged(v1):
    con = sqlite3.connect(v1)
    con.execute("ALTER TABLE gx_trials DROP COLUMN result")
    con.commit()
    con.close()
    with pytest.raises(KnowledgeBaseError, match=r"gx_trials.*damaged"):
        gx.KnowledgeBase.open(v1)


def test_a_non_numeric_version_is_called_damaged(v1):
    con = sqlite3.connect(v1)
    con.execute("UPDATE gx_meta SET value = 'one' WHERE key = 'schema_version'")
    con.commit()
    con.close()
    with pytest.raises(KnowledgeBaseError, match="not a number"):
        gx.KnowledgeBase.open(v1)


def test_handles_opening_an_old_file_at_once_upgrade_it_once(v1, schema2):
    errors, opened = [], []

    def open_it():
        try:
            with gx.KnowledgeBase.open(v1) as kb:
                opened.append(len(kb.objects()))
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=open_it) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert errors == [] and opened == [len(EXPECTED["objects"])] * 4
    assert stored_version(v1) == "2"
    assert [p.name for p in v1.parent.glob("*.bak*")] == ["kb.schema1.bak.sqlite"]
