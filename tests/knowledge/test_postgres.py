"""The store on both backends: SQLite files and a real PostgreSQL server give the same answers.

Each test takes ``location`` and runs once per backend; the PostgreSQL variant skips when
GXPROB_TEST_POSTGRES_URL is unset (.ci/run sets it). Each PostgreSQL test gets its own schema.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import pytest
import sqlalchemy as sa

import gxprob as gx
from gxprob.errors import GxprobError, KnowledgeBaseError, ValidationError
from gxprob.knowledge import schema
from gxprob.knowledge.store import url_from
from tests.knowledge._support import (
    BACKENDS,
    PG_SKIP_REASON,
    by_name,
    new_location,
    postgres_url,
    table_state,
)


@dataclass
class FakeTrial:
    """The record_trial() protocol: to_dict(), success, task, object_name."""

    success: bool
    task: str
    object_name: str

    def to_dict(self):
        return {"success": self.success, "task": self.task, "note": "ünïcode ✓", "forces": [1.5]}


def scenario(kb: gx.KnowledgeBase, can, carton) -> None:
    kb.observe(can, "can")
    kb.observe(carton, "carton")
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
    kb.teach(gx.Demonstration(task="pour", object="carton", afforded=False))
    kb.teach(gx.Demonstration(task="shake", object="carton", grasp=0.3))
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.7))  # supersedes
    kb.record_trial(FakeTrial(True, "pour", "can"))


def answers(kb: gx.KnowledgeBase) -> dict[str, object]:
    return {
        "objects": [(o.name, o.n_views, o.frame.to_dict()) for o in kb.objects()],
        "tasks": kb.tasks(),
        "affords": {
            (o.name, t): (kb.affords(o.name, t).probability, kb.affords(o.name, t).decision)
            for o in kb.objects()
            for t in kb.tasks()
        },
        "constraints": {t: kb.task_constraint(t).components for t in kb.tasks()},
        "fractions": {t: kb.infer_fraction("can", t) for t in ("pour",)},
        "demos": [
            {k: v for k, v in d.items() if k != "id" and k != "superseded_by"}
            for d in kb.demonstrations(current=False)
        ],
        "history": [(e.kind, sorted(e.payload)) for e in kb.history()],
        "trials": [{k: v for k, v in t.items() if k != "id"} for t in kb.trials()],
        "snapshots": by_name(kb, kb.rebuild()),
    }


def test_a_knowledge_base_reopens_with_the_same_answers(location, can, carton):
    _, url = location
    with gx.KnowledgeBase.open(url) as kb:
        scenario(kb, can, carton)
        before = answers(kb)
        view = kb.view("can")
    with gx.KnowledgeBase.open(url) as kb:
        assert answers(kb) == before
        again = kb.view("can")
        assert (again.points == view.points).all() and (again.normals == view.normals).all()
        assert kb.verify() == []


def test_sqlite_and_postgresql_give_identical_answers(tmp_path, request, can, carton):
    if postgres_url() is None:
        pytest.skip(PG_SKIP_REASON)
    results = []
    for backend in BACKENDS:
        with gx.KnowledgeBase.open(new_location(backend, tmp_path, request)) as kb:
            scenario(kb, can, carton)
            kb.load_pack("paper2014", scenario="fig6")
            results.append(answers(kb))
    assert results[0] == results[1]  # bit-identical: same code, JSON text holds floats exactly


def test_a_foreign_database_is_refused_and_left_alone(location):
    _, url = location
    engine = sa.create_engine(url_from(url))
    with engine.begin() as conn:
        conn.execute(sa.text("CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT)"))
        conn.execute(sa.text("INSERT INTO customers VALUES (1, 'ada')"))
    with pytest.raises(KnowledgeBaseError, match="another application"):
        gx.KnowledgeBase.open(url)
    with engine.connect() as conn:
        assert set(sa.inspect(conn).get_table_names()) == {"customers"}
        assert conn.execute(sa.text("SELECT name FROM customers")).scalar() == "ada"
    engine.dispose()


def test_a_newer_schema_is_refused(location):
    _, url = location
    with gx.KnowledgeBase.open(url) as kb, kb._store.write() as conn:
        conn.execute(
            schema.meta.update().where(schema.meta.c.key == "schema_version").values(value="99")
        )
    with pytest.raises(KnowledgeBaseError, match="upgrade gxprob"):
        gx.KnowledgeBase.open(url)


def test_a_failed_write_rolls_back_on_both_backends(location, can, monkeypatch):
    _, url = location
    with gx.KnowledgeBase.open(url) as kb:
        kb.observe(can, "can")
        before = table_state(kb)

        def broken(conn, event_id, states):
            raise RuntimeError("disk full (injected)")

        monkeypatch.setattr(kb._store, "put_snapshots", broken)
        with pytest.raises(RuntimeError, match="injected"):
            kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
        monkeypatch.undo()
        assert table_state(kb) == before
        with pytest.raises(GxprobError):
            kb.teach(gx.Demonstration(task="pour", object="ghost", grasp=0.8))
        assert table_state(kb) == before
        assert kb.verify() == []


def test_two_handles_see_each_others_writes(location, can, carton):
    _, url = location
    with gx.KnowledgeBase.open(url) as a, gx.KnowledgeBase.open(url) as b:
        a.observe(can, "can")
        assert [o.name for o in b.objects()] == ["can"]
        b.observe(carton, "carton")
        b.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
        assert a.task_constraint("pour").components == b.task_constraint("pour").components
        assert a.verify() == [] and b.verify() == []


def test_writers_queue_on_the_lock_and_readers_do_not_wait(location, can):
    _, url = location
    hold_s = 1.5
    with gx.KnowledgeBase.open(url) as kb, gx.KnowledgeBase.open(url) as other:
        kb.observe(can, "can")
        entered, done = threading.Event(), {}

        def hold_the_lock():
            with kb._store.write() as conn:
                conn.execute(schema.tasks.insert().values(name="held"))
                entered.set()
                time.sleep(hold_s)

        holder = threading.Thread(target=hold_the_lock)
        holder.start()
        entered.wait(10)
        t0 = time.perf_counter()
        assert [o.name for o in other.objects()] == ["can"]  # a reader is not blocked
        done["read"] = time.perf_counter() - t0
        other.teach(gx.Demonstration(task="pour", object="can", grasp=0.5))  # waits for the holder
        done["write"] = time.perf_counter() - t0
        holder.join()
        assert done["read"] < hold_s / 2
        assert done["write"] > hold_s * 0.8
        assert [r["task"] for r in other.demonstrations()] == ["pour"]
        assert other.verify() == []


def test_a_writer_that_cannot_get_the_lock_gets_a_typed_error(location, can, monkeypatch):
    from gxprob.knowledge import store as store_module

    _, url = location
    monkeypatch.setattr(
        store_module,
        "_SQLITE_PRAGMAS",
        ("PRAGMA busy_timeout = 200", *store_module._SQLITE_PRAGMAS[1:]),
    )
    monkeypatch.setattr(store_module, "_PG_LOCK_TIMEOUT", "SET LOCAL lock_timeout = '200ms'")
    with gx.KnowledgeBase.open(url) as kb, gx.KnowledgeBase.open(url) as other:
        kb.observe(can, "can")
        before = table_state(other)
        with kb._store.write():  # holds the writers' lock until the block ends
            t0 = time.perf_counter()
            with pytest.raises(KnowledgeBaseError, match="write lock"):
                other.teach(gx.Demonstration(task="pour", object="can", grasp=0.5))
            waited = time.perf_counter() - t0
        assert 0.15 < waited < 5.0
        assert table_state(other) == before
        other.teach(gx.Demonstration(task="pour", object="can", grasp=0.5))  # free again
        assert other.verify() == []


def test_a_read_transaction_sees_one_state_while_another_handle_commits(location, can):
    _, url = location
    with gx.KnowledgeBase.open(url) as kb, gx.KnowledgeBase.open(url) as writer:
        kb.observe(can, "can")
        count = sa.select(sa.func.count()).select_from(schema.demonstrations)
        with kb._store.read() as conn:
            first = conn.execute(count).scalar()
            writer.teach(gx.Demonstration(task="pour", object="can", grasp=0.5))
            assert conn.execute(count).scalar() == first  # still the snapshot of its first read
        with kb._store.read() as conn:
            assert conn.execute(count).scalar() == first + 1


def test_values_a_backend_cannot_hold_raise_validation_errors_and_change_nothing(location, can):
    _, url = location
    with gx.KnowledgeBase.open(url) as kb:
        kb.observe(can, "can")
        before = table_state(kb)
        with pytest.raises(ValidationError, match="not valid Unicode"):
            kb.demonstrations("\ud800")
        # a source key with a lone surrogate or a NUL is refused before it reaches either backend
        for bad in ("\udfff", "a\x00b"):
            with pytest.raises(ValidationError, match="printable"):
                gx.Demonstration(task="pour", object="can", grasp=0.5, source=bad)
        assert table_state(kb) == before
        assert kb.verify() == []


def test_passwords_never_appear_in_urls_reprs_or_messages(tmp_path, request):
    url = "postgresql://robot:s3cret-pw@127.0.0.1:1/nowhere"  # port 1: connection refused at once
    with pytest.raises(KnowledgeBaseError, match="cannot reach") as info:
        gx.KnowledgeBase.open(url)
    assert "s3cret-pw" not in str(info.value) and "***" in str(info.value)
    assert url_from("postgres://u@h/db") == "postgresql+psycopg://u@h/db"
    base = postgres_url()
    if base is not None:
        with gx.KnowledgeBase.open(new_location("postgres", tmp_path, request)) as kb:
            password = sa.engine.make_url(base).password
            secret = f":{password}@"
            assert password and secret not in kb.url and secret not in repr(kb)
            assert ":***@" in kb.url
