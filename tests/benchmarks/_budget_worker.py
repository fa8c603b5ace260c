"""The worker of ``bench_sampler_budget``: for each query of a share of the set, capture the view,
plan with each sampler at each time budget and try the top grasp in PyBullet.

A module function so that a process pool can run it; see ``bench_sampler_budget``.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

BUDGETS_MS = (50, 100, 200, 400)
SAMPLERS = ("importance", "monte-carlo")


def run_share(share: list[tuple[int, str, Any, str, float]]) -> list[dict[str, Any]]:
    """Rows ``{query, sampler, budget_ms, success, time_ms, completed}`` of the queries given as
    ``(index, object, pack shape or None, task, yaw)``."""
    import gxprob as gx
    from gxprob import sim
    from gxprob.errors import ValidationError
    from gxprob.planning.samplers import ImportanceSampler, MonteCarloSampler
    from tests.benchmarks._plan_real_worker import SCENE_SEED, _spec

    warnings.simplefilter("ignore")
    kb = gx.KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014")
    kb.plan("salt cylinder", "pour", k=1)  # warm up: the shipped dictionary is read once
    make = {"importance": ImportanceSampler, "monte-carlo": MonteCarloSampler}
    out = []
    for index, name, shape, task, yaw in share:
        with sim.Scene(seed=SCENE_SEED, shelf=(task == "store")) as scene:
            cloud = scene.camera.capture(_spec(name, shape, yaw).add_to(scene))
            rec = kb.observe(cloud, name=f"q{index}")
            for sampler in SAMPLERS:
                for budget in BUDGETS_MS:
                    start = time.perf_counter()  # kb.plan counts its set-up in the budget
                    try:
                        plans = kb.plan(rec, task, k=1, seed=0, budget_ms=budget,
                                        sampler=make[sampler]())  # fmt: skip
                    except ValidationError:
                        plans = None
                    elapsed = time.perf_counter() - start
                    success = plans is not None and bool(scene.trial(plans[0], task=task).success)
                    out.append(
                        {
                            "query": index,
                            "object": name,
                            "task": task,
                            "sampler": sampler,
                            "budget_ms": budget,
                            "success": success,
                            "time_ms": 1e3 * elapsed,
                            "completed": None
                            if plans is None
                            else float(plans.info["search_completed"]),
                        }
                    )
    kb.close()
    return out
