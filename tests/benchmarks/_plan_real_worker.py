"""The processes of ``bench_plan_real``: capture the views, time ``kb.plan`` on them, measure the
peak memory of one plan, keep a core busy with PyBullet trials.

Run as a script with the checkout under test first on ``PYTHONPATH`` (the baseline's worktree or
the current one); it uses only gxprob's public API, which both have::

    python _plan_real_worker.py capture VIEWS.npz SET
    python _plan_real_worker.py time VIEWS.npz OUT.jsonl [INDEX ...] [deadline=S] [barrier=DIR parties=N]
    python _plan_real_worker.py spin OUT.jsonl N [barrier=DIR parties=N]
    python _plan_real_worker.py memory VIEWS.npz OUT.json INDEX
    python _plan_real_worker.py serve VIEWS.npz
    python _plan_real_worker.py busy SECONDS [READY_FILE]

``SET`` is ``full`` (4 pack objects and the 8 YCB evaluation objects, at 3 yaws each, for store,
pour and shake: 108 queries) or ``quick`` (each object once, at its first yaw, for one task in
turn: 12 queries); the queries go beside the views in ``VIEWS.json``. ``time`` observes every
view into one knowledge base holding the paper2014 pack (not timed), plans once to warm up (not
counted: it reads the shipped dictionary), waits for the other processes of a concurrent run
(``barrier``) and then times ``kb.plan(obj, task, k=3, seed=0)`` on each view (or the listed
``INDEX``es), one JSON line a query: the time (s), its wall-clock interval, the error when it
raised ``ValidationError`` (no plan); the first line holds the thread counts, the last the
process's peak RSS. ``memory`` does one query
in a fresh process: the process's peak RSS after it (MB, ``resource.getrusage``; imports, the
knowledge base and the view included) and its rise above the RSS before the plan. ``serve``
observes every view and warms up as ``time`` does, prints one JSON line when ready, then plans
the view of each index it reads on stdin (one a line) and prints its wall and CPU time (s) as a
JSON line: the interleaved comparison of ``bench_plan_interleaved`` drives two of them.
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

TASKS = ("store", "pour", "shake")
YAWS = (0.0, 0.8, 1.6)
"""Turns (rad) about the vertical added to each object's resting orientation (the pack's boxes
rest turned by 0.4 rad, as in the execution test, so that two faces show)."""
SCENE_SEED = 1


def _shared() -> Path:
    root = Path(__file__).resolve().parents[2]
    return Path(os.environ.get("GXPROB_SHARED", root.parent / "shared"))


def ycb_dir() -> Path:
    """Where the YCB objects are: ``$GXPROB_SHARED/datasets/ycb`` (``../shared`` by default)."""
    return _shared() / "datasets" / "ycb"


def _objects() -> list[tuple[str, dict[str, Any] | None]]:
    """(name, pack shape or None for a YCB object) of the 4 pack and 8 YCB objects."""
    import yaml

    from gxprob.sim.ycb import PLANNER_EVALUATION

    root = Path(__file__).resolve().parents[2]
    pack = yaml.safe_load((root / "kb" / "paper2014" / "pack.yaml").read_text())
    objects: list[tuple[str, dict[str, Any] | None]] = [
        (o["name"], o["shape"]) for o in pack["objects"]
    ]
    if ycb_dir().is_dir():
        objects += [(name, None) for name in PLANNER_EVALUATION]
    return objects


def queries(which: str) -> list[tuple[str, dict[str, Any] | None, str, float]]:
    """(object, shape, task, yaw) of the ``full`` or the ``quick`` set."""
    objects = _objects()
    if which == "quick":
        return [(n, s, TASKS[i % 3], YAWS[0]) for i, (n, s) in enumerate(objects)]
    return [(n, s, t, y) for n, s in objects for y in YAWS for t in TASKS]


def _spec(name: str, shape: dict[str, Any] | None, yaw: float) -> Any:
    from gxprob import sim

    base = 0.4 if shape is not None and shape["kind"] == "box" else 0.0
    q = [0.0, 0.0, math.sin((base + yaw) / 2), math.cos((base + yaw) / 2)]
    if shape is None:
        return sim.ycb_object(ycb_dir(), name, orientation=q)
    return sim.ObjectSpec.from_shape(shape, orientation=q)


def capture(out: str, which: str) -> None:
    """Capture the views of the set with the simulated camera (scene seed 1, a shelf for store)
    and save them with their queries."""
    from gxprob import sim

    arrays: dict[str, np.ndarray] = {}
    meta = []
    for i, (name, shape, task, yaw) in enumerate(queries(which)):
        with sim.Scene(seed=SCENE_SEED, shelf=(task == "store")) as scene:
            cloud = scene.camera.capture(_spec(name, shape, yaw).add_to(scene))
        arrays[f"points{i}"] = np.asarray(cloud.points)
        arrays[f"viewpoint{i}"] = np.asarray(cloud.viewpoint, dtype=np.float64)
        meta.append({"object": name, "task": task, "yaw": yaw})
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez_compressed(out, **arrays)
    Path(out).with_suffix(".json").write_text(json.dumps(meta))


def _load(views: str) -> tuple[list[dict[str, Any]], list[Any]]:
    from gxprob import PointCloud

    data = np.load(views)
    meta = json.loads(str(data["meta"]))
    clouds = [
        PointCloud(data[f"points{i}"], viewpoint=data[f"viewpoint{i}"]) for i in range(len(meta))
    ]
    return meta, clouds


def _knowledge_base(meta: list[dict[str, Any]], clouds: list[Any], which: list[int]) -> Any:
    import gxprob as gx

    kb = gx.KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014")
    records = {}
    for i in which:
        q = meta[i]
        records[i] = kb.observe(clouds[i], name=f"sim {q['object']} {q['task']} {q['yaw']:.1f}")
    return kb, records


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan  # pragma: no cover - not Linux


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _plan(kb: Any, record: Any, task: str) -> tuple[float, str | None]:
    from gxprob.errors import ValidationError

    start = time.perf_counter()
    try:
        kb.plan(record, task, k=3, seed=0)
        error = None
    except ValidationError as exc:
        error = str(exc)[:120]
    return time.perf_counter() - start, error


def _threads() -> dict[str, Any]:
    """torch's intra-op threads and the BLAS pools' (threadpoolctl), as the plans ran."""
    import torch

    out: dict[str, Any] = {"torch": int(torch.get_num_threads())}
    try:
        from threadpoolctl import threadpool_info

        out["blas"] = sorted(
            {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}
        )
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        pass
    return out


def _wait_for(barrier: str | None, parties: int) -> None:
    """Announce this process ready in the folder ``barrier`` and wait (at most 10 min) until
    ``parties`` processes are."""
    if not barrier:
        return
    folder = Path(barrier)
    (folder / f"ready-{os.getpid()}").touch()
    end = time.time() + 600.0
    while len(list(folder.glob("ready-*"))) < parties and time.time() < end:
        time.sleep(0.02)


def time_plans(views: str, out: str, which: list[int], options: dict[str, str]) -> None:
    """Time ``kb.plan`` on each view of ``which`` (every view when empty), one JSON line a query
    in ``out``, flushed as it goes (a process stopped at its time-out leaves what it measured);
    queries stop starting ``deadline`` s after the first (none by default)."""
    import gxprob as gx

    meta, clouds = _load(views)
    which = which or list(range(len(meta)))
    kb, records = _knowledge_base(meta, clouds, which)
    _plan(kb, records[which[0]], meta[which[0]]["task"])  # warm-up: reads the dictionary
    deadline = float(options.get("deadline", "inf"))
    _wait_for(options.get("barrier"), int(options.get("parties", "1")))
    with open(out, "w") as f:
        head = {"gxprob": gx.__file__, "threads": _threads(), "load": os.getloadavg()}
        f.write(json.dumps(head) + "\n")
        start = time.perf_counter()
        for i in which:
            if time.perf_counter() - start > deadline:
                break
            began = time.time()
            seconds, error = _plan(kb, records[i], meta[i]["task"])
            row = {**meta[i], "index": i, "seconds": seconds, "error": error, "began": began}
            f.write(json.dumps({**row, "ended": time.time()}) + "\n")
            f.flush()
        f.write(json.dumps({"peak_rss_mb": _peak_mb(), "load": os.getloadavg()}) + "\n")


def spin(out: str, n: int, options: dict[str, str]) -> None:
    """Time ``n`` rounds of a fixed single-threaded pure-Python loop, in the lines of
    :func:`time_plans`: what the machine itself gives one thread (the calibration of the
    concurrent rows)."""
    _wait_for(options.get("barrier"), int(options.get("parties", "1")))
    with open(out, "w") as f:
        f.write(json.dumps({"gxprob": None, "threads": None, "load": os.getloadavg()}) + "\n")
        for i in range(n):
            began, start, total = time.time(), time.perf_counter(), 0
            for k in range(2_000_000):
                total += k * k % 7
            row = {"index": i, "seconds": time.perf_counter() - start, "error": None}
            f.write(json.dumps({**row, "began": began, "ended": time.time()}) + "\n")
            f.flush()
        f.write(json.dumps({"peak_rss_mb": _peak_mb(), "load": os.getloadavg()}) + "\n")


def memory(views: str, out: str, index: int) -> None:
    """The peak RSS of a fresh process that plans once for view ``index``."""
    meta, clouds = _load(views)
    kb, records = _knowledge_base(meta, clouds, [index])
    before = _rss_mb()
    seconds, error = _plan(kb, records[index], meta[index]["task"])
    peak = _peak_mb()
    result = {
        **meta[index],
        "index": index,
        "seconds": seconds,
        "error": error,
        "rss_before_mb": before,
        "peak_rss_mb": peak,
        "plan_rise_mb": max(0.0, peak - before),
    }
    Path(out).write_text(json.dumps(result, indent=1))


def serve(views: str) -> None:
    """Plan the views whose indices come on stdin, one JSON line of times a query on stdout."""
    import gxprob as gx

    meta, clouds = _load(views)
    kb, records = _knowledge_base(meta, clouds, list(range(len(meta))))
    _plan(kb, records[0], meta[0]["task"])  # warm-up: reads the dictionary
    print(json.dumps({"gxprob": gx.__file__, "threads": _threads()}), flush=True)
    for line in sys.stdin:
        i = int(line)
        cpu = time.process_time()
        seconds, error = _plan(kb, records[i], meta[i]["task"])
        row = {"index": i, "seconds": seconds, "cpu": time.process_time() - cpu, "error": error}
        print(json.dumps(row), flush=True)


def busy(seconds: float, ready: str | None = None) -> None:
    """Run lift-and-hold trials of a box in PyBullet for ``seconds`` (a busy trial worker),
    touching the file ``ready`` once the first trial is done."""
    from gxprob.sim.scene import Scene

    pose = np.eye(4)
    pose[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    pose[:3, 3] = (0.0, 0.0, 0.06)
    end, k = time.perf_counter() + seconds, 0
    with Scene(seed=0) as scene:
        scene.add_box((0.06, 0.06, 0.12))
        while time.perf_counter() < end:
            scene.trial(pose, seed=k)
            if k == 0 and ready:
                Path(ready).touch()
            k += 1


def main(argv: list[str]) -> int:
    warnings.simplefilter("ignore")
    mode, args = argv[0], argv[1:]
    if mode == "capture":
        capture(args[0], args[1])
    elif mode == "time":
        options = dict(a.split("=", 1) for a in args[2:] if "=" in a)
        which = [int(a) for a in args[2:] if "=" not in a]
        time_plans(args[0], args[1], which, options)
    elif mode == "spin":
        spin(args[0], int(args[1]), dict(a.split("=", 1) for a in args[2:] if "=" in a))
    elif mode == "memory":
        memory(args[0], args[1], int(args[2]))
    elif mode == "serve":
        serve(args[0])
    elif mode == "busy":
        busy(float(args[0]), args[1] if len(args) > 1 else None)
    else:
        print(__doc__, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
