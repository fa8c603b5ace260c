"""The paper's plain Monte Carlo planner (paper 000 eq. 11, "in accordance with [13]"): draw poses
``x_k`` from the object density by pairing surface samples with prototype kernels (the importance
planner's round-0 proposal, without the kernel perturbation, weights or refinement), score
``f1 f2``, keep the best. Kept for the benchmark against :class:`~gxprob.planning.planner.Planner`
with the same budget of scored poses."""

from __future__ import annotations

import time

import numpy as np

from gxprob.errors import ValidationError
from gxprob.grasp import GraspSet
from gxprob.planning.planner import Planner
from gxprob.planning.pose_kernels import nms

__all__ = ["plan_monte_carlo"]


def plan_monte_carlo(
    planner: Planner, k: int = 5, proposals: int = 1024, seed: int = 0
) -> GraspSet:
    """Top ``k`` of ``proposals`` poses sampled from ``q`` and scored by ``f1 f2`` (no refinement)."""
    if isinstance(proposals, bool) or not isinstance(proposals, int | np.integer) or proposals < 1:
        raise ValidationError(f"proposals must be a positive integer, got {proposals!r}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    x, ids, _ = planner.pair_centres(int(proposals), rng, tilt=0.0)
    lf1, lf2 = planner.evaluate(x, ids)
    keep = nms(x, lf1 + lf2, int(k), planner.config.nms_distance, planner.config.nms_angle)
    return GraspSet(
        poses=x[keep],
        scores=np.exp(lf1[keep] + lf2[keep]),
        f1=np.exp(lf1[keep]),
        f2=np.exp(lf2[keep]),
        fractions=planner.frame.fraction(x[keep][:, :3, 3]).reshape(-1),
        prototypes=ids[keep],
        width=planner.gripper.stroke,
        info={
            "planner": "monte-carlo",
            "best_f1f2": float(np.exp(np.max(lf1 + lf2))),
            "proposals": int(proposals),
            "seed": int(seed),
            "plan_time": time.perf_counter() - t0,
        },
    )
