"""``kb.plan`` on views captured by the simulated camera (issue 15, item 1), beside the code as it
stood before issue 15 (commit 5943d35), measured in the same run.

The views: the 4 paper2014 pack objects and the 8 YCB evaluation objects of the execution test
(``gxprob.sim.ycb.PLANNER_EVALUATION``), each turned to 3 yaws (0, 0.8 and 1.6 rad on top of its
resting orientation), captured by the simulated Kinect (scene seed 1, the shelf in the scene for
store) and planned for store, pour and shake: 108 queries, ``kb.plan(obj, task, k=3, seed=0)`` in
a knowledge base holding the pack. Without ``$GXPROB_SHARED/datasets/ycb`` (``../shared`` beside
the checkout) the YCB objects are left out, with a warning. ``GXPROB_BENCH_QUICK=1`` plans each
object once (its first yaw, one task in turn: 12 queries).

Each measurement is its own process (``_plan_real_worker.py``), run with the checkout under test
first on ``PYTHONPATH``: the current one, and the baseline, a copy of commit 5943d35's ``gxprob``
and ``kb`` made with ``git archive`` under ``$GXPROB_CACHE/bench`` (``~/.cache/gxprob/bench``)
on the first run. The thread variables (``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``,
``OPENBLAS_NUM_THREADS``, ``GXPROB_THREADS``) are removed from their environment, so that each
runs with its own default threads. The views are captured once by the current code and both read
the same file. ``GXPROB_BENCH_BASELINE=<commit>`` takes another commit as the baseline (session 9
compared its planner with the commit before it so). A process observes every view (not timed), plans once to warm up and times each
plan. Every process starts in a session of its own (``start_new_session``), as separate programs
do: Linux's autogroup scheduler shares the CPU fairly between sessions, so processes of one
session beside another session's load would share that session's part of the machine. The baseline's run stops starting queries after 150 s (60 s quick), so that a loaded
machine cannot make it run for half an hour; its figures are then over the queries it finished,
which the row's baseline name says.

- ``bench_plan_real_views``: the median, 95th percentile and maximum of the per-query time (ms),
  the median of the per-query ratio current / baseline, and the peak RSS (MB,
  ``resource.getrusage``: the whole process, imports, knowledge base and view included) of a
  fresh process that plans once, for the query that took longest in the current run; both memory
  processes run with ``OMP_NUM_THREADS=1``, because what is measured there is the plan's memory,
  not its threads.
- ``bench_plan_real_concurrent``: on the 12 queries of the quick set, the time per plan of two
  plan processes at once (started together after their warm-up; only the queries that ended
  while the other process was still planning count) over one alone, and of one beside a busy
  trial worker (a process running PyBullet lift-and-hold trials of a box) over one alone; for the
  current code and the baseline (its runs stop after 30 s each). A calibration row runs the same
  protocol on a one-thread pure-Python loop: the ratio the machine itself gives one thread at the
  time of the run (1.0 on an idle 2-core machine; more when other sessions load it).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["baseline_checkout", "bench_plan_real_concurrent", "bench_plan_real_views", "views"]

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
WORKER = HERE / "_plan_real_worker.py"
BASELINE_ENV = "GXPROB_BENCH_BASELINE"
BASELINE_COMMIT = os.environ.get(BASELINE_ENV, "").strip() or "5943d35"
"""The baseline's commit: 5943d35 (before issue 15), or any commit given in ``$GXPROB_BENCH_BASELINE``
(the ratio of a change to the code before it, in the same run)."""
BASELINE = (
    f"before issue 15 ({BASELINE_COMMIT})"
    if BASELINE_COMMIT == "5943d35"
    else f"commit {BASELINE_COMMIT}"
)
QUICK_ENV = "GXPROB_BENCH_QUICK"
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "GXPROB_THREADS")
DEADLINES = {"full": 150.0, "quick": 60.0, "concurrent": 30.0}
"""Seconds after which the baseline's timing process starts no more queries."""
GRACE = 300.0
"""Seconds a timing process may run past its deadline (set-up, the query in flight) before it is
stopped; its rows so far count."""
TASKS = ("store", "pour", "shake")
SPIN_ROUNDS = 24
"""Rounds of the calibration loop (about 0.2 s each on a free core)."""

_log = logging.getLogger(__name__)


def _quick() -> bool:
    return os.environ.get(QUICK_ENV, "").strip().lower() in ("1", "true", "yes")


def _cache() -> Path:
    root = os.environ.get("GXPROB_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "gxprob") / "bench"


def _git(*args: str) -> str:
    out = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"git {' '.join(args)} failed in {ROOT}: {out.stderr.strip()}")
    return out.stdout.strip()


def baseline_checkout(commit: str = BASELINE_COMMIT) -> Path:
    """A folder holding ``gxprob`` and ``kb`` of ``commit`` (made once with ``git archive``)."""
    full = _git("rev-parse", f"{commit}^{{commit}}")
    folder = _cache() / f"baseline-{full[:12]}"
    if (folder / ".complete").is_file():
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", full, "gxprob", "kb"],
        capture_output=True,
        check=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    (folder / ".complete").write_text(full + "\n")
    return folder


def _env(checkout: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    env["PYTHONPATH"] = str(checkout)
    env.update(extra)
    return env


def _ycb_present() -> bool:
    shared = Path(os.environ.get("GXPROB_SHARED", ROOT.parent / "shared"))
    present = (shared / "datasets" / "ycb").is_dir()
    if not present:
        _log.warning(
            "bench_plan_real: no YCB objects at %s (set GXPROB_SHARED): the pack objects only",
            shared / "datasets" / "ycb",
        )
    return present


def views(which: str) -> tuple[Path, list[dict[str, Any]]]:
    """The views of the ``full`` or ``quick`` set (captured by the current code on first use,
    cached by commit and worker) and their queries."""
    ycb = _ycb_present()
    key = hashlib.sha256(
        WORKER.read_bytes()
        + _git("rev-parse", "HEAD^{tree}").encode()
        + _git("status", "--porcelain", "gxprob").encode()
        + f"{which} {ycb}".encode()
    ).hexdigest()[:12]
    path = _cache() / f"plan_real_{which}_{key}.npz"
    if not path.is_file() or not path.with_suffix(".json").is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(
            [sys.executable, str(WORKER), "capture", str(path), which],
            env=_env(ROOT),
            capture_output=True,
            check=True,
            start_new_session=True,
        )
    return path, json.loads(path.with_suffix(".json").read_text())


def _start(checkout: Path, views: Path | None, out: Path, args: list[str], **env: str) -> Any:
    """A timing process (``time``; ``spin`` when ``views`` is None), in a session of its own."""
    head = ["time", str(views)] if views is not None else ["spin"]
    cmd = [sys.executable, str(WORKER), *head, str(out), *args]
    err = out.with_suffix(".err").open("w")
    return subprocess.Popen(
        cmd, env=_env(checkout, **env), stdout=err, stderr=err, start_new_session=True
    )


def _finish(proc: Any, out: Path, timeout: float | None) -> dict[str, Any]:
    """Wait for a timing process (stopping it after ``timeout`` s) and read its lines."""
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    lines = [json.loads(x) for x in out.read_text().splitlines()] if out.is_file() else []
    rows = [x for x in lines if "index" in x]
    if not rows:
        raise RuntimeError(f"{out.name}: no query timed\n{out.with_suffix('.err').read_text()}")
    tail = [x for x in lines if "peak_rss_mb" in x]
    return {
        "head": lines[0],
        "rows": rows,
        "peak_rss_mb": tail[0]["peak_rss_mb"] if tail else None,
        "killed": proc.returncode != 0,
    }


def _timed(
    checkout: Path,
    path: Path | None,
    tmp: Path,
    label: str,
    indices: list[int],
    deadline: float | None,
) -> dict[str, Any]:
    args = [str(i) for i in indices] + ([f"deadline={deadline}"] if deadline else [])
    proc = _start(checkout, path, tmp / f"{label}.jsonl", args)
    return _finish(proc, tmp / f"{label}.jsonl", None if deadline is None else deadline + GRACE)


def _ms(run: dict[str, Any]) -> dict[int, float]:
    return {r["index"]: 1e3 * r["seconds"] for r in run["rows"]}


def _summary(run: dict[str, Any]) -> dict[str, float]:
    t = np.array(list(_ms(run).values()))
    return {
        "median": float(np.median(t)),
        "p95": float(np.percentile(t, 95)),
        "max": float(t.max()),
    }


def _memory(checkout: Path, path: Path, index: int, tmp: Path, label: str) -> dict[str, Any]:
    out = tmp / f"memory-{label}.json"
    subprocess.run(
        [sys.executable, str(WORKER), "memory", str(path), str(out), str(index)],
        env=_env(checkout, OMP_NUM_THREADS="1"),
        capture_output=True,
        check=True,
        timeout=900,
        start_new_session=True,
    )
    return json.loads(out.read_text())


def _details(run: dict[str, Any]) -> dict[str, Any]:
    return {
        "gxprob": run["head"]["gxprob"],
        "threads": run["head"]["threads"],
        "load_before": run["head"]["load"],
        "peak_rss_mb": run["peak_rss_mb"],
        "killed_at_time_out": run["killed"],
        "no_plan": sorted({f"{r['object']} {r['task']}" for r in run["rows"] if r["error"]}),
        "ms": {str(i): round(t, 1) for i, t in _ms(run).items()},
    }


def _time_rows(
    current: dict[str, Any], base: dict[str, Any], n: int, where: str
) -> list[dict[str, Any]]:
    cur, old = _summary(current), _summary(base)
    of = f"{len(base['rows'])} of {n} queries" if len(base["rows"]) < n else f"{n} queries"
    details = {"current": _details(current), "baseline": _details(base)}
    rows = []
    for key, label, target in (("median", "median", 150.0), ("p95", "95th pct", 500.0)):
        rows.append(
            {
                "name": f"kb.plan on real views ({where}), {label}",
                "value": cur[key],
                "unit": "ms",
                "baseline_name": f"{BASELINE}, {of}",
                "baseline_value": old[key],
                "target": f"<= {target:.0f} ms on 2 cores",
                "target_value": target,
            }
        )
    rows.append(
        {
            **rows[0],
            "name": f"kb.plan on real views ({where}), maximum",
            "value": cur["max"],
            "baseline_value": old["max"],
            "target": "<= 2 s on 2 cores",
            "target_value": 2000.0,
            "details": details,
        }
    )
    a, b = _ms(current), _ms(base)
    common = sorted(set(a) & set(b))
    rows.append(
        {
            "name": f"kb.plan per-query time, current / {BASELINE_COMMIT} (median ratio)",
            "value": float(np.median([a[i] / b[i] for i in common])),
            "unit": "x",
            "baseline_name": None,
            "baseline_value": None,
            "target": f"< 1 ({len(common)} common queries)",
            "target_value": 1.0,
        }
    )
    return rows


def bench_plan_real_views() -> list[dict[str, Any]]:
    """Per-query ``kb.plan`` time (median, p95, max) and one plan's peak memory, current code
    against commit 5943d35 in the same run."""
    which = "quick" if _quick() else "full"
    path, meta = views(which)
    base = baseline_checkout()
    where = f"{len(meta)} queries, {len({q['object'] for q in meta})} objects"
    with tempfile.TemporaryDirectory(prefix="gxprob-plan-real-") as tmp:
        t = Path(tmp)
        current = _timed(ROOT, path, t, "current", [], 2 * DEADLINES["full"])
        old = _timed(base, path, t, "baseline", [], DEADLINES[which])
        rows = _time_rows(current, old, len(meta), where)
        slowest = max(_ms(current).items(), key=lambda kv: kv[1])[0]
        mem = {
            label: _memory(c, path, slowest, t, label) for label, c in (("c", ROOT), ("b", base))
        }
    q = meta[slowest]
    rows.append(
        {
            "name": f"peak RSS of a process planning once ({q['object']} {q['task']}, the slowest)",
            "value": mem["c"]["peak_rss_mb"],
            "unit": "MB",
            "baseline_name": BASELINE,
            "baseline_value": mem["b"]["peak_rss_mb"],
            "target": "< 500 MB",
            "target_value": 500.0,
            "details": mem,
        }
    )
    return rows


def concurrent_indices(meta: list[dict[str, Any]]) -> list[int]:
    """The queries of the quick set within ``meta``: each object at its first yaw, one task in
    turn."""
    objects = list(dict.fromkeys(q["object"] for q in meta))
    first = min(q["yaw"] for q in meta)
    want = {(o, TASKS[i % 3]) for i, o in enumerate(objects)}
    return [i for i, q in enumerate(meta) if q["yaw"] == first and (q["object"], q["task"]) in want]


def _two_at_once(
    checkout: Path,
    path: Path | None,
    tmp: Path,
    label: str,
    indices: list[int],
    deadline: float | None,
) -> list[dict[str, Any]]:
    """Two timing processes started together (a barrier after their warm-up); the rows of each
    that ended while the other was still planning. ``path`` None: the spin loop, ``indices`` =
    ``[n]`` its rounds."""
    barrier = tmp / f"barrier-{label}"
    barrier.mkdir()
    args = [str(i) for i in indices] + [f"barrier={barrier}", "parties=2"]
    args += [f"deadline={deadline}"] if deadline else []
    procs = [_start(checkout, path, tmp / f"{label}-{k}.jsonl", args) for k in (0, 1)]
    timeout = None if deadline is None else deadline + GRACE
    runs = [_finish(p, tmp / f"{label}-{k}.jsonl", timeout) for k, p in enumerate(procs)]
    overlap = min(max(r["ended"] for r in run["rows"]) for run in runs)
    return [r for run in runs for r in run["rows"] if r["ended"] <= overlap + 1e-3]


def _beside_busy(
    checkout: Path,
    path: Path | None,
    tmp: Path,
    label: str,
    indices: list[int],
    deadline: float | None,
) -> dict[str, Any]:
    """A timing process beside a busy PyBullet trial worker (the current code's)."""
    ready = tmp / f"busy-{label}.ready"
    cmd = [sys.executable, str(WORKER), "busy", "1800", str(ready)]
    busy = subprocess.Popen(
        cmd,
        env=_env(ROOT),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        end = time.time() + 120.0
        while not ready.is_file() and time.time() < end and busy.poll() is None:
            time.sleep(0.05)
        return _timed(checkout, path, tmp, f"{label}-busy", indices, deadline)
    finally:
        busy.terminate()
        busy.wait()


def _ratio(rows: list[dict[str, Any]], alone: dict[int, float]) -> tuple[float, float, float]:
    """(time per plan under load / alone, ms a plan under load, ms a plan alone) over the rows
    whose query was also timed alone."""
    rows = [r for r in rows if r["index"] in alone]
    loaded = sum(1e3 * r["seconds"] for r in rows)
    quiet = sum(alone[r["index"]] for r in rows)
    return loaded / quiet, loaded / len(rows), quiet / len(rows)


def _concurrent(
    checkout: Path, path: Path | None, tmp: Path, label: str, indices: list[int]
) -> Any:
    """(two at once, beside busy) as (ratio, ms loaded, ms alone), and the rows counted."""
    deadline = DEADLINES["concurrent"] if checkout != ROOT else 2 * DEADLINES["full"]
    alone = _ms(_timed(checkout, path, tmp, f"{label}-alone", indices, deadline))
    two = _two_at_once(checkout, path, tmp, label, indices, deadline)
    busy = _beside_busy(checkout, path, tmp, label, indices, deadline)["rows"]
    return _ratio(two, alone), _ratio(busy, alone), {"two": len(two), "busy": len(busy)}


def bench_plan_real_concurrent() -> list[dict[str, Any]]:
    """Two plan processes at once, and one beside a busy trial worker, against one alone: the
    time per plan as a ratio, current code and commit 5943d35."""
    path, meta = views("quick" if _quick() else "full")
    indices = concurrent_indices(meta)
    base = baseline_checkout()
    with tempfile.TemporaryDirectory(prefix="gxprob-plan-real-") as tmp:
        t = Path(tmp)
        spin = _concurrent(ROOT, None, t, "spin", [SPIN_ROUNDS])
        cur = _concurrent(ROOT, path, t, "current", indices)
        old = _concurrent(base, path, t, "baseline", indices)
    rows = []
    for k, what in ((0, "two plan processes at once"), (1, "a plan beside a busy trial worker")):
        rows.append(
            {
                "name": f"{what}: time per plan / alone ({len(indices)} queries)",
                "value": cur[k][0],
                "unit": "x",
                "baseline_name": BASELINE,
                "baseline_value": old[k][0],
                "target": "<= 1.3 x one alone",
                "target_value": 1.3,
                "details": {
                    "machine_ratio_one_thread_loop": spin[k][0],
                    "current_ms_loaded_alone": cur[k][1:],
                    "baseline_ms_loaded_alone": old[k][1:],
                    "queries_counted": {"current": cur[2], "baseline": old[2]},
                },
            }
        )
    rows.append(
        {
            "name": "calibration: a one-thread Python loop, two at once / alone (the machine's own)",
            "value": spin[0][0],
            "unit": "x",
            "baseline_name": None,
            "baseline_value": None,
            "target": f"- (beside a busy trial worker: {spin[1][0]:.2f} x)",
        }
    )
    return rows
