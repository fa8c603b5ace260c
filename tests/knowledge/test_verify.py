"""``verify()`` finds corruption the snapshot check alone missed (issue 18): a view whose stored
bytes changed, a row deleted or left without its event, an event payload that does not parse; it
reports each as a sentence and never raises. On SQLite and PostgreSQL."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

import gxprob as gx
from gxprob.errors import KnowledgeBaseError
from gxprob.knowledge import schema


def _filled(location, can) -> gx.KnowledgeBase:
    kb = gx.KnowledgeBase.open(location, prototypes="empty")
    kb.observe(can, name="can")
    kb.observe(can, name="other can")
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.4))
    kb.teach(gx.Demonstration(task="pour", object="other can", afforded=False))
    assert kb.verify() == []
    return kb


def _execute(kb: gx.KnowledgeBase, statement) -> None:
    with kb._store.write() as conn:
        conn.execute(statement)


def test_a_view_whose_bytes_changed_is_found(location, can):
    _, where = location
    kb = _filled(where, can)
    v = schema.views
    with kb._store.read() as conn:
        view_id, blob = conn.execute(sa.select(v.c.id, v.c.cloud).order_by(v.c.id)).first()
    flipped = bytes(blob[:-1]) + bytes([blob[-1] ^ 0xFF])
    _execute(kb, v.update().where(v.c.id == view_id).values(cloud=flipped))
    assert kb.verify() == [
        f"view {view_id}: its cloud differs from the digest its observe event recorded "
        "(the stored bytes changed)"
    ]
    kb.close()


def test_a_deleted_row_and_a_row_without_its_event_are_found(location, can):
    _, where = location
    kb = _filled(where, can)
    d, e = schema.demonstrations, schema.events
    with kb._store.read() as conn:
        first, second = [i for (i,) in conn.execute(sa.select(d.c.id).order_by(d.c.id)).all()]
        teach = [
            (i, p)
            for i, k, p in conn.execute(sa.select(e.c.id, e.c.kind, e.c.payload)).all()
            if k == "teach"
        ]
    _execute(kb, d.delete().where(d.c.id == second))
    assert kb.verify() == [f"demonstration {second}: its teach event names it, the row is missing"]
    event_of_first = next(i for i, p in teach if p["demo_id"] == first)
    _execute(kb, e.delete().where(e.c.id == event_of_first))
    found = kb.verify()
    assert f"demonstration {first}: no teach event wrote it" in found
    kb.close()


def test_a_payload_that_does_not_parse_is_reported_not_raised(location, can):
    backend, where = location
    kb = _filled(where, can)
    e = schema.events
    with kb._store.read() as conn:
        last = conn.execute(sa.select(sa.func.max(e.c.id))).scalar_one()
    # the unreadable event is named, and the row it wrote is then without an event
    orphan = "demonstration 2: no teach event wrote it"
    _execute(kb, e.update().where(e.c.id == last).values(payload=[1, 2, 3]))
    assert kb.verify() == [f"event {last} (teach): its payload is not a JSON object", orphan]
    if backend == "sqlite":  # PostgreSQL's JSON column refuses text that is not JSON itself
        _execute(kb, sa.text(f"UPDATE gx_events SET payload = '{{not json' WHERE id = {last}"))
        assert kb.verify() == [
            f"event {last} (teach): its payload is not JSON (JSONDecodeError)",
            orphan,
        ]
    kb.close()


def test_a_knowledge_base_of_old_observe_events_checks_presence_only(tmp_path, can):
    """Views observed before the digest was recorded have no ``cloud_sha256``: no false alarm."""
    kb = _filled(str(tmp_path / "kb.sqlite"), can)
    e = schema.events
    with kb._store.read() as conn:
        rows = conn.execute(sa.select(e.c.id, e.c.payload).where(e.c.kind == "observe")).all()
    for event_id, payload in rows:
        old = {k: v for k, v in payload.items() if k != "cloud_sha256"}
        _execute(kb, e.update().where(e.c.id == event_id).values(payload=old))
    assert kb.verify() == []
    kb.close()


DAMAGE = {
    "a gripper that is not JSON": "UPDATE gx_meta SET value = '{{not json' WHERE key = 'gripper'",
    "a list as an event payload": "UPDATE gx_events SET payload = '[1, 2]' WHERE id = {last}",
    "an event 100k deep": "UPDATE gx_events SET payload = '{deep}' WHERE id = {last}",
    "an event naming an unknown object": (
        "UPDATE gx_events SET payload = json_set(payload, '$.object_id', 9999) WHERE id = {last}"
    ),
}


@pytest.mark.parametrize("what", sorted(DAMAGE))
def test_a_damaged_file_is_a_typed_error_at_open(tmp_path, can, what):
    """Issue 18's open-time cases: each was a JSONDecodeError, TypeError, RecursionError or
    KeyError; now a KnowledgeBaseError that names the file and what to do."""
    import sqlite3

    path = tmp_path / "kb.sqlite"
    _filled(str(path), can).close()
    con = sqlite3.connect(path)
    last = con.execute("SELECT max(id) FROM gx_events").fetchone()[0]
    deep = "[" * 100_000 + "]" * 100_000
    con.execute(DAMAGE[what].format(last=last, deep=deep))
    con.commit()
    con.close()
    for replay in (False, True):
        with pytest.raises(KnowledgeBaseError, match=r"is damaged.*restore it from a backup"):
            gx.KnowledgeBase.open(path, replay=replay)


def test_a_snapshot_100k_deep_is_reported_by_verify(tmp_path, can):
    import sqlite3

    path = tmp_path / "kb.sqlite"
    _filled(str(path), can).close()
    con = sqlite3.connect(path)
    key = con.execute("SELECT min(key) FROM gx_snapshots").fetchone()[0]
    con.execute(
        "UPDATE gx_snapshots SET state = ? WHERE key = ?", ("[" * 100_000 + "]" * 100_000, key)
    )
    con.commit()
    con.close()
    with pytest.raises(KnowledgeBaseError, match="is damaged"):
        gx.KnowledgeBase.open(path)  # from the snapshots: one does not read
    with gx.KnowledgeBase.open(path, replay=True) as kb:  # from the log alone: it opens
        assert kb.verify() == [f"snapshot {key}: its state is not JSON (RecursionError)"]
