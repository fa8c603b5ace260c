"""``evaluate``: run the jobs of an evaluation on a backend, row by row into a folder that a killed
run resumes from, and write its report.

The folder (``out``) holds ``run.json`` (what was asked: kind, object sets, tasks, seeds, camera
pairs, noise, the gxprob version and date), ``rows.jsonl`` (one finished job a line, appended and
synced as each ends) and, at the end, the report (:func:`~gxprob.evaluation.report.write_report`).
Run again with the same settings, the jobs already in ``rows.jsonl`` are not run again; a folder
holding a run of other settings is refused unless ``restart``.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gxprob.errors import ValidationError
from gxprob.evaluation.jobs import Conditions, DecompositionJob, PlannerJob, skipped_row
from gxprob.evaluation.objects import EvalObject, resolve
from gxprob.evaluation.report import Summary, write_report

__all__ = ["KINDS", "evaluate", "job_key", "read_rows"]

logger = logging.getLogger(__name__)

KINDS = ("decomposition", "planner")
_TASKS = ("store", "pour", "shake")


def job_key(row_or_job: Any) -> tuple[str, int, str, int]:
    """``(object, seed, task, camera pairs)`` of a row (dict) or a job: what makes a job unique."""
    if isinstance(row_or_job, dict):
        r = row_or_job
        return (r["object"], int(r["seed"]), r.get("task") or "", int(r.get("pairs") or 0))
    j = row_or_job
    return (j.obj.name, int(j.seed), getattr(j, "task", ""), int(getattr(j, "pairs", 0)))


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of ``rows.jsonl``; a last line cut short by a kill is dropped."""
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            logger.warning("dropping a truncated row of %s (the run was killed mid-write)", path)
    return rows


def _manifest(kind: str, sets: Sequence[str], tasks: Sequence[str], seeds: int, pairs: int,
              noise: Any, conditions: Conditions) -> dict[str, Any]:  # fmt: skip
    import dataclasses

    import gxprob

    return {
        "kind": kind, "objects": list(sets), "tasks": list(tasks) if kind == "planner" else [],
        "seeds": int(seeds), "pairs": int(pairs) if kind == "decomposition" else None,
        "noise": None if noise is None else {"position_m": noise.position,
                                             "rotation_rad": noise.rotation},
        "conditions": dataclasses.asdict(conditions), "version": gxprob.__version__,
    }  # fmt: skip


def _jobs(kind: str, objects: Sequence[EvalObject], tasks: Sequence[str], seeds: int,
          pairs: int, noise: Any, conditions: Conditions) -> list[Any]:  # fmt: skip
    ready = [o for o in objects if not o.skip]
    if kind == "decomposition":
        return [
            DecompositionJob(o, s, pairs, noise, conditions) for o in ready for s in range(seeds)
        ]
    return [
        PlannerJob(o, t, s, noise, conditions) for o in ready for t in tasks for s in range(seeds)
    ]


def _novel_only(objects: Sequence[EvalObject]) -> list[EvalObject]:
    """The decomposition's objects, its training objects marked skipped (Table 2 is on novel
    objects only)."""
    from gxprob.decomposition.campaign.objects import TRAIN_YCB
    from gxprob.decomposition.model import DecompositionModel

    trained = set(DecompositionModel.default().info.get("objects", ())) | set(TRAIN_YCB)
    why = "a training object of the shipped decomposition model: Table 2 is on novel objects"
    return [
        EvalObject(o.name, o.source, None, why) if o.name in trained and not o.skip else o
        for o in objects
    ]


def _check(kind: str, objects: Any, tasks: Sequence[str], seeds: int, workers: int,
           pairs: int, timeout: float | None) -> None:  # fmt: skip
    if kind not in KINDS:
        raise ValidationError(f"evaluate needs a kind of {KINDS}, got {kind!r}")
    if isinstance(objects, str) or not all(isinstance(o, str) for o in objects) or not objects:
        raise ValidationError(
            f"objects must be a list of object-set names (e.g. ['pack']), got {objects!r}"
        )
    unknown = sorted(set(tasks) - set(_TASKS))
    if kind == "planner" and (unknown or not tasks or len(set(tasks)) != len(tasks)):
        raise ValidationError(
            f"tasks must be a non-empty subset of {_TASKS}, each once, got {list(tasks)}"
        )
    if timeout is not None and not (isinstance(timeout, int | float) and timeout > 0):
        raise ValidationError(f"timeout must be a positive number of seconds, got {timeout!r}")
    for name, value in (("seeds", seeds), ("workers", workers), ("pairs", pairs)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValidationError(f"{name} must be a positive integer, got {value!r}")


def _default_conditions() -> dict[str, Any]:
    """A run written before the conditions were recorded ran with the default ones."""
    import dataclasses

    return dataclasses.asdict(Conditions())


def _open_folder(out: Path, manifest: dict[str, Any], restart: bool) -> list[dict[str, Any]]:
    """The rows already done in ``out`` (none on a new folder); writes ``run.json``."""
    out.mkdir(parents=True, exist_ok=True)
    stored = out / "run.json"
    rows_path = out / "rows.jsonl"
    if stored.is_file() and not restart:
        try:
            old = json.loads(stored.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValidationError(
                f"{stored} is not a run's settings ({exc}); pass another --out, or --restart"
            ) from None
        if not isinstance(old, dict):
            raise ValidationError(f"{stored} is not a run's settings; pass another --out")
        mine = {k: v for k, v in old.items() if k != "date"}
        mine.setdefault("conditions", _default_conditions())
        if mine != manifest:
            raise ValidationError(
                f"{out} holds an evaluation with other settings ({mine}); pass another --out, "
                "or restart=True (--restart) to discard it"
            )
        return read_rows(rows_path)
    rows_path.unlink(missing_ok=True)
    stamped = {**manifest, "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
    stored.write_text(json.dumps(stamped, indent=1) + "\n")
    return []


def evaluate(
    kind: str,
    objects: Sequence[str],
    out: str | os.PathLike[str],
    *,
    tasks: Sequence[str] = _TASKS,
    seeds: int = 1,
    pairs: int = 2,
    workers: int = 1,
    backend: str = "process",
    noise: Any = "default",
    conditions: Conditions | None = None,
    restart: bool = False,
    figures: bool = True,
    on_row: Callable[[dict[str, Any], int, int], None] | None = None,
    timeout: float | None = 600.0,
) -> tuple[Summary, list[dict[str, Any]]]:
    """Evaluate the decomposition or the task planner on object sets; resumable.

    Parameters
    ----------
    kind : {"decomposition", "planner"}
    objects : sequence of str
        Object sets (:mod:`gxprob.evaluation.objects`): ``pack``, ``holdout``, ``ycb[:NAMES]``,
        ``procedural:A-B``, ``folder:PATH``. A bad set or file is reported as skipped.
    out : path
        The run's folder (module docstring).
    tasks : sequence of str
        The planner's tasks (store, pour, shake).
    seeds : int
        Seeds ``0 .. seeds - 1`` per object (and task): the scene's noise, the object's yaw (none
        at seed 0), the planner and the execution noise.
    pairs : int
        The decomposition's camera pairs (1: the paper's two cameras, 2: four).
    workers, backend : int, {"process", "ray", "local"}
        As :func:`gxprob.sim.run_trials`.
    noise : GraspNoise, None or "default"
        Execution noise of the trials; ``"default"``: 3 mm, 5 degrees.
    conditions : Conditions, optional
        Depth noise and camera elevation (:class:`~gxprob.evaluation.jobs.Conditions`; the
        defaults by default).
    restart : bool
        Discard a run of other settings in ``out`` instead of refusing it.
    figures : bool
        Write the PNG figures.
    on_row : callable, optional
        ``on_row(row, done, total)`` after each finished job (a progress bar).
    timeout : float, optional
        Longest a job may run (s) before its worker is killed and it becomes an error row.

    Returns
    -------
    (Summary, list of dict)
        The summary and every row (the skipped objects' included).
    """
    from gxprob.sim.campaign import run_jobs
    from gxprob.sim.config import GraspNoise

    _check(kind, objects, tasks, seeds, workers, pairs, timeout)
    if isinstance(noise, str) and noise == "default":
        noise = GraspNoise()
    if noise is not None and not isinstance(noise, GraspNoise):
        raise ValidationError(f"noise must be a GraspNoise, None or 'default', got {noise!r}")
    conditions = Conditions() if conditions is None else conditions
    if not isinstance(conditions, Conditions):
        raise ValidationError(f"conditions must be a Conditions, got {conditions!r}")
    folder = Path(out)
    manifest = _manifest(kind, objects, tasks, seeds, pairs, noise, conditions)
    previous = _open_folder(folder, manifest, restart)
    listed = resolve(list(objects))
    if kind == "decomposition":
        listed = _novel_only(listed)
    jobs = _jobs(kind, listed, tasks, seeds, pairs, noise, conditions)
    wanted = {job_key(j) for j in jobs}
    previous = [r for r in previous if job_key(r) in wanted]  # objects still in the sets only
    done_keys = {job_key(r) for r in previous}
    todo = [j for j in jobs if job_key(j) not in done_keys]
    rows = list(previous)
    logger.info("%s: %d jobs, %d done before, %d to run", kind, len(jobs), len(jobs) - len(todo),
                len(todo))  # fmt: skip
    with (folder / "rows.jsonl").open("a") as sink:

        def done(_: int, row: dict[str, Any]) -> None:
            sink.write(json.dumps(row) + "\n")
            sink.flush()
            os.fsync(sink.fileno())
            rows.append(row)
            if on_row is not None:
                on_row(row, len(rows), len(jobs))

        run_jobs(todo, done, backend=backend, workers=min(workers, max(1, len(todo))),
                 timeout=timeout)  # fmt: skip
    skipped = [skipped_row(kind, o, o.skip) for o in listed if o.skip]
    order = {job_key(j): i for i, j in enumerate(jobs)}
    rows.sort(key=lambda r: order.get(job_key(r), len(order)))
    summary = write_report(rows + skipped, {**manifest, "date": _date(folder)}, folder,
                           figures=figures)  # fmt: skip
    return summary, rows + skipped


def _date(folder: Path) -> str:
    return str(json.loads((folder / "run.json").read_text()).get("date", ""))
