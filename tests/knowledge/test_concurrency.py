"""Concurrent teaching: 4 processes, and separately 4 threads, teach one knowledge base at once.

Every demonstration must be present and the posteriors (a rebuild from the log and the stored
snapshots) equal those of a serial run of the same demonstrations; a reader that checks the database
in one read transaction after another must never see a half-written state. Each worker teaches its
own objects, so supersessions (same object and task) happen in one worker's order and the serial
result does not depend on the interleaving; the tolerance 1e-9 (relative and absolute) only absorbs
the floating-point order of the running sums.
"""

from __future__ import annotations

import json
import threading
import time

import pytest

import gxprob as gx
from gxprob.knowledge.store import Store
from tests.knowledge._support import (
    by_name,
    consistent_check,
    killed_on_exit,
    posteriors_close,
    process_context,
    reader_worker,
    report,
    run_plan,
    teaching_worker,
    worker_plan,
)

N_WORKERS = 4
N_TEACH = 20  # per worker, plus three observations
TOL = 1e-9
TASKS = ("pour", "shake", "store")


@pytest.fixture(scope="module")
def clouds(views):
    """Five views as the workers read them (the byte form stores float32 points)."""
    made = [
        views("cylinder", (0.033, 0.12), 10.0),
        views("box", (0.06, 0.15, 0.2), 25.0),
        views("cylinder", (0.04, 0.1), 15.0),
        views("box", (0.05, 0.05, 0.25), 20.0),
        views("cylinder", (0.02, 0.2), 30.0),
    ]
    return [gx.PointCloud.from_bytes(c.to_bytes()) for c in made]


@pytest.fixture
def view_paths(clouds, tmp_path):
    paths = []
    for i, cloud in enumerate(clouds):
        path = tmp_path / f"view-{i}.bin"
        path.write_bytes(cloud.to_bytes())
        paths.append(str(path))
    return paths


def plans(seed: int = 5) -> list[list[tuple]]:
    return [worker_plan(w, N_TEACH, n_views=5, seed=seed) for w in range(N_WORKERS)]


def answers(kb: gx.KnowledgeBase) -> dict[str, object]:
    """What a user sees: demonstrations, affordances and constraints, keyed by names."""
    demos = sorted(
        (d["task"], d["object"], d["afforded"], d["fraction"], d["superseded_by"] is None)
        for d in kb.demonstrations(current=False)
    )
    affords = {
        (o.name, t): kb.affords(o.name, t).probability for o in kb.objects() for t in kb.tasks()
    }
    constraints = {t: sorted(kb.task_constraint(t).components) for t in kb.tasks()}
    return {"demos": demos, "affords": affords, "constraints": constraints}


def assert_same_as_serial(kb: gx.KnowledgeBase, clouds, all_ids: list[int]) -> None:
    assert sorted(all_ids) == sorted({d["id"] for d in kb.demonstrations(current=False)})
    assert len(all_ids) == N_WORKERS * N_TEACH
    assert kb.verify() == []
    with gx.KnowledgeBase.open(":memory:") as serial:
        for ops in plans():
            run_plan(serial, ops, clouds)
        want = by_name(serial, serial.rebuild())
        assert posteriors_close(by_name(kb, kb.rebuild()), want, TOL) == []
        assert posteriors_close(by_name(kb, kb.stored_snapshots()), want, TOL) == []
        got, expected = answers(kb), answers(serial)
    assert got["demos"] == expected["demos"]
    assert got["affords"] == pytest.approx(expected["affords"], rel=TOL, abs=TOL)
    for task in TASKS:
        flat = [x for component in got["constraints"][task] for x in component]
        want_flat = [x for component in expected["constraints"][task] for x in component]
        assert flat == pytest.approx(want_flat, rel=TOL, abs=TOL)


def test_four_processes_teach_one_knowledge_base_at_once(
    location, clouds, view_paths, tmp_path, request
):
    backend, url = location
    gx.KnowledgeBase.open(url).close()
    ctx = process_context()
    go, stop, reading = ctx.Event(), ctx.Event(), ctx.Event()
    with killed_on_exit() as started:
        reader = ctx.Process(
            target=reader_worker,
            args=(url, stop, str(tmp_path / "reader.json"), reading),
            daemon=True,
        )
        workers = [
            ctx.Process(
                target=teaching_worker,
                args=(url, ops, view_paths, go, str(tmp_path / f"worker-{w}.json"), 0.002),
            )
            for w, ops in enumerate(plans())
        ]
        for p in [reader, *workers]:
            p.start()
            started.append(p)
        time.sleep(0.5)  # let every worker open the knowledge base and wait on go
        # the reader must be checking before the writers start, or it can miss them all (a cold
        # fresh clone once started it after the 80 demonstrations were in)
        assert reading.wait(60), "the reader process did not start"
        t0 = time.perf_counter()
        go.set()
        for p in workers:
            p.join(120)
        elapsed = time.perf_counter() - t0
        stop.set()
        reader.join(60)
        assert [p.exitcode for p in [reader, *workers]] == [0] * (N_WORKERS + 1)
    seen = json.loads((tmp_path / "reader.json").read_text())
    ids = [
        i for w in range(N_WORKERS) for i in json.loads((tmp_path / f"worker-{w}.json").read_text())
    ]
    assert seen["reads"] > 0 and seen["violations"] == []
    with gx.KnowledgeBase.open(url) as kb:
        assert_same_as_serial(kb, clouds, ids)
    report(
        request.config,
        f"concurrency, 4 processes [{backend}]",
        f"{len(ids)} demonstrations + {3 * N_WORKERS} views in {elapsed:.2f} s, all present, "
        f"posteriors = serial run (tol {TOL}); reader: {seen['reads']} consistent read "
        f"transactions (up to {seen['max_demos']} demonstrations), 0 half-written states",
    )


@pytest.mark.parametrize("handles", ["one shared handle", "a handle per thread"])
def test_four_threads_teach_one_knowledge_base_at_once(location, clouds, handles, request):
    backend, url = location
    shared = gx.KnowledgeBase.open(url)
    go, stop = threading.Barrier(N_WORKERS), threading.Event()
    ids: list[int] = []
    errors: list[BaseException] = []
    seen = {"reads": 0, "violations": []}

    def teach(ops):
        try:
            kb = shared if handles == "one shared handle" else gx.KnowledgeBase.open(url)
            go.wait(30)
            for op in ops:
                ids.extend(run_plan(kb, [op], clouds))
            if kb is not shared:
                kb.close()
        except BaseException as exc:  # reported in the main thread
            errors.append(exc)

    def read():
        store = Store(url)
        while not stop.is_set():
            found = consistent_check(store, shared._attributes)
            seen["reads"] += 1
            if found["demos"] != found["teach_events"] or found["mismatched_snapshots"]:
                seen["violations"].append(found)
        store.dispose()

    reader = threading.Thread(target=read)
    threads = [threading.Thread(target=teach, args=(ops,)) for ops in plans()]
    reader.start()
    started = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    elapsed = time.perf_counter() - started
    stop.set()
    reader.join(60)
    assert errors == []
    assert seen["violations"] == []
    assert_same_as_serial(shared, clouds, ids)
    shared.close()
    report(
        request.config,
        f"concurrency, 4 threads, {handles} [{backend}]",
        f"{len(ids)} demonstrations in {elapsed:.2f} s, posteriors = serial run; reader thread: "
        f"{seen['reads']} consistent reads",
    )


def test_four_processes_create_one_new_knowledge_base_at_once(location, view_paths, tmp_path):
    """Racing to create the schema and the stored settings must not fail any of them."""
    _, url = location
    ctx = process_context()
    go = ctx.Event()
    plan = [
        [("observe", f"p{w} object", w), ("teach", "pour", f"p{w} object", 0.5, True)]
        for w in range(N_WORKERS)
    ]
    workers = [
        ctx.Process(
            target=teaching_worker,
            args=(url, ops, view_paths, go, str(tmp_path / f"new-{w}.json"), 0.0),
        )
        for w, ops in enumerate(plan)
    ]
    go.set()  # they race from the very first statement: open() creates the schema
    with killed_on_exit() as started:
        for p in workers:
            p.start()
            started.append(p)
        for p in workers:
            p.join(120)
        assert [p.exitcode for p in workers] == [0] * N_WORKERS
    with gx.KnowledgeBase.open(url) as kb:
        assert sorted(o.name for o in kb.objects()) == [f"p{w} object" for w in range(N_WORKERS)]
        assert len(kb.demonstrations("pour")) == N_WORKERS
        assert kb.verify() == []
