"""The paper's plain Monte Carlo planner (Hjelm et al. 2014 eq. 11, "in accordance with [13]"): draw poses
``x_k`` from the object density by pairing surface samples with prototype kernels
(:class:`~gxprob.planning.samplers.MonteCarloSampler`: the importance sampler's round-0 proposal,
without the kernel perturbation, weights or refinement), score ``f1 f2``, keep the best
(:func:`~gxprob.planning.selection.select_top`). Kept for the benchmark against
:class:`~gxprob.planning.planner.Planner` with the same budget of scored poses."""

from __future__ import annotations

import time

import numpy as np

from gxprob.errors import ValidationError
from gxprob.grasp import GraspSet
from gxprob.planning.planner import Planner
from gxprob.planning.samplers import MonteCarloSampler
from gxprob.planning.selection import select_top
from gxprob.planning.target import PlanTarget

__all__ = ["plan_monte_carlo"]


def plan_monte_carlo(
    planner: Planner | PlanTarget, k: int = 5, proposals: int = 1024, seed: int = 0
) -> GraspSet:
    """Top ``k`` of ``proposals`` poses sampled from ``q`` and scored by ``f1 f2`` (no refinement).

    ``planner`` is a :class:`Planner` or its :class:`PlanTarget`.
    """
    if isinstance(proposals, bool) or not isinstance(proposals, int | np.integer) or proposals < 1:
        raise ValidationError(f"proposals must be a positive integer, got {proposals!r}")
    target = planner.target if isinstance(planner, Planner) else planner
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    particles = MonteCarloSampler().sample(target, int(proposals), rng)
    top = select_top(target, particles, int(k))
    return GraspSet(
        poses=top.poses,
        scores=np.exp(top.log_f1 + top.log_f2),
        f1=np.exp(top.log_f1),
        f2=np.exp(top.log_f2),
        fractions=target.frame.fraction(top.poses[:, :3, 3]).reshape(-1),
        prototypes=top.ids,
        width=target.gripper.stroke,
        info={
            "planner": "monte-carlo",
            "best_f1f2": float(np.exp(np.max(particles.log_f1 + particles.log_f2))),
            "proposals": int(proposals),
            "seed": int(seed),
            "plan_time": time.perf_counter() - t0,
        },
    )
