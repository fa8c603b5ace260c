"""Crash safety: a teaching process is SIGKILLed at random moments, many times, on one knowledge base.

After each kill the knowledge base must open, hold every demonstration and view the child had seen
committed (it appends the id after each call returns), hold at most the one call in flight beyond
those, and its stored posteriors must equal a rebuild from the event log.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections import Counter

import numpy as np
import pytest

import gxprob as gx
from tests.knowledge._support import (
    by_name,
    consistent_check,
    crash_worker,
    killed_on_exit,
    pack_worker,
    posteriors_close,
    process_context,
    report,
    wait_for,
)

#: Kills per backend (seeded): SQLite is the embedded default and gets the most.
KILLS = {"sqlite": 20, "postgres": 8}


@pytest.fixture(scope="module")
def clouds(views):
    return {
        "can": views("cylinder", (0.033, 0.12), 10.0),
        "carton": views("box", (0.06, 0.15, 0.2), 25.0),
        "tin": views("cylinder", (0.04, 0.1), 15.0),
        "bottle": views("box", (0.05, 0.05, 0.25), 20.0),
    }


def test_sigkill_during_teaching_loses_no_committed_demonstration(
    location, clouds, tmp_path, request
):
    backend, url = location
    with gx.KnowledgeBase.open(url) as kb:
        for name, cloud in clouds.items():
            kb.observe(cloud, name)
    view_paths = []
    for name, cloud in clouds.items():
        path = tmp_path / f"{name}.view"
        path.write_bytes(cloud.to_bytes())
        view_paths.append(str(path))

    ctx = process_context()
    rng = np.random.default_rng(2024)
    known: set[int] = set()
    n_views = len(clouds)
    outcomes: Counter[str] = Counter()
    t0 = time.perf_counter()
    for k in range(KILLS[backend]):
        log_path = tmp_path / f"child-{k}.log"
        child = ctx.Process(target=crash_worker, args=(url, k, str(log_path), view_paths))
        with killed_on_exit() as started:
            child.start()
            started.append(child)
            wait_for(lambda p=log_path: p.exists() and b"ready" in p.read_bytes(), 60, "the child")
            time.sleep(float(rng.uniform(0.02, 0.4)))  # a random moment of the teaching loop
            os.kill(child.pid, signal.SIGKILL)
            child.join(30)
        assert child.exitcode == -signal.SIGKILL

        lines = log_path.read_text().splitlines()
        reported = {int(line.split()[1]) for line in lines if line.startswith("teach ")}
        observed = sum(line.startswith("observe ") for line in lines)
        in_flight = lines[-1].removeprefix("begin ") if lines[-1].startswith("begin ") else None
        with gx.KnowledgeBase.open(url) as kb:
            present = {d["id"] for d in kb.demonstrations(current=False)}
            new = present - known
            assert reported <= new, f"kill {k}: committed demonstrations lost: {reported - new}"
            extra = new - reported
            assert len(extra) <= (in_flight == "teach"), f"kill {k}: unexpected rows {extra}"
            state = consistent_check(kb._store, kb._attributes)
            extra_views = state["views"] - (n_views + observed)
            assert 0 <= extra_views <= (in_flight == "observe"), f"kill {k}: views {state}"
            assert state["demos"] == state["teach_events"] == len(present)
            assert state["views"] == state["observe_events"]
            assert state["mismatched_snapshots"] == []
            assert kb.verify() == []
            current = [(d["object"], d["task"]) for d in kb.demonstrations()]
            assert len(current) == len(set(current)), "two current labels for one (object, task)"
        known, n_views = present, state["views"]
        outcomes["inside a call"] += in_flight is not None
        outcomes["committed, not yet reported"] += len(extra) + extra_views
        outcomes["calls reported"] += len(reported) + observed

    with gx.KnowledgeBase.open(url) as kb:  # the lock of a killed writer is not left behind
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.5))
        assert kb.verify() == []
    report(
        request.config,
        f"crash safety [{backend}]",
        f"{KILLS[backend]} SIGKILLs survived ({outcomes['inside a call']} inside a teach/observe "
        f"call, {outcomes['committed, not yet reported']} killed after commit but before the "
        f"report), {outcomes['calls reported']} committed calls checked, {len(known)} "
        f"demonstrations, {time.perf_counter() - t0:.1f} s",
    )


def _import_state(kb: gx.KnowledgeBase) -> tuple[list, dict]:
    demos = sorted(
        (d["task"], d["object"], d["afforded"], d["fraction"], d["source"])
        for d in kb.demonstrations(current=False)
    )
    return demos, by_name(kb, kb.rebuild())


def test_a_pack_import_killed_at_random_resumes_to_a_clean_import(tmp_path, request):
    """Kill ``load_pack`` mid-way 5 times; the next import completes it exactly (idempotence)."""
    with gx.KnowledgeBase.open(":memory:") as clean:
        clean.load_pack("paper2014", scenario="fig5")
        want_demos, want_posteriors = _import_state(clean)
    url = str(tmp_path / "kb.sqlite")
    ctx = process_context()
    rng = np.random.default_rng(11)
    finished = 0
    for k in range(5):
        log_path = tmp_path / f"import-{k}.log"
        child = ctx.Process(target=pack_worker, args=(url, "paper2014", "fig5", str(log_path)))
        with killed_on_exit() as started:
            child.start()
            started.append(child)
            wait_for(lambda p=log_path: p.exists() and b"ready" in p.read_bytes(), 60, "the child")
            time.sleep(float(rng.uniform(0.0, 0.3)))
            with contextlib.suppress(ProcessLookupError):  # it may have finished already
                os.kill(child.pid, signal.SIGKILL)
            child.join(30)
        done = b"done" in log_path.read_bytes()
        # a child that wrote "done" may still be killed on its way out, before it exits
        assert child.exitcode in ((0, -signal.SIGKILL) if done else (-signal.SIGKILL,))
        finished += done
        with gx.KnowledgeBase.open(url) as kb:
            assert kb.verify() == []
    with gx.KnowledgeBase.open(url) as kb:
        kb.load_pack("paper2014", scenario="fig5")
        got_demos, got_posteriors = _import_state(kb)
        assert kb.verify() == []
    assert got_demos == want_demos
    assert posteriors_close(got_posteriors, want_posteriors, 1e-9) == []
    report(
        request.config,
        "crash safety: pack import",
        f"5 SIGKILLs during load_pack ({5 - finished} mid-import), resumed import = clean import",
    )


class _Crash(BaseException):
    """Stands for the process dying (not an Exception, so nothing catches it)."""


def test_an_import_interrupted_between_two_views_of_one_object_resumes_them(
    tmp_path, clouds, monkeypatch
):
    import yaml

    root = tmp_path / "pack"
    (root / "views").mkdir(parents=True)
    for name in ("can", "tin"):
        (root / "views" / f"{name}.npz").write_bytes(clouds[name].to_bytes())
    doc = {
        "format": "gxprob-pack/1",
        "name": "twoviews",
        "objects": [{"name": "can", "views": ["views/can.npz", "views/tin.npz"]}],
    }
    (root / "pack.yaml").write_text(yaml.safe_dump(doc))
    with gx.KnowledgeBase.open(tmp_path / "kb.sqlite") as kb:
        real = kb.observe
        calls = iter(range(10))

        def dies_on_the_second_view(*args, **kwargs):
            if next(calls) == 1:
                raise _Crash
            return real(*args, **kwargs)

        monkeypatch.setattr(kb, "observe", dies_on_the_second_view)
        with pytest.raises(_Crash):
            kb.load_pack(root)
        monkeypatch.undo()
        kb.load_pack(root)
        assert kb.object("can").n_views == 2
