"""Helpers of the reliability tests: backends, table state, figures, and the worker processes.

The worker functions run in child processes forked from a multiprocessing *forkserver* that has
imported gxprob once (torch, pyro, open3d), so a child starts in ~0.1 s instead of ~3 s. The
forkserver only imports (it runs no torch or OpenMP work), so forking from it is safe.

PostgreSQL: set ``GXPROB_TEST_POSTGRES_URL`` (``postgresql://user:password@127.0.0.1/db``; .ci/run
does) to run the tests that take the ``location`` fixture on both backends; each test gets its own
PostgreSQL schema (``search_path``), dropped afterwards.
"""

from __future__ import annotations

import contextlib
import json
import logging
import multiprocessing as mp
import os
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa

import gxprob as gx
from gxprob import attributes as attribute_registry
from gxprob.knowledge import schema
from gxprob.knowledge.base import KnowledgeBase
from gxprob.knowledge.state import KnowledgeState, snapshot_close
from gxprob.knowledge.store import Store

log = logging.getLogger(__name__)

PG_ENV = "GXPROB_TEST_POSTGRES_URL"
BACKENDS = ("sqlite", "postgres")
PG_SKIP_REASON = (
    f"{PG_ENV} is not set, so the PostgreSQL variant is skipped; .ci/run starts a local server "
    f"and sets it (e.g. {PG_ENV}=postgresql://gxprob:gxprob@127.0.0.1:5432/gxprob_test)"
)


# -- backends ---------------------------------------------------------------------------------------
def postgres_url() -> str | None:
    """The PostgreSQL URL of the test server (psycopg driver), or None when not configured."""
    url = os.environ.get(PG_ENV, "").strip()
    if not url:
        return None
    parsed = sa.engine.make_url(url)
    return parsed.set(drivername="postgresql+psycopg").render_as_string(hide_password=False)


def _pg_admin(sql: str) -> None:
    import psycopg

    url = sa.engine.make_url(postgres_url()).set(drivername="postgresql")
    with psycopg.connect(url.render_as_string(hide_password=False), autocommit=True) as conn:
        conn.execute(sql)


def new_location(backend: str, tmp_path: Path, request: pytest.FixtureRequest) -> str:
    """A URL or path where no knowledge base exists yet, on ``backend``; cleaned up afterwards."""
    if backend == "sqlite":
        return str(tmp_path / f"kb-{uuid.uuid4().hex[:8]}.sqlite")
    base = postgres_url()
    if base is None:
        pytest.skip(PG_SKIP_REASON)
    name = f"gxt_{uuid.uuid4().hex[:12]}"
    _pg_admin(f"CREATE SCHEMA {name}")  # name is a hex string made here, not input
    request.addfinalizer(lambda: _pg_admin(f"DROP SCHEMA IF EXISTS {name} CASCADE"))
    url = sa.engine.make_url(base).update_query_dict({"options": f"-csearch_path={name}"})
    return url.render_as_string(hide_password=False)


# -- state of a knowledge base ----------------------------------------------------------------------
def table_state(kb: KnowledgeBase) -> dict[str, Any]:
    """Row counts of every table, the log head and the stored snapshots (what a failure must keep)."""
    with kb._store.read() as conn:
        out: dict[str, Any] = {
            t.name: conn.execute(sa.select(sa.func.count()).select_from(t)).scalar()
            for t in schema.metadata.sorted_tables
        }
        out["head"] = kb._store.head(conn)
    out["snapshots"] = kb.stored_snapshots()
    return out


def consistent_check(store: Store, attributes: Sequence[Any]) -> dict[str, Any]:
    """In ONE read transaction: counts, and whether the stored snapshots equal a replay of the log.

    A half-written state would show as a demonstration without its teach event (or the reverse), a
    view without its observe event, or a snapshot that the events read alongside do not reproduce.
    """
    with store.read() as conn:
        n = {
            t.name: conn.execute(sa.select(sa.func.count()).select_from(t)).scalar()
            for t in (schema.demonstrations, schema.views, schema.objects)
        }
        kinds = dict(
            conn.execute(
                sa.select(schema.events.c.kind, sa.func.count()).group_by(schema.events.c.kind)
            ).all()
        )
        events = conn.execute(
            sa.select(schema.events.c.id, schema.events.c.kind, schema.events.c.payload).order_by(
                schema.events.c.id
            )
        ).all()
        stored = dict(
            conn.execute(sa.select(schema.snapshots.c.key, schema.snapshots.c.state)).all()
        )
    state = KnowledgeState(attributes)
    state.replay((int(i), k, p) for i, k, p in events)
    rebuilt = state.snapshot(state.all_snapshot_keys())
    bad = sorted(
        k for k in set(rebuilt) | set(stored) if not snapshot_close(rebuilt.get(k), stored.get(k))
    )
    return {
        "demos": n["gx_demonstrations"],
        "teach_events": kinds.get("teach", 0),
        "views": n["gx_views"],
        "observe_events": kinds.get("observe", 0),
        "objects": n["gx_objects"],
        "mismatched_snapshots": bad,
    }


def by_name(kb: KnowledgeBase, snapshots: dict[str, Any]) -> dict[str, Any]:
    """Snapshots keyed by object name instead of database id (ids differ between runs)."""
    names = {o.id: o.name for o in kb.objects()}
    out = {}
    for key, value in snapshots.items():
        kind, _, ident = key.partition("/")
        out[f"belief/{names[int(ident)]}" if kind == "belief" else key] = value
    return out


def posteriors_close(a: dict[str, Any], b: dict[str, Any], tol: float = 1e-9) -> list[str]:
    """Keys whose snapshot states differ beyond ``tol`` (relative and absolute)."""
    keys = set(a) | set(b)
    return sorted(k for k in keys if not snapshot_close(a.get(k), b.get(k), rtol=tol, atol=tol))


# -- figures in the terminal summary ----------------------------------------------------------------
class _Figures:
    def __init__(self) -> None:
        self.lines: dict[str, str] = {}
        #: Inputs each fuzz test tried, by its report key (see :func:`fuzz_inputs`).
        self.fuzz_inputs: dict[str, int] = {}

    def pytest_terminal_summary(self, terminalreporter: Any) -> None:
        if self.lines:
            terminalreporter.section("gxprob knowledge-base reliability figures")
            for key in sorted(self.lines):
                terminalreporter.write_line(f"{key}: {self.lines[key]}")
        if self.fuzz_inputs:
            terminalreporter.write_line(
                f"fuzz: {sum(self.fuzz_inputs.values())} inputs in all, "
                f"by {len(self.fuzz_inputs)} fuzz runs"
            )


def _figures(config: pytest.Config) -> _Figures:
    manager = config.pluginmanager
    plugin = manager.get_plugin("gxprob-figures")
    if plugin is None:
        plugin = _Figures()
        manager.register(plugin, "gxprob-figures")
    return plugin


def report(config: pytest.Config, key: str, text: str) -> None:
    """Show ``key: text`` in pytest's terminal summary (and log it); ``config``: ``pytestconfig``."""
    _figures(config).lines[key] = text
    log.info("%s: %s", key, text)


def fuzz_inputs(config: pytest.Config, key: str | None = None, tried: int = 0) -> dict[str, int]:
    """Record that the fuzz run ``key`` tried ``tried`` inputs; the counts recorded so far."""
    counts = _figures(config).fuzz_inputs
    if key is not None:
        counts[key] = tried
    return counts


# -- child processes ----------------------------------------------------------------------------------
def process_context() -> Any:
    """The forkserver context, preloading gxprob so that children start fast."""
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["tests.knowledge._support", "open3d"])
    return ctx


@contextlib.contextmanager
def killed_on_exit() -> Iterator[list[Any]]:
    """A list to put started processes in; any still alive when the block ends is killed."""
    started: list[Any] = []
    try:
        yield started
    finally:
        for p in started:
            if p.is_alive():
                p.kill()
            p.join(10)


def _single_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _append(fd: int, line: str) -> None:
    os.write(fd, (line + "\n").encode())


def crash_worker(url: str, seed: int, report_path: str, view_paths: list[str]) -> None:
    """Teach and observe at random until killed; append a line after each call returns.

    ``begin <call>`` is written before a call and ``teach <id>`` / ``observe <name>`` after it, so
    the parent knows what was committed and whether the kill landed inside a call.
    """
    _single_thread()
    rng = np.random.default_rng(seed)
    views = [gx.PointCloud.from_bytes(Path(p).read_bytes()) for p in view_paths]
    fd = os.open(report_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    kb = gx.KnowledgeBase.open(url)
    names = [o.name for o in kb.objects()]
    tasks = ["pour", "shake", "store", "hand over"]
    _append(fd, "ready")
    while True:
        if rng.random() < 0.15:
            name = str(rng.choice(names))
            _append(fd, "begin observe")
            kb.observe(views[int(rng.integers(len(views)))], name)
            _append(fd, f"observe {name}")
        else:
            afforded = bool(rng.random() < 0.8)
            demo = gx.Demonstration(
                task=str(rng.choice(tasks)),
                object=str(rng.choice(names)),
                grasp=float(rng.uniform(0.1, 0.9)) if afforded else None,
                afforded=afforded,
            )
            _append(fd, "begin teach")
            demo_id = kb.teach(demo)
            _append(fd, f"teach {demo_id}")


def pack_worker(url: str, pack: str, scenario: str, report_path: str) -> None:
    """Import a pack (until killed)."""
    _single_thread()
    fd = os.open(report_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    kb = gx.KnowledgeBase.open(url)
    _append(fd, "ready")
    kb.load_pack(pack, scenario=scenario)
    _append(fd, "done")


Op = tuple[Any, ...]


def worker_plan(worker: int, n_teach: int, n_views: int, seed: int) -> list[Op]:
    """Worker ``worker``'s own operations: it observes objects of its own, teaches shared tasks.

    Each worker has its own objects, so every (object, task) pair (and hence each supersession) is
    taught by one worker only, in that worker's order; the posteriors of a serial run of all plans
    are then the same whatever the interleaving (up to floating-point summation order).
    """
    rng = np.random.default_rng(seed + 1000 * worker)
    objects = [f"w{worker} object {j}" for j in range(2)]
    ops: list[Op] = [("observe", name, int(rng.integers(n_views))) for name in objects]
    for i in range(n_teach):
        if i == n_teach // 2:  # a second view mid-way: the labelled objects' beliefs move
            ops.append(("observe", objects[0], int(rng.integers(n_views))))
        afforded = bool(rng.random() < 0.75)
        fraction = round(float(rng.uniform(0.1, 0.9)), 6) if afforded else None
        task, name = str(rng.choice(["pour", "shake", "store"])), str(rng.choice(objects))
        ops.append(("teach", task, name, fraction, afforded))
    return ops


def run_plan(kb: KnowledgeBase, ops: Sequence[Op], views: Sequence[gx.PointCloud]) -> list[int]:
    """Apply a plan; return the demonstration ids in order."""
    ids = []
    for op in ops:
        if op[0] == "observe":
            kb.observe(views[op[2]], op[1])
        else:
            _, task, name, fraction, afforded = op
            ids.append(
                kb.teach(
                    gx.Demonstration(task=task, object=name, grasp=fraction, afforded=afforded)
                )
            )
    return ids


def teaching_worker(
    url: str, ops: list[Op], view_paths: list[str], go: Any, out_path: str, delay_s: float
) -> None:
    """Open the knowledge base, wait for ``go``, run the plan, write the ids to ``out_path``."""
    _single_thread()
    views = [gx.PointCloud.from_bytes(Path(p).read_bytes()) for p in view_paths]
    with gx.KnowledgeBase.open(url) as kb:
        go.wait(60)
        ids = []
        for op in ops:
            ids += run_plan(kb, [op], views)
            time.sleep(delay_s)  # let the workers' transactions interleave
    Path(out_path).write_text(json.dumps(ids))


def reader_worker(url: str, stop: Any, out_path: str, ready: Any = None) -> None:
    """Check in one read transaction after another that the state is never half-written; set
    ``ready`` (an event) once the first check is about to run."""
    _single_thread()
    store = Store(url)
    with store.read() as conn:
        names = json.loads(
            conn.execute(
                sa.select(schema.meta.c.value).where(schema.meta.c.key == "attributes")
            ).scalar()
        )
    attributes = attribute_registry.registered(names)
    reads, violations, max_demos = 0, [], 0
    if ready is not None:
        ready.set()
    while not stop.is_set():
        found = consistent_check(store, attributes)
        reads += 1
        max_demos = max(max_demos, found["demos"])
        if (
            found["demos"] != found["teach_events"]
            or found["views"] != found["observe_events"]
            or found["mismatched_snapshots"]
        ):
            violations.append(found)
    store.dispose()
    Path(out_path).write_text(
        json.dumps({"reads": reads, "violations": violations, "max_demos": max_demos})
    )


def wait_for(predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
    """Poll ``predicate`` until true; fail the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.005)


@dataclass
class FakeTrial:
    """The record_trial() protocol (to_dict, success, task, object_name) without the simulator."""

    success: bool
    task: str | None
    object_name: str
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"success": self.success, "task": self.task, "object_name": self.object_name,
                "info": self.info}  # fmt: skip
