"""Opening from the snapshots: the same state as a replay of the whole log, a fallback to the replay
whenever the snapshots do not describe the end of the log, and both after a writer is SIGKILLed."""

from __future__ import annotations

import logging
import os
import re
import shutil
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa

import gxprob as gx
from gxprob.errors import KnowledgeBaseError
from gxprob.knowledge import loading, schema
from gxprob.knowledge.state import KnowledgeState
from tests.knowledge._support import (
    FakeTrial,
    crash_worker,
    killed_on_exit,
    process_context,
    report,
    wait_for,
)

LOGGER = "gxprob.knowledge.base"
LOADED = "loaded from the snapshots"
FIXTURES = Path(__file__).parent / "fixtures"


def _tag(cluster: int, direction: str | None, step: int) -> dict[str, Any]:
    tag = {"model": "test-model", "n_clusters": 3, "cluster": cluster}
    return {"decomposition": {**tag, "direction": direction, "step": step}}


def every_event_kind(kb: gx.KnowledgeBase, views) -> None:
    """observe (with and without a counterpart), teach (grasp, negative, supersede, relabel),
    trial (plain, unmoved and moved decomposition trials) and simulated."""
    can = views("cylinder", (0.033, 0.12), 10.0)
    carton = views("box", (0.06, 0.15, 0.2), 25.0)
    tin = views("cylinder", (0.04, 0.1), 15.0)
    kb.observe(can, "can", simulated={"kind": "cylinder", "size": [0.033, 0.12], "name": "can"})
    kb.observe(carton, "carton")
    kb.observe(tin, "tin")
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
    kb.teach(gx.Demonstration(task="pour", object="carton", afforded=False))
    kb.teach(gx.Demonstration(task="shake", object="tin", grasp=0.4))
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.6))  # supersedes a grasp
    kb.teach(gx.Demonstration(task="pour", object="carton", grasp=0.3))  # a negative relabelled
    kb.teach(gx.Demonstration(task="shake", object="can"))  # a label without a grasp
    kb.observe(views("cylinder", (0.033, 0.12), 10.0, seed=3), "can")  # moves a labelled belief
    kb.set_simulated("carton", {"kind": "box", "size": [0.06, 0.15, 0.2], "name": "carton"})
    kb.record_trial(FakeTrial(True, "pour", "can"))
    kb.record_trial(FakeTrial(False, None, "carton", _tag(1, None, 0)))  # unmoved: no cell
    kb.record_trial(FakeTrial(True, None, "carton", _tag(1, "+x", 1)))
    kb.record_trial(FakeTrial(False, None, "carton", _tag(2, "-z", 2)))
    kb.teach(gx.Demonstration(task="store", object="tin", grasp=0.5))


def describe(state: KnowledgeState) -> dict[str, Any]:
    """Everything the state holds, in a canonical order (the rule's storage order is immaterial)."""
    tasks = {}
    for name, t in state.tasks.items():
        model = t.affordance.to_dict()
        model["rule"]["examples"] = sorted(model["rule"]["examples"], key=lambda e: e["key"])
        model["rule"]["shown_negative"] = sorted(model["rule"]["shown_negative"])
        constraint = t.constraint.to_dict()
        constraint["components"] = sorted(constraint["components"])
        tasks[name] = {
            "demos": dict(t.demos),
            "summary": t.summary(),
            "affordance": model,
            "irrelevant": t.affordance.irrelevant,
            "constraint": constraint,
        }
    return {
        "head": state.head,
        "names": dict(state.names),
        "objects": {
            oid: {
                "name": o.name,
                "n_views": o.n_views,
                "frame": o.frame.to_dict(),
                "labels": dict(o.labels),
                "simulated": o.simulated,
                "belief": o.belief.to_dict(),
            }
            for oid, o in state.objects.items()
        },
        "tasks": tasks,
        "task_order": list(state.tasks),
        "robustness": {k: r.to_dict() for k, r in state.robustness.items()},
    }


def replayed(kb: gx.KnowledgeBase) -> KnowledgeState:
    """A fresh state replayed from the whole log (what rebuild() does)."""
    state = KnowledgeState(kb._attributes)
    with kb._store.read() as conn:
        rows = conn.execute(
            sa.select(schema.events.c.id, schema.events.c.kind, schema.events.c.payload).order_by(
                schema.events.c.id
            )
        ).all()
    state.replay((int(i), k, p) for i, k, p in rows)
    return state


def open_logged(url: str, caplog, check: bool = True) -> tuple[gx.KnowledgeBase, str]:
    """Open ``url``; return the knowledge base and how it was loaded (its log line)."""
    caplog.clear()
    with caplog.at_level(logging.INFO, logger=LOGGER):
        kb = gx.KnowledgeBase.open(url, check=check)
    lines = [r.getMessage() for r in caplog.records if r.name == LOGGER]
    return kb, " | ".join(lines)


def answers(kb: gx.KnowledgeBase) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for task in kb.tasks():
        for o in kb.objects():
            out[f"{o.name}/{task}"] = kb.affords(o, task).to_dict()
        out[task] = kb.task_constraint(task).to_dict()
    out["objects"] = [(o.name, o.n_views, o.frame.to_dict()) for o in kb.objects()]
    out["simulated"] = {o.name: kb.simulated(o) for o in kb.objects()}
    return out


def test_open_from_the_snapshots_is_the_state_of_a_full_replay(location, views, caplog):
    _, url = location
    with gx.KnowledgeBase.open(url) as kb:
        every_event_kind(kb, views)
        kinds = {e.kind for e in kb.history()}
        want = answers(kb)
    assert kinds == {"observe", "teach", "trial", "simulated"}
    kb, how = open_logged(url, caplog)
    with kb:
        assert f"{LOADED} at event {len(kb.history())}" in how
        assert describe(kb._state) == describe(replayed(kb))
        assert answers(kb) == want
        assert kb._state.robustness["test-model"].n_trials.sum() == 2  # the two moved trials
        # writes on the loaded state store the snapshots a replay gives
        kb.observe(views("box", (0.06, 0.15, 0.2), 25.0, seed=4), "carton")  # labelled for pour
        kb.teach(gx.Demonstration(task="shake", object="tin", grasp=0.45))
        kb.teach(gx.Demonstration(task="pour", object="tin", afforded=False))
        assert kb.verify() == []
        assert describe(kb._state) == describe(replayed(kb))
    kb, how = open_logged(url, caplog)
    with kb:
        assert LOADED in how and describe(kb._state) == describe(replayed(kb))


def test_an_empty_or_untaught_kb_opens(tmp_path, views, caplog):
    url = str(tmp_path / "kb.sqlite")
    kb, how = open_logged(url, caplog)
    with kb:
        assert "no snapshot head" in how and kb.objects() == []
        kb.observe(views("cylinder", (0.033, 0.12), 10.0), "can")
    kb, how = open_logged(url, caplog)
    with kb:
        assert LOADED in how and [o.name for o in kb.objects()] == ["can"] and kb.tasks() == []


def _sql(url: str, *statements: str) -> None:
    engine = sa.create_engine(f"sqlite:///{url}")
    with engine.begin() as conn:
        for statement in statements:
            conn.exec_driver_sql(statement)
    engine.dispose()


@pytest.mark.parametrize(
    ("damage", "reason", "heals"),
    [
        # a writer that predates the snapshot head appended an event (and no snapshot)
        (
            "INSERT INTO gx_events (kind, payload, created_at) VALUES ('simulated', "
            '\'{"object_id": 1, "spec": {"kind": "box", "size": [0.1, 0.1, 0.1]}}\', 0)',
            "but the log ends at event",
            False,
        ),
        # the log's newest event was rewritten: the head's digest no longer matches it
        (
            "UPDATE gx_events SET payload = json_set(payload, '$.fraction', 0.31) "
            "WHERE id = (SELECT max(id) FROM gx_events)",
            "is not the one the snapshots were taken after",
            False,
        ),
        ("DELETE FROM gx_snapshots WHERE key LIKE 'belief/%'", "belief snapshots", False),
        ("DELETE FROM gx_snapshots WHERE key LIKE 'task/%'", "task snapshots", False),
        ("UPDATE gx_snapshots SET event_id = 999 WHERE key LIKE 'relevance/%'", "newer", False),
        ('UPDATE gx_snapshots SET state = \'{"kind": "x"}\'', "could not be read", False),
        ("UPDATE gx_demonstrations SET superseded_by = NULL", "does not (fit|match)", False),
        # a knowledge base written before the head existed: its snapshots agree with the log
        ("DELETE FROM gx_meta WHERE key = 'snapshot_head'", "no snapshot head", True),
        ("UPDATE gx_meta SET value = 'garbage' WHERE key = 'snapshot_head'", "no snapshot", True),
    ],
)
def test_snapshots_that_do_not_describe_the_log_fall_back_to_a_replay(
    tmp_path, views, caplog, damage, reason, heals
):
    url = str(tmp_path / "kb.sqlite")
    with gx.KnowledgeBase.open(url) as kb:
        every_event_kind(kb, views)
    _sql(url, damage)
    rewritten = "UPDATE gx_events" in damage  # the check at open refuses it: open it unchecked
    if rewritten:
        with pytest.raises(KnowledgeBaseError, match="differs from the one the snapshots"):
            gx.KnowledgeBase.open(url)
    kb, how = open_logged(url, caplog, check=not rewritten)
    with kb:
        assert LOADED not in how
        assert re.search(reason, how), how
        # the log is the source of truth: the state is its replay, whatever the snapshots say
        assert describe(kb._state) == describe(replayed(kb))
        if "INSERT INTO gx_events" in damage:
            assert kb.simulated(1) == {"kind": "box", "size": [0.1, 0.1, 0.1]}
            assert kb.verify() == ["simulated/1"]
    # snapshots that agree with the replay (and would load) are marked current at that open, so
    # the next open loads them; others are left alone (verify() reports disagreeing ones), and
    # every open replays the log
    kb, how = open_logged(url, caplog, check=not rewritten)
    with kb:
        assert (LOADED in how) == heals, how
        assert describe(kb._state) == describe(replayed(kb))


def test_open_trusts_a_current_head_and_replay_true_does_not(tmp_path, views, caplog):
    url = str(tmp_path / "kb.sqlite")
    with gx.KnowledgeBase.open(url) as kb:
        every_event_kind(kb, views)
        want = kb._state.tasks["pour"].weight_total
    # a snapshot changed behind gxprob's back, in a way that agrees with every table
    _sql(url, "UPDATE gx_snapshots SET state = json_set(state, '$.weight_total', 123.0) "
              "WHERE key = 'task/pour'")  # fmt: skip
    kb, how = open_logged(url, caplog)
    with kb:  # the head is current, so open uses the snapshot; verify() is what catches it
        assert LOADED in how and kb._state.tasks["pour"].weight_total == 123.0
        assert kb.verify() == ["task/pour"]
    with gx.KnowledgeBase.open(url, replay=True) as kb:
        assert kb._state.tasks["pour"].weight_total == want != 123.0
        assert describe(kb._state) == describe(replayed(kb))


def test_the_v1_fixture_replays_once_then_opens_from_its_snapshots(tmp_path, caplog):
    from tests.knowledge.fixtures.make_v1 import answers as v1_answers

    path = tmp_path / "kb.sqlite"
    shutil.copy(FIXTURES / "kb_v1.gxkb", path)  # written before the snapshot head existed
    kb, how = open_logged(str(path), caplog)
    with kb:
        assert "no snapshot head" in how
        want = v1_answers(kb)
    kb, how = open_logged(str(path), caplog)
    with kb:
        assert LOADED in how
        assert v1_answers(kb) == want and kb.verify() == []
        assert describe(kb._state) == describe(replayed(kb))


class _Crash(BaseException):
    """Stands for the process dying inside a write (not an Exception, so nothing catches it)."""


def test_a_write_that_dies_after_its_head_was_written_leaves_the_previous_head(
    tmp_path, views, caplog, monkeypatch
):
    url = str(tmp_path / "kb.sqlite")
    with gx.KnowledgeBase.open(url) as kb:
        every_event_kind(kb, views)
        head = kb.history()[-1].id
        real = loading.write_head

        def then_die(*args, **kwargs):
            real(*args, **kwargs)
            raise _Crash

        monkeypatch.setattr(loading, "write_head", then_die)
        with pytest.raises(_Crash):
            kb.teach(gx.Demonstration(task="pour", object="tin", grasp=0.5))
        monkeypatch.undo()
        # the transaction rolled back the event, its snapshots and the head together; the models
        # were dropped and are loaded from the snapshots again on the next call
        assert kb._load_pending and kb.history()[-1].id == head
        kb.objects()
        assert not kb._load_pending and kb._state.head == head
        assert describe(kb._state) == describe(replayed(kb))
        assert [d["object"] for d in kb.demonstrations("pour")] == ["can", "carton"]
    kb, how = open_logged(url, caplog)
    with kb:
        assert f"{LOADED} at event {head}" in how


#: SIGKILLs of a teaching process (seeded moments), per backend.
KILLS = {"sqlite": 8, "postgres": 4}


def test_open_after_a_writer_is_killed_mid_write_loads_a_consistent_state(
    location, views, tmp_path, caplog, request
):
    backend, url = location
    clouds = [
        views("cylinder", (0.033, 0.12), 10.0),
        views("box", (0.06, 0.15, 0.2), 25.0),
        views("cylinder", (0.04, 0.1), 15.0),
    ]
    with gx.KnowledgeBase.open(url) as kb:
        for i, cloud in enumerate(clouds):
            kb.observe(cloud, f"object {i}")
    view_paths = []
    for i, cloud in enumerate(clouds):
        view_paths.append(str(tmp_path / f"{i}.view"))
        Path(view_paths[-1]).write_bytes(cloud.to_bytes())
    ctx = process_context()
    rng = np.random.default_rng(7)
    loaded_at = []
    for k in range(KILLS[backend]):
        log_path = tmp_path / f"child-{k}.log"
        child = ctx.Process(target=crash_worker, args=(url, 100 + k, str(log_path), view_paths))
        with killed_on_exit() as started:
            child.start()
            started.append(child)
            wait_for(lambda p=log_path: p.exists() and b"ready" in p.read_bytes(), 60, "the child")
            time.sleep(float(rng.uniform(0.02, 0.3)))
            os.kill(child.pid, signal.SIGKILL)
            child.join(30)
        assert child.exitcode == -signal.SIGKILL
        kb, how = open_logged(url, caplog)
        with kb:
            head = kb.history(limit=1)[0].id
            # the head is written in each write's own transaction: a kill never leaves it behind
            assert f"{LOADED} at event {head}" in how, f"kill {k}: {how}"
            assert describe(kb._state) == describe(replayed(kb)), f"kill {k}"
            assert kb.verify() == []
            loaded_at.append(head)
    assert loaded_at == sorted(loaded_at) and len(set(loaded_at)) > 1  # the children did write
    report(
        request.config,
        f"fast open after SIGKILL [{backend}]",
        f"{KILLS[backend]} kills: every open loaded from the snapshots (heads {loaded_at[0]} to "
        f"{loaded_at[-1]}) and equalled a full replay",
    )
