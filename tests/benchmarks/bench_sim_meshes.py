"""Trial rate on the evaluation's own mesh objects (issue 16 item 4): this checkout beside the
baseline code of :data:`BASELINE_COMMIT`, in the same run.

The objects are a few YCB objects and ``procedural:0-19`` (``gxprob.evaluation.objects``), each at
the decomposition's top grasp (computed once, with this checkout's code, from the paper's camera
rig), tried at :data:`SEEDS` seeds of the default execution noise (3 mm, 5 degrees): object-major
campaigns of ``TrialJob`` values through ``run_trials``, start-up included, on the local loop, the
process pool and Ray with 1 and 2 workers. Each campaign runs in a subprocess whose ``PYTHONPATH``
puts either this checkout or a ``git archive`` copy of the baseline commit first; the baseline and
the current code alternate, so that both meet the same load (the machine is shared: only the ratio
of one run means anything). The outcomes of both are compared trial by trial.

``GXPROB_BENCH_BASELINE`` names another commit (or a folder holding a copy of gxprob) to compare
with; ``GXPROB_BENCH_MESH_CONFIGS`` limits the configurations (``local:1,process:2``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from importlib.util import find_spec
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
WORKER = Path(__file__).with_name("_mesh_trials_worker.py")
BASELINE_COMMIT = "71a8c7d17fa63dadfb46f130e57fa652bba26a46"
"""main's commit at the start of session 9 (with session 8's changes of issue 16 item 4; the
commit before them is ``13884bef71e7f164e94f77c83ee337a5dbb94878``)."""
YCB_OBJECTS = "ycb:YcbPear,YcbMustardBottle,YcbTomatoSoupCan,YcbScissors"
PROCEDURAL = "procedural:0-19"
SEEDS = (0, 1, 2, 3)
CONFIGS = (("local", 1), ("process", 1), ("process", 2), ("ray", 1), ("ray", 2))
TARGET = 1.5


def grasps(sets: tuple[str, ...] = (YCB_OBJECTS, PROCEDURAL)) -> list[dict[str, Any]]:
    """Each object's decomposition top grasp (the paper's two cameras, seed 0) for the object
    sets ``sets`` (``gxprob.evaluation.objects.resolve``); objects without a plan are left out."""
    from dataclasses import asdict

    from gxprob.decomposition.campaign.objects import capture_views
    from gxprob.decomposition.decompose import decompose
    from gxprob.decomposition.model import DecompositionModel
    from gxprob.evaluation.objects import resolve
    from gxprob.sim.jobs import SceneSpec

    model = DecompositionModel.default()
    out = []
    for obj in resolve(list(sets)):
        if obj.skip:
            continue
        spec = SceneSpec()
        scene = spec.build()
        try:
            body = obj.spec.add_to(scene)
            cloud = capture_views(scene, body, seed=0, pairs=1)
            d = decompose(cloud, model, gripper=spec.gripper, support_height=scene.support_height)
        finally:
            scene.close()
        if not d.is_empty:
            out.append(
                {
                    "name": obj.name,
                    "spec": asdict(obj.spec),
                    "pose": d.grasp.pose.tolist(),
                    "width": float(d.grasp.width),
                }
            )
    return out


def baseline(tmp: Path) -> Path | None:
    """A folder holding the baseline's gxprob package (None when git cannot give it)."""
    ref = os.environ.get("GXPROB_BENCH_BASELINE", BASELINE_COMMIT)
    if Path(ref).is_dir():
        return Path(ref)
    out = tmp / "baseline"
    out.mkdir()
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", ref, "gxprob"], capture_output=True, check=False
    )
    if archive.returncode != 0:
        return None
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive.stdout, check=True)
    return out


def campaign(code: Path, jobs: Path, backend: str, workers: int) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(code), "OMP_NUM_THREADS": "1"}
    run = subprocess.run(
        [sys.executable, str(WORKER), str(jobs), backend, str(workers)],
        capture_output=True,
        text=True,
        env=env,
        cwd=str(code),
        check=False,
    )
    if run.returncode != 0:
        raise RuntimeError(f"{backend}:{workers} on {code} failed:\n{run.stderr[-3000:]}")
    out = json.loads(run.stdout.strip().splitlines()[-1])
    if not out["gxprob"].startswith(str(code)):
        raise RuntimeError(f"the campaign imported {out['gxprob']}, not the code of {code}")
    return out


def _configs() -> list[tuple[str, int]]:
    wanted = os.environ.get("GXPROB_BENCH_MESH_CONFIGS")
    configs = list(CONFIGS)
    if wanted:
        configs = [(b, int(w)) for b, w in (c.split(":") for c in wanted.split(","))]
    return [(b, w) for b, w in configs if b != "ray" or find_spec("ray") is not None]


def differences(old: list[dict[str, Any]], new: list[dict[str, Any]]) -> tuple[int, int]:
    """(trials whose outcome (success, stage) differs, trials differing in any field)."""
    outcome = sum(
        (a["success"], a["stage"]) != (b["success"], b["stage"])
        for a, b in zip(old, new, strict=True)
    )
    return outcome, sum(a != b for a, b in zip(old, new, strict=True))


def _best(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The fastest of ``runs`` by wall time, with the least CPU time of them (s)."""
    best = dict(max(runs, key=lambda r: r["rate"]))
    best["cpu_seconds"] = min(r["cpu_seconds"] for r in runs)
    return best


def _rows(backend: str, workers: int, n: int, objects: int, new: Any, old: Any) -> list[Any]:
    outcome, fields = (0, 0) if old is None else differences(old["outcomes"], new["outcomes"])
    ratio = None if old is None else new["rate"] / old["rate"]
    label = (
        f"{backend}, {workers} worker{'s' if workers > 1 else ''}, {n} trials, {objects} objects"
    )
    ref = os.environ.get("GXPROB_BENCH_BASELINE", BASELINE_COMMIT)
    base = f"baseline {ref[:7] if not Path(ref).is_dir() else ref}"
    rows = [
        {
            "name": f"mesh trials per second ({label})",
            "value": new["rate"],
            "unit": "trials/s",
            "baseline_name": f"{base}; outcomes differing: {outcome}, any field: {fields}",
            "baseline_value": None if old is None else old["rate"],
            "target": f">= {TARGET}x the baseline, same outcomes",
            "met": None if ratio is None else bool(ratio >= TARGET and outcome == 0),
            "higher_is_better": True,
        }
    ]
    if backend != "ray":  # Ray's workers are not this process's children: their CPU is not seen
        rows.append(
            {
                "name": f"mesh trial CPU time, start-up included ({label})",
                "value": 1e3 * new["cpu_seconds"] / n,
                "unit": "ms/trial",
                "baseline_name": base,
                "baseline_value": None if old is None else 1e3 * old["cpu_seconds"] / n,
                "target": f"<= 1/{TARGET} of the baseline (less disturbed by the load than wall time)",
                "met": None if old is None else new["cpu_seconds"] * TARGET <= old["cpu_seconds"],
            }
        )
    return rows


def bench_mesh_trial_rate() -> list[dict[str, Any]]:
    """Trials/s on YCB and procedural meshes, current code against the baseline, per backend."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        jobs = Path(tmp) / "jobs.json"
        objects = grasps()
        jobs.write_text(json.dumps({"objects": objects, "seeds": list(SEEDS)}))
        base = baseline(Path(tmp))
        n = len(objects) * len(SEEDS)
        for backend, workers in _configs():
            # new, old, old, new: both meet the load of the same minutes; best of two each
            new = [campaign(ROOT, jobs, backend, workers)]
            old = None
            if base is not None:
                old = _best([campaign(base, jobs, backend, workers) for _ in range(2)])
            new = _best([*new, campaign(ROOT, jobs, backend, workers)])
            rows += _rows(backend, workers, n, len(objects), new, old)
    return rows
