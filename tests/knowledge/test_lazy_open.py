"""Opening from the snapshots reads a task's demonstrations only when it is first used (issue 18,
"open from snapshots under 1 s in a fresh process"): the state is the same as an eager load and
as a replay, what is read later is the version that was opened even after other writers appended
to the log, and the catch-up with their events then applies as usual."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

import gxprob as gx
from gxprob.errors import KnowledgeBaseError
from gxprob.knowledge import loading, schema
from gxprob.knowledge.state import KnowledgeState
from tests.knowledge.test_fast_open import answers, describe, every_event_kind, replayed


def _loaded(kb: gx.KnowledgeBase) -> dict[str, bool]:
    return {name: t.loaded for name, t in kb._state.tasks.items()}


def _at(kb: gx.KnowledgeBase, head: int) -> KnowledgeState:
    """A fresh state replayed from the log up to event ``head``."""
    state = KnowledgeState(kb._attributes)
    e = schema.events
    with kb._store.read() as conn:
        rows = conn.execute(
            sa.select(e.c.id, e.c.kind, e.c.payload).where(e.c.id <= head).order_by(e.c.id)
        ).all()
    state.replay((int(i), k, p) for i, k, p in rows)
    return state


@pytest.mark.parametrize("lazy", [True, False], ids=["lazy", "eager"])
def test_a_task_is_read_when_first_used_and_the_state_is_a_replay(
    location, views, monkeypatch, lazy
):
    _, url = location
    with gx.KnowledgeBase.open(url) as kb:
        every_event_kind(kb, views)
        want = answers(kb)
    monkeypatch.setattr(gx.KnowledgeBase, "_lazy_tasks", lazy)
    with gx.KnowledgeBase.open(url) as kb:
        assert _loaded(kb) == dict.fromkeys(("pour", "shake", "store"), not lazy)
        assert kb.tasks() == ["pour", "shake", "store"] and len(kb.objects()) == 3
        assert kb._state.snapshot(["task/pour"])["task/pour"]["n_current"] == 2  # from the count
        assert kb.affords("carton", "pour").to_dict() == want["carton/pour"]
        assert _loaded(kb) == {"pour": True, "shake": not lazy, "store": not lazy}
        assert kb._state.label(3, "shake") is not None
        assert kb._state.tasks["store"].loaded is not lazy
        # an object's labels (every task's) load the tasks that label it: the tin's are all three
        assert sorted(kb._state.objects[3].labels) == ["shake", "store"]
        assert all(_loaded(kb).values()) and kb._state._loader is None
        assert answers(kb) == want
        assert describe(kb._state) == describe(replayed(kb))


@pytest.mark.parametrize("first", ["state", "catch-up"])
def test_a_task_read_after_another_writer_appended_is_the_opened_version(location, views, first):
    """A writer (another handle: its own connections, as another process) teaches, supersedes
    and moves a labelled belief after the open. ``state``: the opened handle's task, read without
    a catch-up, is the task as of its open; ``catch-up``: its next call first catches up with the
    log, which reads each task an event changes before applying that event. Either way the state
    then equals a replay of the whole log."""
    _, url = location
    with gx.KnowledgeBase.open(url) as kb:
        every_event_kind(kb, views)
    reader = gx.KnowledgeBase.open(url)
    with reader:
        head = reader._state.head
        assert not any(_loaded(reader).values())
        with gx.KnowledgeBase.open(url) as writer:
            writer.teach(gx.Demonstration(task="pour", object="carton", grasp=0.45))  # supersedes
            writer.teach(gx.Demonstration(task="pour", object="tin", afforded=False))  # new label
            writer.observe(views("cylinder", (0.066, 0.12), 10.0, seed=5), "can")  # labelled
            writer.teach(gx.Demonstration(task="stack", object="tin", grasp=0.2))  # new task
            writer.teach(gx.Demonstration(task="store", object="can", grasp=0.6))
            want = answers(writer)
        if first == "state":  # every task and label, read now, without a catch-up
            assert reader._state.head == head
            assert describe(reader._state) == describe(_at(reader, head))
        assert answers(reader) == want
        assert reader._state.head > head and reader._state._loader is None
        assert describe(reader._state) == describe(replayed(reader))
        assert reader.verify() == []


def test_a_teach_after_the_open_reads_only_its_task(location, views):
    """A write reads the task it changes (in a read transaction of its own, beside the write's)."""
    _, url = location
    with gx.KnowledgeBase.open(url) as kb:
        every_event_kind(kb, views)
    with gx.KnowledgeBase.open(url) as kb:
        kb.teach(gx.Demonstration(task="shake", object="can", grasp=0.3))  # relabels the can
        assert _loaded(kb) == {"pour": False, "shake": True, "store": False}
        kb.observe(views("box", (0.06, 0.15, 0.2), 25.0, seed=6), "carton")  # labelled for pour
        assert _loaded(kb) == {"pour": True, "shake": True, "store": False}
        assert describe(kb._state) == describe(replayed(kb)) and kb.verify() == []


def test_a_changed_row_the_counts_at_open_miss_is_refused_when_its_task_is_read(tmp_path, views):
    """The open checks each task's count of current rows and the grasp components' range; a row
    changed behind gxprob's back in a way that keeps the counts (here the carton's pour label
    moved to the can, which then has two) is found when the task is first read: a typed error
    that names the remedy, nothing written, and the other tasks still answer."""
    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        every_event_kind(kb, views)
        shake, pour = kb.affords("tin", "shake").to_dict(), kb.affords("can", "pour").to_dict()
        n_events = len(kb.history())
    engine = sa.create_engine(f"sqlite:///{path}")
    with engine.begin() as conn:
        conn.exec_driver_sql(
            "UPDATE gx_demonstrations SET object_id = 1 WHERE object_id = 2 AND task_id = 1 "
            "AND superseded_by IS NULL"
        )
    engine.dispose()
    with gx.KnowledgeBase.open(path) as kb:
        with pytest.raises(KnowledgeBaseError, match=r"damaged.*replay=True"):
            kb.affords("can", "pour")
        assert not kb._state.tasks["pour"].loaded
        assert kb.affords("tin", "shake").to_dict() == shake and len(kb.history()) == n_events
    with gx.KnowledgeBase.open(path, replay=True) as kb:  # the log is the source of truth
        assert kb.affords("can", "pour").to_dict() == pour


def test_a_failed_write_in_memory_reloads_the_snapshots_at_once(views, monkeypatch):
    """``:memory:`` has one connection, in use while the models load: its tasks are read at
    once (eagerly) when a failed write makes the knowledge base reload its snapshots."""
    kb = gx.KnowledgeBase.open(":memory:")
    with kb:
        every_event_kind(kb, views)

        def fail(*args, **kwargs):
            raise RuntimeError("write_head failed")

        monkeypatch.setattr(loading, "write_head", fail)
        with pytest.raises(RuntimeError):
            kb.teach(gx.Demonstration(task="pour", object="tin", grasp=0.5))
        monkeypatch.undo()
        assert kb._load_pending
        assert kb.tasks() == ["pour", "shake", "store"] and all(_loaded(kb).values())
        assert describe(kb._state) == describe(replayed(kb))


def test_the_garbage_collector_is_back_on_after_an_open_and_a_lazy_load(tmp_path, views):
    """The loads pause the cyclic GC (:func:`gxprob.knowledge.loading.gc_paused`) and restore it,
    also when a load fails; a GC the caller turned off stays off."""
    import gc

    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        every_event_kind(kb, views)
    assert gc.isenabled()
    with gx.KnowledgeBase.open(path) as kb:
        assert gc.isenabled() and not kb._state.tasks["pour"].loaded
        kb.affords("can", "pour")
        assert gc.isenabled() and kb._state.tasks["pour"].loaded
    with pytest.raises(RuntimeError), loading.gc_paused():
        assert not gc.isenabled()
        raise RuntimeError
    assert gc.isenabled()
    gc.disable()
    try:
        with gx.KnowledgeBase.open(path) as kb:
            kb.affords("can", "pour")
        assert not gc.isenabled()
    finally:
        gc.enable()
