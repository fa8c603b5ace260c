"""Benchmarks of the task-grasp planner (issue 4, items 4-5).

- ``plan`` (the knowledge base's query, without the store round trip) on a 20k-point view with
  normals, 1024 proposals in all, the built-in dictionary, task "pour" (mode 0.64). Target 150 ms.
- Against the paper's plain Monte Carlo (``plan_monte_carlo``) in the same run: the best f1 * f2
  found at equal wall time (ratio IS / MC, higher is better), and the time the baseline needs to
  reach the planner's best f1 * f2 (ratio MC / IS time; proposals doubled up to 32k, capped there).

The view: the camera-facing half of an upright cylinder (radius 3.5 cm, height 19 cm, a spray
bottle) sampled at 20k points (about 1 mm apart) with exact normals and a viewpoint.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Any

import numpy as np

from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.hand import DEFAULT_GRIPPER
from gxprob.models.prototypes import PrototypeDictionary
from gxprob.models.task_constraint import TaskConstraint
from gxprob.planning.baseline import plan_monte_carlo
from gxprob.planning.planner import Planner

N_POINTS = 20_000
PROPOSALS = 1024


def view_20k(seed: int = 0) -> PointCloud:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-math.pi / 2, math.pi / 2, N_POINTS)
    z = rng.uniform(0.0, 0.19, N_POINTS)
    n = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    p = np.concatenate([0.035 * n[:, :2], z[:, None]], axis=1)
    return PointCloud(p, normals=n, viewpoint=(0.8, 0.0, 0.1))


def _setup() -> tuple[PointCloud, ObjectFrame, PrototypeDictionary, TaskConstraint]:
    cloud = view_20k()
    return (
        cloud,
        ObjectFrame.from_cloud(cloud),
        PrototypeDictionary.builtin(),
        TaskConstraint([1.0], [0.64], task="pour"),
    )


def _plan_once(cloud, frame, d, tc, seed):
    t0 = time.perf_counter()
    planner = Planner(cloud, frame, d, tc, gripper=DEFAULT_GRIPPER)
    gs = planner.plan(5, PROPOSALS, seed)
    return time.perf_counter() - t0, gs, planner


def bench_plan_20k() -> dict[str, Any]:
    cloud, frame, d, tc = _setup()
    _plan_once(cloud, frame, d, tc, 0)  # warm-up
    times = [_plan_once(cloud, frame, d, tc, s)[0] for s in range(5)]
    return {
        "name": "plan on a 20k-point view, 1024 proposals (setup + IS + refinement + NMS)",
        "value": 1e3 * statistics.median(times),
        "unit": "ms",
        "baseline_name": None,
        "baseline_value": None,
        "target": "<= 150 ms on 2 cores",
        "target_value": 150.0,
    }


def bench_plan_vs_monte_carlo() -> list[dict[str, Any]]:
    cloud, frame, d, tc = _setup()
    seeds = range(3)
    ratios, time_ratios = [], []
    for s in seeds:
        planner = Planner(cloud, frame, d, tc, gripper=DEFAULT_GRIPPER)
        t0 = time.perf_counter()
        gs = planner.plan(5, PROPOSALS, s)
        t_is = time.perf_counter() - t0
        best_is = gs.info["best_f1f2"]
        # equal time: the MC proposals that fit in t_is (its cost per proposal measured first)
        t0 = time.perf_counter()
        plan_monte_carlo(planner, 1, PROPOSALS, seed=100 + s)
        per = (time.perf_counter() - t0) / PROPOSALS
        n_eq = max(16, int(t_is / per))
        best_mc = plan_monte_carlo(planner, 1, n_eq, seed=200 + s).info["best_f1f2"]
        ratios.append(best_is / best_mc)
        # time to reach the planner's quality
        n, t_mc = 256, float("nan")
        while n <= 32_768:
            t0 = time.perf_counter()
            mc = plan_monte_carlo(planner, 1, n, seed=300 + s)
            t_mc = time.perf_counter() - t0
            if mc.info["best_f1f2"] >= best_is:
                break
            n *= 2
        time_ratios.append(t_mc / t_is)
    return [
        {
            "name": "best f1*f2 at equal time, importance sampling / plain Monte Carlo",
            "value": statistics.median(ratios),
            "unit": "ratio",
            "baseline_name": "plain Monte Carlo (paper eq. 11)",
            "baseline_value": 1.0,
            "target": "> 1",
            "met": statistics.median(ratios) > 1.0,
            "higher_is_better": True,
        },
        {
            "name": "time for plain Monte Carlo to reach the planner's best f1*f2 / planner time",
            "value": statistics.median(time_ratios),
            "unit": "ratio",
            "baseline_name": "plain Monte Carlo (paper eq. 11)",
            "baseline_value": 1.0,
            "target": "> 1 (capped at 32k proposals)",
            "met": statistics.median(time_ratios) > 1.0,
            "higher_is_better": True,
        },
    ]
