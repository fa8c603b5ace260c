"""f2 (eq. 6-7) and f1 (eq. 4): the fast convolved cross-correlation and the paper's Monte Carlo
estimate (eq. 11) against the exact pairwise closed form on a pose grid, on two shapes."""

from __future__ import annotations

import numpy as np
import pytest

from gxprob.distributions.cross_correlation import (
    CrossCorrelation,
    log_f2_exact,
    log_f2_is,
    log_f2_mc,
)
from gxprob.geometry import se3
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.se3 import exp_so3 as _exp_so3
from gxprob.hand import DEFAULT_GRIPPER
from gxprob.models.prototypes import extract_part
from gxprob.models.task_constraint import TaskConstraint
from gxprob.planning.scores import log_f1, object_density
from tests.planning.conftest import side_grasp


def pose_grid(T: np.ndarray) -> np.ndarray:
    """27 poses: T moved by -3, 0, +3 mm along x and z and tilted by -0.1, 0, 0.1 rad about y."""
    out = []
    for dx in (-0.003, 0.0, 0.003):
        for dz in (-0.003, 0.0, 0.003):
            for a in (-0.1, 0.0, 0.1):
                D = np.eye(4)
                D[:3, :3] = _exp_so3(np.array([0.0, a, 0.0]))
                D[:3, 3] = (dx, 0.0, dz)
                out.append(T @ D)
    return np.array(out)


@pytest.mark.parametrize("shape", ["cylinder", "box"])
def test_f2_fast_and_monte_carlo_match_the_exact_cross_correlation(shape, request) -> None:
    cloud = request.getfixturevalue(shape)
    T = side_grasp(0.08)
    part = extract_part(cloud, T, DEFAULT_GRIPPER, spacing=0.006)
    q = object_density(cloud, spacing=0.004)
    poses = pose_grid(T)
    exact = log_f2_exact(part, q, poses)
    fast = CrossCorrelation(q, [part], max_points=len(part))(poses, np.zeros(len(poses), int))
    # the convolved density approximates the orientation product integral within 3% and the cut
    # at 3 bandwidths drops about 1%: 5% on every grid pose
    np.testing.assert_allclose(np.exp(fast - exact), 1.0, atol=0.05)
    # eq. 11 with 40k draws from q on the 9 untilted poses: the relative sd is about 1.5% here,
    # the 5% tolerance is > 3 sd
    sel = slice(1, 27, 3)
    mc = log_f2_mc(part, q, poses[sel], 40_000, seed=1)
    np.testing.assert_allclose(np.exp(mc - exact[sel]), 1.0, atol=0.05)
    # importance sampling from the moved prototype, 4k draws: relative sd about 1% (ESS > 1k)
    isf, ess = log_f2_is(part, q, poses, 4_000, seed=2)
    np.testing.assert_allclose(np.exp(isf - exact), 1.0, atol=0.05)
    # at the taught pose the prototype lies on the surface: a well-posed query, ESS >= 10%
    assert ess[13] >= 0.1 * 4_000, ess[13]
    # the grasp pose itself scores best or nearly so: the cross-correlation peaks at the taught pose
    assert exact[13] >= exact.max() - np.log(1.3)


def test_f2_is_invariant_to_moving_object_and_pose_together(cylinder) -> None:
    T = side_grasp(0.08)
    part = extract_part(cylinder, T, DEFAULT_GRIPPER, spacing=0.006)
    M = se3.matrix_from_rotation_translation(_exp_so3(np.array([0.3, -0.2, 1.0])), [0.1, -0.2, 0.3])
    q = object_density(cylinder)  # no voxelising: the voxel grid does not move with the cloud
    q2 = object_density(cylinder.transformed(M))
    a = CrossCorrelation(q, [part], max_points=64)(T[None], [0])
    b = CrossCorrelation(q2, [part], max_points=64)((M @ T)[None], [0])
    np.testing.assert_allclose(a, b, atol=1e-3)  # float32 evaluation


def test_f1_is_the_task_constraint_at_the_main_axis_fraction(cylinder) -> None:
    frame = ObjectFrame.from_cloud(cylinder)
    tc = TaskConstraint([1.0], [0.6], task="pour")
    poses = np.array([side_grasp(h) for h in (0.04, 0.08, 0.096)])
    y = frame.fraction(poses[:, :3, 3])
    np.testing.assert_allclose(log_f1(frame, tc, poses), tc.log_prob(y))
    np.testing.assert_array_equal(log_f1(frame, None, poses), 0.0)
