"""Trial campaigns: many :class:`~gxprob.sim.jobs.TrialJob` values run in parallel, results in job order.

Backends:

- ``"process"`` (default): a pool of local worker processes (``spawn``), each with its own
  :class:`~gxprob.sim.jobs.SceneCache`. A worker that dies (a segfault in the simulator, an
  ``os._exit``, the OOM killer) or overruns ``timeout`` turns its job into an error result; a new
  worker takes its place and the campaign goes on.
- ``"ray"``: Ray actors, one per worker; joins the cluster at ``RAY_ADDRESS`` when it is set and
  starts a local one otherwise (``pip install gxprob[ray]``). A dead actor is replaced likewise.
- ``"local"``: the calling process, one job after the other (no parallelism; the baseline).

A job that raises (bad mesh path, unknown task) becomes an error result too; :func:`run_trials`
itself raises only for bad arguments. Results go to a knowledge base in job order when one is given
(``kb.record_trial(result)``).
"""

from __future__ import annotations

import ast
import logging
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from multiprocessing.connection import Connection, wait
from typing import Any, Protocol

from gxprob.errors import DependencyError, SimulationError, ValidationError
from gxprob.sim import _worker_main
from gxprob.sim.jobs import SceneCache, TrialJob
from gxprob.sim.result import TrialResult
from gxprob.sim.schedule import JobQueue, cache_key

__all__ = [
    "BACKENDS",
    "CampaignJob",
    "TrialRecorder",
    "run_jobs",
    "run_trials",
    "unguarded_call_site",
]

log = logging.getLogger(__name__)

BACKENDS = ("process", "ray", "local")
_MAX_STARTUP_FAILURES = 3


class TrialRecorder(Protocol):
    """Anything with ``record_trial(result)``, such as a ``KnowledgeBase``."""

    def record_trial(self, result: TrialResult) -> Any: ...


class CampaignJob(Protocol):
    """What the backends run: a picklable job whose ``run(cache)`` returns its result in a worker
    (a :class:`~gxprob.sim.jobs.TrialJob`, or an evaluation's job) and whose
    ``error_result(message)`` stands for it when it could not run."""

    def run(self, cache: SceneCache) -> Any: ...

    def error_result(self, message: str) -> Any: ...


def _run_one(job: CampaignJob, cache: SceneCache) -> Any:
    try:
        return job.run(cache)
    except Exception as exc:  # a job must never take its worker down
        log.warning("trial job failed: %s", exc)
        return job.error_result(f"{type(exc).__name__}: {exc}")


def _worker(conn: Connection) -> None:  # pragma: no cover - runs in the child process
    """A process-pool worker's loop (started by ``gxprob.sim._worker_main.main``): run each
    job received on ``conn``, send back its result, until ``None`` or the pipe's end."""
    cache = SceneCache()
    conn.send(("ready", None))  # imports done: the parent starts the job's clock now
    try:
        while True:
            try:
                message = conn.recv()
            except EOFError:
                break
            if message is None:
                break
            index, job, last = message
            conn.send((index, _run_one(job, cache)))
            if last:  # no other job needs its scene: its server serves the next one
                cache.retire(cache_key(job))
    finally:
        cache.close()


class _Process:
    """One worker process and the job it is running."""

    def __init__(self, ctx: Any) -> None:
        parent, child = ctx.Pipe(duplex=True)
        self.conn: Connection = parent
        # the target lives in a light module: the worker imports the simulator in it (faster)
        self.proc = ctx.Process(target=_worker_main.main, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.index: int | None = None
        self.key: Any = None  # the scene key of the job it ran last (gxprob.sim.schedule)
        self.started = 0.0
        self.ready = False  # set once the worker has imported everything and said so

    def submit(self, index: int, job: CampaignJob, last: bool = False) -> None:
        """Send job ``index``; ``last``: no other pending job has its scene key."""
        self.index, self.started = index, time.monotonic()
        self.conn.send((index, job, last))

    def stop(self, kill: bool = False) -> None:
        if kill:
            self.proc.kill()
        else:
            with suppress(BrokenPipeError, OSError):
                self.conn.send(None)
        self.proc.join(timeout=5.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def _is_main_test(test: ast.expr) -> bool:
    """``__name__ == "__main__"`` (either side), alone or as a term of an ``and``."""
    if isinstance(test, ast.BoolOp) and isinstance(test.op, ast.And):
        return any(_is_main_test(v) for v in test.values)
    if not isinstance(test, ast.Compare) or len(test.ops) != 1:
        return False
    sides = [test.left, *test.comparators]
    named = any(isinstance(n, ast.Name) and n.id == "__name__" for n in sides)
    main = any(isinstance(n, ast.Constant) and n.value == "__main__" for n in sides)
    return isinstance(test.ops[0], ast.Eq) and named and main


def _spans(body: list[ast.stmt], line: int) -> ast.stmt | None:
    """The statement of ``body`` whose lines hold ``line``, if any."""
    for node in body:
        if node.lineno <= line <= (node.end_lineno or node.lineno):
            return node
    return None


def _guarded(body: list[ast.stmt], line: int) -> bool:
    """Whether ``line`` lies in the body of an ``if __name__ == "__main__":`` among ``body``'s
    statements, or inside the top-level ``if``, ``with`` and ``try`` blocks that hold one (a
    guard's ``else`` branch is what the workers run: not guarded)."""
    node = _spans(body, line)
    if isinstance(node, ast.If) and _is_main_test(node.test):
        return _spans(node.body, line) is not None
    if isinstance(node, ast.If):
        return _guarded(node.body + node.orelse, line)
    if isinstance(node, ast.With):
        return _guarded(node.body, line)
    if isinstance(node, ast.Try):
        handlers = [s for h in node.handlers for s in h.body]
        return _guarded(node.body + handlers + node.orelse + node.finalbody, line)
    return False


def unguarded_call_site() -> str | None:
    """``"script.py:LINE"`` when the running main script reached this call from a top-level
    statement outside ``if __name__ == "__main__":``, else None (a guarded call, an interactive
    session, ``python -c``, ``python -m`` (multiprocessing never re-runs a ``__main__`` module in
    its workers), a console script, a spawned worker).

    The process backend's workers are spawned interpreters that import the main script again
    (as ``__mp_main__``): an unguarded campaign would run again in every worker, with its side
    effects (trials recorded into a knowledge base), before the workers die.
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    spec = getattr(main, "__spec__", None)
    if spec is not None and (spec.name == "__main__" or spec.name.endswith(".__main__")):
        return None
    if not path or not str(path).endswith(".py") or not os.path.isfile(path):
        return None
    frame = sys._getframe(1)
    while frame is not None and not (
        frame.f_code.co_name == "<module>"
        and frame.f_globals.get("__name__") == "__main__"
        and os.path.abspath(frame.f_code.co_filename) == os.path.abspath(path)
    ):
        frame = frame.f_back
    if frame is None:
        return None
    try:
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read(), filename=path)
    except (OSError, SyntaxError, ValueError):
        return None
    if _guarded(tree.body, frame.f_lineno):
        return None
    return f"{os.path.basename(path)}:{frame.f_lineno}"


def _process_backend(
    jobs: Sequence[CampaignJob],
    workers: int,
    timeout: float | None,
    done: Callable[[int, Any], None],
) -> None:
    site = unguarded_call_site()
    if site is not None:
        raise SimulationError(
            f"{site} starts a campaign of worker processes outside `if __name__ == '__main__':`; "
            "the workers import the script again and would run it (and its side effects) once "
            "each. Put the call under that guard, or use backend='local'"
        )
    ctx = mp.get_context("spawn")
    pending = JobQueue(jobs)
    startup_failures = 0
    pool = [_Process(ctx) for _ in range(min(workers, len(jobs)))]

    def submit(w: _Process) -> None:
        """Give ``w`` the next job of the scene it holds, else of a scene no other worker holds."""
        i = pending.take(w.key, {o.key for o in pool if o is not w})
        w.key = pending.keys[i]
        w.submit(i, jobs[i], last=w.key is not None and not pending.pending(w.key))

    try:
        for w in pool:
            if pending:
                submit(w)
        while any(w.index is not None for w in pool):
            busy = [w for w in pool if w.index is not None]
            wait_for: float | None = None
            if timeout is not None:
                wait_for = max(0.0, min(w.started + timeout for w in busy) - time.monotonic())
            ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=wait_for)
            for k, w in enumerate(pool):
                if w.index is None:
                    continue
                failure = None
                if w.conn in ready:
                    try:
                        index, result = w.conn.recv()
                    except (EOFError, OSError):
                        w.proc.join(timeout=5.0)
                        failure = f"worker process died (exit code {w.proc.exitcode})"
                    else:
                        if index == "ready":  # the worker has started; its job's clock starts now
                            w.started, w.ready = time.monotonic(), True
                            continue
                        w.index = None
                        done(index, result)
                elif w.proc.sentinel in ready:
                    w.proc.join()
                    failure = f"worker process died (exit code {w.proc.exitcode})"
                elif timeout is not None and time.monotonic() - w.started > timeout:
                    failure = f"trial exceeded the {timeout} s timeout; its worker was killed"
                if failure is not None:
                    index = w.index
                    assert index is not None
                    w.stop(kill=True)
                    if not w.ready:  # died while starting up: not the job's fault, retry it
                        startup_failures += 1
                        if startup_failures >= _MAX_STARTUP_FAILURES:
                            raise SimulationError(
                                f"trial worker processes die while starting ({failure}); a script "
                                "that calls run_trials must guard it with "
                                "`if __name__ == '__main__':` (workers are spawned interpreters that "
                                "import it), or use backend='local'"
                            )
                        pending.put_back(index)
                    else:
                        log.warning("job %d: %s", index, failure)
                        done(index, jobs[index].error_result(failure))
                    pool[k] = w = _Process(ctx)
                if w.index is None and pending:
                    submit(w)
    finally:
        for w in pool:
            w.stop(kill=w.index is not None)


def _ray_backend(
    jobs: Sequence[CampaignJob],
    workers: int,
    timeout: float | None,
    done: Callable[[int, Any], None],
) -> None:
    try:
        import ray
    except ImportError as exc:
        raise DependencyError("the ray backend needs ray: pip install 'gxprob[ray]'") from exc
    if not ray.is_initialized():
        address = os.environ.get("RAY_ADDRESS")
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    actor_cls = ray.remote(num_cpus=1)(_RayWorker)
    pending = JobQueue(jobs)
    running: dict[Any, tuple[int, Any, float]] = {}  # future -> (index, actor, started)
    actors: list[Any] = []
    held: dict[int, Any] = {}  # id(actor) -> the scene key of its last job (gxprob.sim.schedule)

    def new_actor() -> Any:
        actors.append(actor_cls.remote())
        return actors[-1]

    def submit(actor: Any) -> None:
        if pending:
            i = pending.take(held.get(id(actor)), {k for a, k in held.items() if a != id(actor)})
            held[id(actor)] = pending.keys[i]
            running[actor.run.remote(jobs[i])] = (i, actor, time.monotonic())

    try:
        for _ in range(min(workers, len(jobs))):
            submit(new_actor())
        while running:
            wait_for = None
            if timeout is not None:
                oldest = min(s for _, _, s in running.values())
                wait_for = max(0.0, oldest + timeout - time.monotonic())
            ready, _ = ray.wait(list(running), num_returns=1, timeout=wait_for)
            if not ready:  # the oldest trial overran: kill its actor
                future = min(running, key=lambda f: running[f][2])
                index, actor, _ = running.pop(future)
                ray.kill(actor)
                held.pop(id(actor), None)
                message = f"trial exceeded the {timeout} s timeout; its worker was killed"
                done(index, jobs[index].error_result(message))
                submit(new_actor())
                continue
            future = ready[0]
            index, actor, _ = running.pop(future)
            try:
                result = ray.get(future)
            except ray.exceptions.RayActorError as exc:
                log.warning("job %d: ray worker died: %s", index, exc)
                done(index, jobs[index].error_result(f"ray worker died: {type(exc).__name__}"))
                held.pop(id(actor), None)
                actor = new_actor()
            except ray.exceptions.RayError as exc:
                message = f"ray task failed: {type(exc).__name__}: {exc}"
                done(index, jobs[index].error_result(message))
            else:
                done(index, result)
            submit(actor)
    finally:
        for actor in actors:  # free the cluster's CPUs (and each actor's scenes)
            ray.kill(actor)


class _RayWorker:
    """A Ray actor: a scene cache and trials."""

    def __init__(self) -> None:
        self.cache = SceneCache()

    def run(self, job: CampaignJob) -> Any:
        return _run_one(job, self.cache)


@contextmanager
def _progress(total: int, enabled: bool, backend: str) -> Iterator[Callable[[], None]]:
    if not enabled:
        yield lambda: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        transient=False,
    ) as bar:
        task = bar.add_task(f"trials ({backend})", total=total)
        yield lambda: bar.advance(task)


def run_trials(
    jobs: Sequence[TrialJob],
    backend: str = "process",
    workers: int | None = None,
    *,
    kb: TrialRecorder | None = None,
    progress: bool = True,
    timeout: float | None = None,
) -> list[TrialResult]:
    """Run a campaign of trials; results come back in job order.

    Parameters
    ----------
    jobs : sequence of TrialJob
    backend : {"process", "ray", "local"}
    workers : int, optional
        Parallel workers; ``os.cpu_count()`` by default (ignored by ``"local"``).
    kb : KnowledgeBase, optional
        Receives ``kb.record_trial(result)`` for every result, in job order.
    progress : bool
        Show a rich progress bar.
    timeout : float, optional
        Longest a single trial may run (s) before its worker is killed and it becomes an error.

    Returns
    -------
    list of TrialResult
        One per job, in order; failed jobs and crashed workers give ``stage == "error"`` results.
    """
    jobs = list(jobs)
    if backend not in BACKENDS:
        raise ValidationError(f"backend must be one of {BACKENDS}, got {backend!r}")
    bad = [i for i, j in enumerate(jobs) if not isinstance(j, TrialJob)]
    if bad:
        raise ValidationError(f"jobs must be TrialJob values; entries {bad[:5]} are not")
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValidationError(f"workers must be a positive integer, got {workers!r}")
    if timeout is not None and not timeout > 0:
        raise ValidationError(f"timeout must be a positive number of seconds, got {timeout!r}")
    results: list[TrialResult | None] = [None] * len(jobs)
    recorded = 0
    with _progress(len(jobs), progress and bool(jobs), backend) as advance:

        def done(index: int, result: TrialResult) -> None:
            nonlocal recorded
            results[index] = result
            advance()
            while kb is not None and recorded < len(jobs) and results[recorded] is not None:
                kb.record_trial(results[recorded])  # type: ignore[arg-type]
                recorded += 1

        run_jobs(jobs, done, backend=backend, workers=workers, timeout=timeout)
    missing = [i for i, r in enumerate(results) if r is None]
    if missing:  # pragma: no cover - every path above fills every slot
        raise RuntimeError(f"the campaign lost the results of jobs {missing[:10]}")
    return results  # type: ignore[return-value]


def run_jobs(
    jobs: Sequence[CampaignJob],
    done: Callable[[int, Any], None],
    *,
    backend: str = "process",
    workers: int = 1,
    timeout: float | None = None,
) -> None:
    """Run ``jobs`` on a backend and call ``done(index, result)`` in this process as each ends
    (in the order they end; ``"local"``: in job order). A job that raises, overruns ``timeout``
    or takes its worker down gives its ``error_result``. :func:`run_trials` and
    :mod:`gxprob.evaluation` run their campaigns through it."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValidationError(f"workers must be a positive integer, got {workers!r}")
    if timeout is not None and not (isinstance(timeout, int | float) and timeout > 0):
        raise ValidationError(f"timeout must be a positive number of seconds, got {timeout!r}")
    if backend == "local":
        cache = SceneCache()
        keys = [cache_key(j) for j in jobs]
        final = {k: i for i, k in enumerate(keys) if k is not None}  # each key's last job
        try:
            for i, job in enumerate(jobs):
                done(i, _run_one(job, cache))
                if final.get(keys[i]) == i:  # its scene is not needed again: reuse its server
                    cache.retire(keys[i])
        finally:
            cache.close()
    elif backend == "process":
        _process_backend(jobs, workers, timeout, done)
    elif backend == "ray":
        _ray_backend(jobs, workers, timeout, done)
    else:
        raise ValidationError(f"backend must be one of {BACKENDS}, got {backend!r}")
