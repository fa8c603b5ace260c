"""Benchmarks of the surface densities (issue 4, item 1: distributions).

- ``SurfaceDensity.log_prob`` throughput on a 20k-kernel density with 100k queries: the truncated
  cell-list evaluation (float32, the default) against the brute-force dense ``(M, N)`` evaluation of
  the same density in the same run (``log_prob_dense``, timed on the first 4k queries). Target: about
  1e6 queries/s for the later planner.
- ``SurfaceDensity.prepare`` (building the neighbour index) against building a scipy ``cKDTree`` over
  the same kernel locations.

The density: one kernel per point of the side and caps of a spray-bottle-sized cylinder (radius 3 cm,
height 19 cm; 20k points, spacing about 1.5 mm), loc_h 2 mm, ori_h 0.2 rad (kappa 25), cut 3. The
queries are draws from the density itself (positions within about loc_h of the surface, normals
within about ori_h of the surface's), as the planner's transformed prototype points are.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from gxprob.distributions.surface_density import SurfaceDensity

N_KERNELS = 20_000
N_QUERIES = 100_000
N_DENSE = 4_000
LOC_H, ORI_H = 0.002, 0.2


def _time(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of ``fn`` in seconds (after one warm-up call)."""
    fn()
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def cylinder_surface(n: int, radius: float = 0.03, height: float = 0.19, seed: int = 0):
    """``n`` points (and outward normals) spread uniformly over a closed cylinder's surface."""
    rng = np.random.default_rng(seed)
    side = 2 * np.pi * radius * height
    cap = np.pi * radius**2
    n_side = round(n * side / (side + 2 * cap))
    th = rng.uniform(0, 2 * np.pi, n_side)
    pts = [np.c_[radius * np.cos(th), radius * np.sin(th), rng.uniform(0, height, n_side)]]
    nrm = [np.c_[np.cos(th), np.sin(th), np.zeros(n_side)]]
    n_cap = n - n_side
    r = radius * np.sqrt(rng.uniform(0, 1, n_cap))
    ph = rng.uniform(0, 2 * np.pi, n_cap)
    top = rng.uniform(0, 1, n_cap) < 0.5
    pts.append(np.c_[r * np.cos(ph), r * np.sin(ph), np.where(top, height, 0.0)])
    nrm.append(np.c_[np.zeros((n_cap, 2)), np.where(top, 1.0, -1.0)])
    return np.concatenate(pts), np.concatenate(nrm)


def _setup() -> tuple[SurfaceDensity, np.ndarray, np.ndarray]:
    p, n = cylinder_surface(N_KERNELS)
    density = SurfaceDensity(p, n, LOC_H, ORI_H)
    x, q = density.sample(N_QUERIES, seed=1)
    return density, x, q


def bench_density_log_prob() -> dict[str, Any]:
    density, x, q = _setup()
    density.prepare()
    within = cKDTree(density.locations).query_ball_point(x, density.radius, return_length=True)
    truncated = _time(lambda: density.log_prob(x, q, validate=False), repeat=5)
    xd, qd = x[:N_DENSE], q[:N_DENSE]
    dense = _time(lambda: density.log_prob_dense(xd, qd, validate=False), repeat=2)
    return {
        "name": (
            f"SurfaceDensity.log_prob, {N_KERNELS // 1000}k kernels, {N_QUERIES // 1000}k queries "
            f"(mean {within.mean():.0f} kernels within the cut)"
        ),
        "value": N_QUERIES / truncated,
        "unit": "queries/s",
        "baseline_name": "dense (M, N) brute force",
        "baseline_value": N_DENSE / dense,
        "target": "~1e6 queries/s",
        "target_value": 1e6,
        "higher_is_better": True,
    }


def bench_density_prepare() -> dict[str, Any]:
    density, _, _ = _setup()

    def prepare() -> None:
        density.set_weights(density.weights)  # a mutation: the next prepare() rebuilds
        density.prepare()

    build = _time(prepare, repeat=5)
    tree = _time(lambda: cKDTree(density.locations), repeat=5)
    return {
        "name": f"SurfaceDensity.prepare, {N_KERNELS // 1000}k kernels (cell list)",
        "value": 1e3 * build,
        "unit": "ms",
        "baseline_name": "scipy cKDTree build",
        "baseline_value": 1e3 * tree,
        "target": "well under the 150 ms plan budget",
    }
