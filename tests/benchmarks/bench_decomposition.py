"""Benchmarks of the geometric front half of the decomposition (issue 5, the graspability paper).

The issue's target is ``decompose`` on a 20k-point view with the trained model: 300 ms on 2 cores.
Measured here, before the model exists: supervoxels, contact pairs (eq. 6-7) and ellipse fits
(eq. 8-9) on a 20k-point two-Kinect view (two opposite ray-cast Kinect-like views of a cylinder,
10k points each, normals estimated per view as the paper's two-camera setup would give them), and
the whole front half on a 20k-point single view without normals. Baseline: open3d normal estimation
on the same 20k raw points, the preprocessing every path pays.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gxprob.decomposition import candidate_ellipses, contact_pairs, fit_ellipses
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.supervoxels import supervoxels
from gxprob.geometry.synthetic import Primitive, primitive_view
from gxprob.hand import DEFAULT_GRIPPER

TARGET = "decompose <= 300 ms at 20k points, trained model, 2 cores (whole pipeline)"


def _time(fn: Callable[[], object], repeat: int = 7) -> float:
    """Median wall time of ``fn`` (s) after one warm-up call."""
    fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def _view(azimuth: float, n: int, seed: int) -> PointCloud:
    cloud = primitive_view(Primitive.cylinder(0.035, 0.2), distance=0.5, azimuth=azimuth, seed=seed)
    idx = np.random.default_rng(seed).choice(len(cloud), size=min(n, len(cloud)), replace=False)
    return cloud.select(np.sort(idx))


def two_kinect_view(n_points: int = 20_000) -> PointCloud:
    """``n_points`` from two opposite views of a 7 x 20 cm cylinder, with per-view normals."""
    views = [_view(az, n_points // 2, k).estimate_normals() for k, az in enumerate((0, math.pi))]
    return PointCloud(
        np.concatenate([v.points for v in views]), np.concatenate([v.normals for v in views])
    )


def bench_decomposition_front_half() -> list[dict[str, Any]]:
    fused = two_kinect_view()
    single = _view(0.0, 20_000, 7)
    raw = PointCloud(fused.points, viewpoint=[0.5, 0.0, 0.3])
    base = _time(lambda: raw.estimate_normals(), repeat=5)

    sv = supervoxels(fused)
    cp = contact_pairs(sv, max_width=DEFAULT_GRIPPER.stroke)
    t_sv = _time(lambda: supervoxels(fused))
    t_cp = _time(lambda: contact_pairs(sv, max_width=DEFAULT_GRIPPER.stroke))
    t_el = _time(lambda: fit_ellipses(sv.voxel_points, cp, reach=DEFAULT_GRIPPER.finger_length))
    t_all = _time(
        lambda: candidate_ellipses(
            fused, max_width=DEFAULT_GRIPPER.stroke, reach=DEFAULT_GRIPPER.finger_length
        )
    )
    t_single = _time(
        lambda: candidate_ellipses(
            single, max_width=DEFAULT_GRIPPER.stroke, reach=DEFAULT_GRIPPER.finger_length
        )
    )
    n_el = len(
        candidate_ellipses(
            fused, max_width=DEFAULT_GRIPPER.stroke, reach=DEFAULT_GRIPPER.finger_length
        ).ellipses
    )

    def row(name: str, seconds: float, target: str = "") -> dict[str, Any]:
        return {
            "name": name,
            "value": seconds * 1e3,
            "unit": "ms",
            "baseline_name": "open3d normals on the 20k raw points",
            "baseline_value": base * 1e3,
            "target": target,
        }

    return [
        row(
            f"supervoxels, 20k two-Kinect view ({len(sv.voxel_points)} voxels, {len(sv)} sv)", t_sv
        ),
        row(f"contact pairs eq. 6-7 ({len(cp)} kept)", t_cp),
        row(f"ellipse fits eq. 8-9 ({n_el} ellipses x 12 planes)", t_el),
        row("front half (supervoxels + pairs + ellipses), 20k two-Kinect view", t_all, TARGET),
        row("front half, 20k single view (normals estimated on voxels)", t_single, TARGET),
    ]
