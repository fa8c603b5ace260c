"""Simulation benchmarks (issue 3): trial rate, campaign speed-up, depth frame time."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.sim.camera import Camera
from gxprob.sim.campaign import run_trials
from gxprob.sim.config import TrialConfig
from gxprob.sim.jobs import ObjectSpec, TrialJob
from gxprob.sim.scene import Scene

BOX = ObjectSpec.box((0.06, 0.06, 0.12), name="box")


def _side_grasp() -> np.ndarray:
    """Centred side grasp on the 6 x 6 x 12 cm box: closing along world x, approaching along -y."""
    pose = np.eye(4)
    pose[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    pose[:3, 3] = (0.0, 0.0, 0.06)
    return pose


def _best_of(fn: Any, repeats: int = 3) -> float:
    """Shortest wall time (s) of ``repeats`` calls: the least disturbed by the other load."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def bench_trial_rate() -> list[dict[str, Any]]:
    """Lift-and-hold trials per second on one core, restoring the world vs rebuilding it per trial;
    and the same with the whole 1 s hold simulated (``hold_tolerance=0``, see gxprob.sim.hold)."""
    pose, n = _side_grasp(), 40
    rates = {}
    for label, config in (("", TrialConfig()), ("full", TrialConfig(hold_tolerance=0.0))):
        with Scene(seed=0, config=config) as scene:
            scene.add_box((0.06, 0.06, 0.12))
            scene.trial(pose)  # saves the world

            def restored(scene: Scene = scene) -> None:
                for k in range(n):
                    assert scene.trial(pose, seed=k).success

            rates[label] = n / _best_of(restored)

    def reloaded() -> None:
        for k in range(n // 4):
            with Scene(seed=0) as fresh:
                fresh.add_box((0.06, 0.06, 0.12))
                assert fresh.trial(pose, seed=k).success

    t_reload = _best_of(reloaded) * 4
    row = {
        "unit": "trials/s",
        "baseline_name": "reloading the world per trial",
        "baseline_value": n / t_reload,
        "target": "80 trials/s on one core",
        "target_value": 80.0,
        "higher_is_better": True,
    }
    return [
        {"name": "sim trials per second (lift + hold, restoreState)", "value": rates[""], **row},
        {
            "name": "sim trials per second, whole 1 s hold simulated (hold_tolerance=0)",
            "value": rates["full"],
            **row,
        },
    ]


def _busy(n: int) -> int:
    total = 0
    for i in range(n):
        total += i
    return total


def _machine_speedup() -> float:
    """Speed-up of two pure-Python busy loops in two processes over one: what the machine offers now
    (other users of the cores lower it; a campaign cannot beat it)."""
    import multiprocessing as mp

    n = 5_000_000
    start = time.perf_counter()
    _busy(n)
    serial = time.perf_counter() - start
    with mp.get_context("spawn").Pool(2) as pool:
        pool.map(_busy, [10, 10])
        start = time.perf_counter()
        pool.map(_busy, [n, n])
        parallel = time.perf_counter() - start
    return 2.0 * serial / parallel


def _campaign(backend: str) -> dict[str, Any]:
    jobs = [TrialJob(BOX, _side_grasp(), seed=k) for k in range(240)]
    rates = {}
    for workers in (1, 2):
        start = time.perf_counter()
        results = run_trials(jobs, backend=backend, workers=workers, progress=False)
        rates[workers] = len(jobs) / (time.perf_counter() - start)
        assert all(r.success for r in results)
    machine = _machine_speedup()
    return {
        "name": f"campaign throughput on 2 workers ({backend} backend, 240 trials)",
        "value": rates[2],
        "unit": "trials/s",
        "baseline_name": "1 worker",
        "baseline_value": rates[1],
        "target": f"speed-up >= 1.7x, start-up included (2 busy loops get {machine:.2f}x now)",
        "met": rates[2] / rates[1] >= 1.7,
        "higher_is_better": True,
    }


def bench_campaign_process() -> dict[str, Any]:
    """Speed-up of the process backend, 2 workers over 1."""
    return _campaign("process")


def bench_campaign_ray() -> dict[str, Any]:
    """Speed-up of the Ray backend, 2 workers over 1 (Ray started once, outside the timing)."""
    import ray

    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        return _campaign("ray")
    finally:
        if started:
            ray.shutdown()


def _frame(width: int, height: int, target_ms: float) -> dict[str, Any]:
    K = Intrinsics.from_fov(width, height, 45.6)
    with Scene(seed=0, table=True) as scene:
        scene.add_box((0.06, 0.06, 0.12), position=(0.0, -0.1))
        scene.add_cylinder(0.033, 0.1, position=(0.0, 0.1))
        exact = Camera(scene, K, noise=DepthNoise.off())
        noisy = Camera(scene, K)
        exact.capture()  # warm up
        t_exact = _best_of(exact.capture, 5)
        t_noisy = _best_of(noisy.capture, 5)
    return {
        "name": f"depth frame + back-projection {width} x {height} (TinyRenderer, noise off)",
        "value": 1000.0 * t_exact,
        "unit": "ms",
        "baseline_name": "same with the Kinect noise model",
        "baseline_value": 1000.0 * t_noisy,
        "target": f"<= {target_ms:g} ms",
        "target_value": float(target_ms),
    }


def bench_depth_frame_320() -> dict[str, Any]:
    """Render, convert to metric depth and back-project a 320 x 240 view."""
    return _frame(320, 240, 30.0)


def bench_depth_frame_640() -> dict[str, Any]:
    """Render, convert to metric depth and back-project a 640 x 480 view."""
    return _frame(640, 480, 110.0)
