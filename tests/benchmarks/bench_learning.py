"""Issue 14: ``teach`` with a pose (the part under the hand joins the knowledge base's dictionary)
at or under 30 ms and flat to 1,000 stored demonstrations, beside ``teach`` with a fraction in the
same run; ``record_trial`` of a planned grasp's outcome under 5 ms."""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import gxprob as gx
from gxprob.geometry.synthetic import Primitive, primitive_view
from gxprob.grasp import PROVENANCE

SIZES = (10, 1_000)


def _median_time(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _side(height: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 0], T[:3, 2] = (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0)
    T[:3, 1] = np.cross(T[:3, 2], T[:3, 0])
    T[:3, 3] = (0.0, 0.0, height)
    return T


class _Trial:
    def __init__(self, success: bool, provenance: dict) -> None:
        self.success, self.task, self.object_name = success, "pour", provenance["object"]
        self.info = {PROVENANCE: provenance}

    def to_dict(self) -> dict:
        return {"success": self.success, "task": self.task, "info": self.info}


def _kb(path: Path, n_demos: int) -> gx.KnowledgeBase:
    kb = gx.KnowledgeBase.open(path)
    for i in range(10):
        can = Primitive.cylinder((0.05 + 0.004 * i) / 2, 0.12 + 0.01 * i)
        kb.observe(primitive_view(can, elevation=math.radians(20)), f"c{i}")
    rng = np.random.default_rng(0)
    for j in range(n_demos):
        i = j % 10
        kb.teach(gx.Demonstration("pour", f"c{i}", grasp=_side(float(rng.uniform(0.04, 0.08)))))
    return kb


def bench_teach_with_a_pose() -> list[dict[str, object]]:
    pose, fraction, trial = {}, {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in SIZES:
            kb = _kb(Path(tmp) / f"kb{n}.sqlite", n)
            rng = np.random.default_rng(1)
            pose[n] = _median_time(
                lambda kb=kb, rng=rng: kb.teach(
                    gx.Demonstration("pour", "c3", grasp=_side(float(rng.uniform(0.04, 0.08))))
                ),
                repeat=30,
            )
            fraction[n] = _median_time(
                lambda kb=kb, rng=rng: kb.teach(
                    gx.Demonstration("shake", "c4", grasp=float(rng.uniform(0.2, 0.8)))
                ),
                repeat=30,
            )
            provenance = kb.plan("c3", "pour", k=1, seed=0, proposals=256)[0].info[PROVENANCE]
            trial[n] = _median_time(
                lambda kb=kb, p=provenance: kb.record_trial(_Trial(False, p)), repeat=30
            )
            kb.close()
    rows: list[dict[str, object]] = []
    for n in SIZES:
        rows.append(
            {
                "name": f"teach with a pose, {n} pose demonstrations stored",
                "value": pose[n] * 1e3,
                "unit": "ms",
                "baseline_name": f"teach with a fraction, {n} stored",
                "baseline_value": fraction[n] * 1e3,
                "target": "30 ms; 1,000 / 10 <= 1.5" if n == SIZES[-1] else "30 ms",
                "met": pose[n] * 1e3 <= 30.0
                and (n != SIZES[-1] or pose[n] / pose[SIZES[0]] <= 1.5),
            }
        )
    for n in SIZES:
        rows.append(
            {
                "name": f"record_trial of a planned grasp, {n} stored",
                "value": trial[n] * 1e3,
                "unit": "ms",
                "baseline_name": f"teach with a fraction, {n} stored",
                "baseline_value": fraction[n] * 1e3,
                "target": "5 ms",
                "target_value": 5.0,
            }
        )
    return rows
