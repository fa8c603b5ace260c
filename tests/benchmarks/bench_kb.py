"""Benchmarks of the foundation issue: observe, teach and affords.

- ``observe`` on 5k, 20k and 100k-point scene clouds (a table plane and the object), with
  segmentation and normal estimation included; target 30 ms at 20k. Baseline: open3d normal
  estimation alone on the same raw cloud (what observe would cost without its voxel grid).
- ``teach`` and ``affords`` with 10, 1,000 and 10,000 demonstrations already stored (200 objects,
  up to 50 tasks); target 5 ms each, and teach flat: t(10,000) / t(10) at most 1.5. Baseline: the
  same call with 10 stored.
- ``KnowledgeBase.open`` of a SQLite file holding 10, 1,000 and 10,000 events (up to 200 objects
  observed, the rest teach events), loading the snapshots; target at 10,000 events at most a fifth
  of a full replay. Baseline: the same open replaying the whole log (``open(replay=True)``, what
  every open did before the snapshot head), measured on the same file in the same run.
- Issue 18's scale (100k events, cached files): ``open(replay=True)`` and ``verify()``
  (:func:`bench_open_scale`), and the open from the snapshots in a fresh process, imports included
  (:func:`bench_open_scale_fresh`: ``python -m tests.benchmarks open_scale_fresh`` runs it alone,
  ``GXPROB_BENCH_BASELINE=/path/to/other/checkout`` compares with that code).
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import gxprob as gx
from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.geometry.raycast import capture, cylinder_mesh, plane_mesh
from gxprob.geometry.synthetic import Primitive, orbit_pose, primitive_view


def _time(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of ``fn`` in seconds (after one warm-up call)."""
    fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def _scene_cloud(n_points: int) -> gx.PointCloud:
    """A cylinder on a table seen by a camera whose resolution gives about ``n_points`` points."""
    scale = math.sqrt(n_points / 40_000.0)  # a 640 x 480 view of this scene holds about 40k points
    w, h = max(32, int(640 * scale)), max(24, int(480 * scale))
    intr = Intrinsics.from_fov(w, h, 45.6)
    pose = orbit_pose((0.0, 0.0, 0.07), 0.9, math.radians(35.0), 0.0)
    meshes = [cylinder_mesh(0.035, 0.14), plane_mesh((0.6, 0.6))]
    cloud = capture(meshes, intr, pose, DepthNoise(), seed=0)
    rng = np.random.default_rng(0)
    idx = rng.choice(len(cloud), size=min(n_points, len(cloud)), replace=False)
    return cloud.select(np.sort(idx))


def bench_observe() -> list[dict[str, object]]:
    rows = []
    kb = gx.KnowledgeBase.open(":memory:")
    for n in (5_000, 20_000, 100_000):
        cloud = _scene_cloud(n)
        t = _time(lambda cloud=cloud: kb.observe(cloud, "bench object", segment=True), repeat=7)
        base = _time(lambda cloud=cloud: cloud.estimate_normals(), repeat=3)
        rows.append(
            {
                "name": f"observe, {len(cloud) // 1000}k-point scene (segment + normals + attributes)",
                "value": t * 1e3,
                "unit": "ms",
                "baseline_name": "open3d normals on the raw cloud",
                "baseline_value": base * 1e3,
                "target": "30 ms at 20k" if n == 20_000 else "",
                "target_value": 30.0 if n == 20_000 else None,
            }
        )
    kb.close()
    return rows


def _populated(path: Path, n_demos: int, n_objects: int = 200) -> gx.KnowledgeBase:
    kb = gx.KnowledgeBase.open(path)
    views = [
        primitive_view(Primitive.cylinder((0.05 + 0.0002 * i) / 2, 0.10 + 0.0005 * i), seed=i)
        for i in range(8)
    ]
    for i in range(n_objects):
        kb.observe(views[i % len(views)], f"object {i}")
    rng = np.random.default_rng(0)
    n_tasks = max(1, math.ceil(n_demos / n_objects))
    for k in range(n_demos):
        task, obj = f"task {k // n_objects}", f"object {k % n_objects}"
        if rng.random() < 0.7:
            kb.teach(gx.Demonstration(task=task, object=obj, grasp=float(rng.uniform(0.1, 0.9))))
        else:
            kb.teach(gx.Demonstration(task=task, object=obj, afforded=False))
    assert n_tasks == len(kb.tasks())
    return kb


def bench_teach_and_affords() -> list[dict[str, object]]:
    sizes = (10, 1_000, 10_000)
    teach, affords = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            kb = _populated(Path(tmp) / f"kb{n}.sqlite", n)
            rng = np.random.default_rng(1)
            counter = iter(range(10**9))

            def one_teach(kb=kb, rng=rng, counter=counter) -> None:
                i = next(counter)
                kb.teach(
                    gx.Demonstration(
                        task="task 0",
                        object=f"object {i % 200}",
                        grasp=float(rng.uniform(0.1, 0.9)),
                    )
                )

            teach[n] = _time(one_teach, repeat=50)
            affords[n] = _time(lambda kb=kb: kb.affords("object 3", "task 0"), repeat=50)
            kb.close()
    rows = []
    for n in sizes:
        rows.append(
            {
                "name": f"teach, {n} demonstrations stored",
                "value": teach[n] * 1e3,
                "unit": "ms",
                "baseline_name": "teach, 10 stored",
                "baseline_value": teach[10] * 1e3,
                "target": "5 ms; 10,000 / 10 <= 1.5" if n == 10_000 else "5 ms",
                "met": teach[n] * 1e3 <= 5.0 and (n != 10_000 or teach[n] / teach[10] <= 1.5),
            }
        )
    for n in sizes:
        rows.append(
            {
                "name": f"affords, {n} demonstrations stored",
                "value": affords[n] * 1e3,
                "unit": "ms",
                "baseline_name": "affords, 10 stored",
                "baseline_value": affords[10] * 1e3,
                "target": "5 ms",
                "target_value": 5.0,
            }
        )
    return rows


def bench_open() -> list[dict[str, object]]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (10, 1_000, 10_000):
            path = Path(tmp) / f"open{n}.sqlite"
            n_objects = min(200, n // 2)
            with _populated(path, n - n_objects, n_objects) as kb:
                assert kb.history(limit=1)[0].id == n
            fast = _time(lambda path=path: gx.KnowledgeBase.open(path).close(), repeat=7)
            full = _time(
                lambda path=path: gx.KnowledgeBase.open(path, replay=True).close(), repeat=3
            )
            with gx.KnowledgeBase.open(path) as a, gx.KnowledgeBase.open(path, replay=True) as b:
                assert a.verify() == [] and a._state.head == b._state.head == n
            rows.append(
                {
                    "name": f"open, {n} events (from the snapshots)",
                    "value": fast * 1e3,
                    "unit": "ms",
                    "baseline_name": "open replaying the whole log",
                    "baseline_value": full * 1e3,
                    "target": "at most 0.2 of the full replay" if n == 10_000 else "",
                    "met": fast <= 0.2 * full if n == 10_000 else None,
                }
            )
    return rows


def bench_synchronous() -> list[dict[str, object]]:
    """``teach`` throughput on a SQLite file with ``synchronous="full"`` (an fsync of the WAL per
    commit: durable against power loss) against the default ``"normal"``, in the same run."""
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("normal", "full"):
            path = Path(tmp) / f"sync_{mode}.sqlite"
            with _populated(path, 10, n_objects=10):
                pass
            with gx.KnowledgeBase.open(path, synchronous=mode) as kb:
                rng = np.random.default_rng(2)
                n = 100
                t0 = time.perf_counter()
                for i in range(n):
                    grasp = float(rng.uniform(0.1, 0.9))
                    kb.teach(
                        gx.Demonstration(task="task 0", object=f"object {i % 10}", grasp=grasp)
                    )
                rates[mode] = n / (time.perf_counter() - t0)
    return [
        {
            "name": 'teach on a SQLite file, synchronous="full"',
            "value": rates["full"],
            "unit": "ops/s",
            "higher_is_better": True,
            "baseline_name": 'synchronous="normal" (the default)',
            "baseline_value": rates["normal"],
            "target": "measured (issue 18: offer FULL with its cost)",
        }
    ]


#: issue 18's figures before the work on its Scale section (session 8, same 2-core box at a load
#: average of 8-15): the baseline of each scale row, in seconds, at 100k and 10k events
SCALE_BEFORE = {
    100_000: {"replay": 42.9, "verify": 47.7, "fresh": 4.6},
    10_000: {"replay": 2.9, "verify": 2.8, "fresh": 4.3},
}


def _scale_file(n: int) -> Path:
    """A knowledge base of ``n`` events (200 objects observed, the rest teach events), built once
    through the API and cached (``GXPROB_BENCH_CACHE``, default the temporary directory): 100k
    events take about 9 minutes to build on a busy 2-core box."""
    import os

    cache = Path(os.environ.get("GXPROB_BENCH_CACHE", tempfile.gettempdir()))
    path = cache / f"gxprob-bench-scale-{n}.sqlite"
    if path.exists():
        try:
            with gx.KnowledgeBase.open(path, read_only=True, check=False) as kb:
                if kb.history(limit=1)[0].id == n:
                    return path
        except (gx.errors.GxprobError, IndexError):
            pass
    partial = cache / f"gxprob-bench-scale-{n}.{os.getpid()}.partial"
    with _populated(partial, n - 200, 200) as kb:
        assert kb.history(limit=1)[0].id == n
    partial.replace(path)
    return path


#: how many new processes each fresh-open figure is the median of
FRESH_RUNS = 7


def _fresh_env(code: Path, cache: Path | None) -> dict[str, str]:
    """The environment of a fresh process importing gxprob from ``code``: with ``cache``, Python's
    bytecode is written to and read from that folder (as an installed package, whose bytecode pip
    compiled at install); None keeps this environment as it is (``PYTHONDONTWRITEBYTECODE=1``
    here: gxprob's sources are compiled at every start)."""
    import os

    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(code))
    if cache is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(cache)
    return env


def _fresh_opens(
    path: Path, variants: dict[str, tuple[Path, bool]], cache: Path | None, runs: int
) -> dict[str, tuple[float, float]]:
    """Median wall time of ``import gxprob`` plus an open from the snapshots (and its close),
    and median CPU time of the whole process (the interpreter's start included, what a loaded
    box inflates less), over ``runs`` new Python processes per variant, the variants taking
    turns (after one warm-up each). A variant is ``(code folder, lazy)``: ``lazy=False`` reads
    every task's demonstrations at open (``KnowledgeBase._lazy_tasks = False``; older code has
    no such switch and ignores it)."""
    import resource
    import subprocess
    import sys

    def one(code: Path, lazy: bool) -> tuple[float, float]:
        script = (
            "import time; t0 = time.perf_counter(); import gxprob as gx; "
            f"gx.KnowledgeBase._lazy_tasks = {lazy}; "
            f"gx.KnowledgeBase.open({str(path)!r}).close(); print(time.perf_counter() - t0)"
        )
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        out = subprocess.run(
            [sys.executable, "-c", script],
            env=_fresh_env(code, cache),
            cwd=path.parent,  # not a checkout: "" on sys.path must not shadow PYTHONPATH
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
        return float(out), cpu

    for code, lazy in variants.values():
        one(code, lazy)  # warm-up: the page cache, and the bytecode cache when there is one
    samples: dict[str, list[tuple[float, float]]] = {k: [] for k in variants}
    for _ in range(runs):
        for key, (code, lazy) in variants.items():
            samples[key].append(one(code, lazy))
    return {
        key: (statistics.median(w for w, _ in got), statistics.median(c for _, c in got))
        for key, got in samples.items()
    }


def bench_open_scale() -> list[dict[str, object]]:
    """Issue 18's scale targets: ``open(replay=True)`` and ``verify()`` at most 10 s each at 100k
    events (``GXPROB_BENCH_SCALE_EVENTS`` sets another size). Baselines: the figures before the
    work (:data:`SCALE_BEFORE`; the same run against the older code is in docs/architecture.md,
    "Replay and open at scale"). The fresh-process open is :func:`bench_open_scale_fresh`."""
    import os
    import shutil

    size = int(os.environ.get("GXPROB_BENCH_SCALE_EVENTS", "100000"))
    before = SCALE_BEFORE.get(size, {})
    base = "before issue 18's Scale work (session 8)"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"scale{size}.sqlite"
        shutil.copyfile(_scale_file(size), path)
        t0 = time.perf_counter()
        with gx.KnowledgeBase.open(path, replay=True) as kb:
            replay = time.perf_counter() - t0
            t0 = time.perf_counter()
            assert kb.verify() == []
            verify = time.perf_counter() - t0
    rows = []
    for what, value in (("open(replay=True)", replay), ("verify()", verify)):
        key = "replay" if what.startswith("open") else "verify"
        rows.append(
            {"name": f"{what}, {size} events", "value": value, "unit": "s",
             "baseline_name": base if key in before else None,
             "baseline_value": before.get(key), "target": "10 s",
             "target_value": 10.0 if size >= 100_000 else None}
        )  # fmt: skip
    return rows


def bench_open_scale_fresh() -> list[dict[str, object]]:
    """Issue 18: an open from the snapshots in a fresh process, imports included, under 1 s at
    100k events (``GXPROB_BENCH_SCALE_EVENTS``) and at 10k: the median of :data:`FRESH_RUNS`
    processes, with the bytecode cached as in an installed package (at 100k also CPU time, and
    the wall time with this environment as it is).

    Baseline, in the same run on the same file: the eager open of the same code (every task's
    demonstrations read at open, what every open did before session 9), or, with
    ``GXPROB_BENCH_BASELINE=<folder of another checkout>`` (e.g. the main checkout before the
    change), that code's default open."""
    import os
    import shutil

    here = Path(__file__).resolve().parents[2]
    other = os.environ.get("GXPROB_BENCH_BASELINE")
    baseline = (Path(other), True) if other else (here, False)
    base_name = f"gxprob in {other}" if other else "the eager open (every task read at open)"
    n = int(os.environ.get("GXPROB_BENCH_SCALE_EVENTS", "100000"))
    variants = {"new": (here, True), "base": baseline}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in sorted({n, 10_000}, reverse=True):
            path = Path(tmp) / f"scale{size}.sqlite"
            shutil.copyfile(_scale_file(size), path)
            cached = _fresh_opens(path, variants, Path(tmp) / "pycache", FRESH_RUNS)
            found = [("wall", "s", cached, "")]
            if size == n:
                found.append(("CPU", "s CPU", cached, ""))
                if os.environ.get("PYTHONDONTWRITEBYTECODE"):
                    as_is = _fresh_opens(path, variants, None, FRESH_RUNS)
                    found.append(("wall", "s", as_is, ", no bytecode cache"))
            for kind, unit, got, note in found:
                i = 0 if kind == "wall" else 1
                rows.append(
                    {"name": f"open from the snapshots in a fresh process, {size} events "
                             f"({kind}{note})",
                     "value": got["new"][i], "unit": unit.split()[0],
                     "baseline_name": base_name, "baseline_value": got["base"][i],
                     "target": "1 s" if kind == "wall" and not note else "(reported)",
                     "target_value": 1.0 if kind == "wall" and not note else None}
                )  # fmt: skip
    return rows


_WRITER = """
import sys
import gxprob as gx
w, n, path = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
with gx.KnowledgeBase.open(path) as kb:
    print("ready", flush=True)
    sys.stdin.readline()
    for i in range(n):
        grasp = 0.1 + 0.08 * ((7 * i + w) % 10)
        kb.teach(gx.Demonstration(task=f"task {w}", object=f"object {i % 8}", grasp=grasp))
"""


def _writers(path: Path, n_writers: int, n_teach: int) -> float:
    """Teach/s of ``n_writers`` processes teaching ``n_teach`` each into ``path`` at once (timed
    from the moment all have opened the file)."""
    import subprocess
    import sys

    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _WRITER, str(w), str(n_teach), str(path)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for w in range(n_writers)
    ]
    for p in procs:
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
    t0 = time.perf_counter()
    for p in procs:
        assert p.stdin is not None
        p.stdin.write("\n")
        p.stdin.flush()
    assert all(p.wait() == 0 for p in procs)
    return n_writers * n_teach / (time.perf_counter() - t0)


def bench_concurrent_writers() -> list[dict[str, object]]:
    """Issue 18: 4 processes teaching one SQLite file at once reach at least half the throughput
    of one process teaching alone (session 8 before the work: 10 against 63 teach/s, at a load
    average of 8-15)."""
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "writers.sqlite"
        with _populated(path, 10, n_objects=8):
            pass
        rates[1] = _writers(path, 1, 80)
        rates[4] = _writers(path, 4, 40)
    return [
        {
            "name": "teach, 4 processes writing one SQLite file at once (total)",
            "value": rates[4],
            "unit": "ops/s",
            "higher_is_better": True,
            "baseline_name": "one process alone",
            "baseline_value": rates[1],
            "target": "at least half the serial throughput",
            "met": rates[4] >= 0.5 * rates[1],
        }
    ]
