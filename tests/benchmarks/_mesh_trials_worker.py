"""The driver of ``bench_sim_meshes``: one campaign of trials on mesh objects at fixed grasps, run
by whichever gxprob is first on ``PYTHONPATH`` (this checkout's or the baseline's copy), printing
its trial rate and every trial's outcome as one JSON line.

Run as a script: ``python _mesh_trials_worker.py JOBS.json BACKEND WORKERS``; ``JOBS.json`` holds
``{"objects": [{"name", "spec", "pose", "width"}], "seeds": [...]}`` (``spec`` the fields of an
``ObjectSpec``) and optionally ``"config"`` (``TrialConfig`` fields) and ``"noise"`` (position m,
rotation rad); the jobs are object-major (all seeds of an object, then the next), each with the
default execution noise (3 mm, 5 degrees) unless ``"noise"`` says otherwise.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any


def _jobs(data: dict[str, Any]) -> list[Any]:
    import numpy as np

    from gxprob.sim.config import GraspNoise, TrialConfig
    from gxprob.sim.jobs import Grasp, ObjectSpec, SceneSpec, TrialJob  # Grasp: the jobs' own

    config = TrialConfig(**data.get("config", {}))
    noise = GraspNoise(*data["noise"]) if data.get("noise") else GraspNoise()
    jobs = []
    for obj in data["objects"]:
        fields = dict(obj["spec"])
        for key in ("size", "position", "orientation"):
            if fields.get(key) is not None:
                fields[key] = tuple(fields[key])
        spec = ObjectSpec(**fields)
        grasp = Grasp(pose=np.asarray(obj["pose"], dtype=np.float64), width=float(obj["width"]))
        scene = SceneSpec(config=config)
        jobs += [
            TrialJob(spec, grasp, seed=int(s), noise=noise, scene=scene) for s in data["seeds"]
        ]
    return jobs


def _outcome(r: Any) -> dict[str, Any]:
    return {
        "object": r.object_name,
        "seed": r.seed,
        "success": bool(r.success),
        "stage": r.stage,
        "sim_time": r.sim_time,
        "contacts": list(r.contacts),
        "lift_height": r.lift_height,
        "slip": r.slip,
        "slip_angle": r.slip_angle,
        "opening": r.opening,
        "error": r.error,
        "info": {k: v for k, v in r.info.items() if isinstance(v, float)},
    }


def _cpu() -> float:
    """User + system CPU time (s) of this process and of its children that have ended."""
    import resource

    own, children = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main(argv: list[str]) -> None:
    import gxprob
    from gxprob.sim.campaign import run_trials

    path, backend, workers = argv[0], argv[1], int(argv[2])
    jobs = _jobs(json.loads(Path(path).read_text()))
    where = gxprob.__file__
    if backend == "ray":
        import ray

        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)

        @ray.remote
        def _where() -> str:  # the gxprob the Ray workers import
            import gxprob as g

            return str(g.__file__)

        where = ray.get(_where.remote())
    cpu0 = _cpu()
    start = time.perf_counter()
    results = run_trials(jobs, backend=backend, workers=workers, progress=False)
    elapsed = time.perf_counter() - start
    cpu = _cpu() - cpu0  # this process and its joined workers (not Ray's, which are not ours)
    if backend == "ray":
        ray.shutdown()
    out = {
        "gxprob": where,
        "trials": len(jobs),
        "seconds": elapsed,
        "rate": len(jobs) / elapsed,
        "cpu_seconds": cpu,
        "outcomes": [_outcome(r) for r in results],
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
