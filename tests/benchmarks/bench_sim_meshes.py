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
BASELINE_COMMIT = "13884bef71e7f164e94f77c83ee337a5dbb94878"
"""main's commit before issue 16 item 4 (session 8)."""
YCB_OBJECTS = "ycb:YcbPear,YcbMustardBottle,YcbTomatoSoupCan,YcbScissors"
PROCEDURAL = "procedural:0-19"
SEEDS = (0, 1, 2, 3)
CONFIGS = (("local", 1), ("process", 1), ("process", 2), ("ray", 1), ("ray", 2))
TARGET = 1.5


def _grasps() -> list[dict[str, Any]]:
    """Each object's decomposition top grasp (the paper's two cameras, seed 0)."""
    from dataclasses import asdict

    from gxprob.decomposition.campaign.objects import capture_views
    from gxprob.decomposition.decompose import decompose
    from gxprob.decomposition.model import DecompositionModel
    from gxprob.evaluation.objects import resolve
    from gxprob.sim.jobs import SceneSpec

    model = DecompositionModel.default()
    out = []
    for obj in resolve([YCB_OBJECTS, PROCEDURAL]):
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


def _baseline(tmp: Path) -> Path | None:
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


def _campaign(code: Path, jobs: Path, backend: str, workers: int) -> dict[str, Any]:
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


def _differences(old: list[dict[str, Any]], new: list[dict[str, Any]]) -> tuple[int, int]:
    """(trials whose outcome (success, stage) differs, trials differing in any field)."""
    outcome = sum(
        (a["success"], a["stage"]) != (b["success"], b["stage"])
        for a, b in zip(old, new, strict=True)
    )
    return outcome, sum(a != b for a, b in zip(old, new, strict=True))


def bench_mesh_trial_rate() -> list[dict[str, Any]]:
    """Trials/s on YCB and procedural meshes, current code against the baseline, per backend."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        jobs = Path(tmp) / "jobs.json"
        objects = _grasps()
        jobs.write_text(json.dumps({"objects": objects, "seeds": list(SEEDS)}))
        base = _baseline(Path(tmp))
        n = len(objects) * len(SEEDS)
        for backend, workers in _configs():
            new = _campaign(ROOT, jobs, backend, workers)
            old = _campaign(base, jobs, backend, workers) if base is not None else None
            if old is not None:  # a second pair, the other way round: best of two each
                again = _campaign(base, jobs, backend, workers)
                old = max(old, again, key=lambda r: r["rate"])
            new = max(new, _campaign(ROOT, jobs, backend, workers), key=lambda r: r["rate"])
            outcome, fields = (
                (0, 0) if old is None else _differences(old["outcomes"], new["outcomes"])
            )
            ratio = None if old is None else new["rate"] / old["rate"]
            rows.append(
                {
                    "name": f"mesh trials per second ({backend}, {workers} worker"
                    f"{'s' if workers > 1 else ''}, {n} trials, {len(objects)} objects)",
                    "value": new["rate"],
                    "unit": "trials/s",
                    "baseline_name": f"baseline {str(BASELINE_COMMIT)[:7]}; outcomes differing: "
                    f"{outcome}, any field: {fields}",
                    "baseline_value": None if old is None else old["rate"],
                    "target": f">= {TARGET}x the baseline, same outcomes",
                    "met": None if ratio is None else bool(ratio >= TARGET and outcome == 0),
                    "higher_is_better": True,
                }
            )
    return rows
