"""The pairwise SE(3) kernel helpers behind ``proposal.log_proposal`` (only the (pose, centre) pairs
of one prototype are evaluated) against the dense masked computation they replace, and the random
rigid offsets of the planner's kernels and jitter (``random_offsets``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.se3 import exp_so3, rotation_angle
from gxprob.hand import DEFAULT_GRIPPER
from gxprob.models.prototypes import PrototypeDictionary
from gxprob.planning.config import PlannerConfig, ProposalConfig
from gxprob.planning.pose_kernels import (
    log_kernel,
    logsumexp0,
    logsumexp_pairs,
    pair_distances,
    pair_traces,
    same_id_pairs,
)
from gxprob.planning.proposal import kernel_sds, log_proposal, perturb
from gxprob.planning.target import PlanTarget
from tests.planning.conftest import cylinder_view


def poses(n: int, rng: np.random.Generator) -> np.ndarray:
    T = np.repeat(np.eye(4)[None], n, axis=0)
    T[:, :3, :3] = exp_so3(rng.normal(0.0, 0.3, (n, 3)))
    T[:, :3, 3] = rng.normal(0.0, 0.005, (n, 3))
    return T


@pytest.mark.parametrize(("n", "m", "k"), [(37, 53, 5), (40, 30, 1), (7, 0, 3), (0, 9, 3)])
def test_same_id_pairs_are_the_nonzeros_of_the_equality(n, m, k) -> None:
    rng = np.random.default_rng(0)
    ids, cids = rng.integers(0, k, n), rng.integers(0, k + 2, m)  # some centre ids match no pose
    got = same_id_pairs(ids, cids)
    ref = np.nonzero(ids[:, None] == cids[None, :])
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])


def test_pair_distances_by_brute_force() -> None:
    rng = np.random.default_rng(1)
    X, C = poses(20, rng), poses(15, rng)
    n, m = same_id_pairs(rng.integers(0, 3, 20), rng.integers(0, 3, 15))
    angle, d2 = pair_distances(X, C, n, m)
    rel = np.einsum("kji,kjl->kil", C[m, :3, :3], X[n, :3, :3])  # R_c^T R_x
    ref = np.arccos(np.clip(0.5 * (np.trace(rel, axis1=1, axis2=2) - 1.0), -1.0, 1.0))
    np.testing.assert_allclose(angle, ref, rtol=0, atol=1e-7)  # arccos near 0: sqrt(eps)
    np.testing.assert_allclose(d2, ((X[n, :3, 3] - C[m, :3, 3]) ** 2).sum(1), rtol=1e-14)


def test_logsumexp_pairs_is_the_masked_dense_logsumexp() -> None:
    rng = np.random.default_rng(2)
    ids, cids = rng.integers(0, 4, 50), rng.integers(0, 3, 40)  # id 3: poses without centres
    n, m = same_id_pairs(ids, cids)
    values = rng.normal(0.0, 30.0, n.shape[0])
    dense = np.full((50, 40), -np.inf)
    dense[n, m] = values
    with np.errstate(divide="ignore"):
        ref = logsumexp0(dense.T)
    got = logsumexp_pairs(values, n, m, (50, 40))
    assert np.array_equal(np.isinf(got), ids == 3) and np.array_equal(np.isinf(ref), ids == 3)
    fin = ids != 3
    np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-14)


@pytest.mark.parametrize("anisotropic", [False, True])
def test_log_proposal_against_the_dense_mixture(anisotropic) -> None:
    view = cylinder_view()
    cfg = ProposalConfig(anisotropic=anisotropic)
    frame, d = ObjectFrame.from_cloud(view), PrototypeDictionary.builtin()
    target = PlanTarget(
        view, frame, d, None, gripper=DEFAULT_GRIPPER, config=PlannerConfig(proposal=cfg)
    )
    rng = np.random.default_rng(3)
    centres, cids, anchors = target.pair_centres(60, rng, tilt=cfg.task_tilt)
    st, sr = cfg.sigma_t, cfg.sigma_r
    x = perturb(cfg, centres, st, sr, rng, anchors)
    got = log_proposal(cfg, x, cids, centres, cids, st, sr, anchors)
    if not anisotropic:  # the isotropic kernel at every (pose, centre) pair, masked by id
        tr = np.einsum("nij,mij->nm", x[:, :3, :3], centres[:, :3, :3])
        d2 = ((x[:, None, :3, 3] - centres[None, :, :3, 3]) ** 2).sum(-1)
        lk = log_kernel(rotation_angle(tr), d2, st, sr)
    else:  # the anchored kernel pair by pair: the perturbation E = (c A)^-1 x A
        sig_t, sig_r = kernel_sds(cfg, st, sr)
        lk = np.empty((60, 60))
        for a in range(60):  # reference: one centre at a time
            W = np.linalg.inv(centres[a] @ anchors[a])
            E = W[None] @ x @ anchors[a][None]
            w = np.array([_log_rotation(e[:3, :3]) for e in E])
            th = np.linalg.norm(w, axis=1)
            lj = 2.0 * np.log(np.sinc(th / (2.0 * math.pi)))
            lk[:, a] = (
                -0.5 * ((E[:, :3, 3] / sig_t) ** 2).sum(-1)
                - 0.5 * ((w / sig_r) ** 2).sum(-1)
                - np.log(sig_t).sum()
                - np.log(sig_r).sum()
                - 3.0 * math.log(2.0 * math.pi)
                - lj
            )
    lk = np.where(cids[:, None] == cids[None, :], lk, -np.inf)
    ref = np.log(np.exp(lk).sum(axis=1)) - math.log(60)
    np.testing.assert_allclose(got, ref, rtol=1e-9)


@pytest.mark.parametrize("block", [1, 40, 41, 7 * 40 + 3, 1000, 10**9])
def test_log_proposal_in_blocks_is_the_whole_computation_to_the_bit(block) -> None:
    """Blocks of poses (one pose, odd and even rows, a ragged last block) give the bits of the
    unblocked pipeline: one trace product, all pairs at once, one masked logsumexp."""
    rng = np.random.default_rng(5)
    cfg = ProposalConfig()
    x, centres = poses(97, rng), poses(40, rng)
    ids, cids = rng.integers(0, 4, 97), rng.integers(0, 3, 40)  # id 3: poses without centres
    st, sr = cfg.sigma_t, cfg.sigma_r
    n, m = same_id_pairs(ids, cids)
    angle, d2 = pair_distances(x, centres, n, m)
    whole = logsumexp_pairs(log_kernel(angle, d2, st, sr), n, m, (97, 40)) - math.log(40)
    got = log_proposal(cfg, x, ids, centres, cids, st, sr, block=block)
    assert np.isinf(got[ids == 3]).all()
    np.testing.assert_array_equal(got.view(np.int64), whole.view(np.int64))


def test_pair_distances_take_the_traces_given() -> None:
    rng = np.random.default_rng(6)
    X, C = poses(30, rng), poses(12, rng)
    n, m = same_id_pairs(rng.integers(0, 2, 10), rng.integers(0, 2, 12))
    traces = pair_traces(X, C)
    got = pair_distances(X[5:15], C, n, m, traces[5:15])
    ref = pair_distances(X[5:15], C, n, m)
    for g, r in zip(got, ref, strict=True):
        np.testing.assert_array_equal(g.view(np.int64), r.view(np.int64))


def _log_rotation(R: np.ndarray) -> np.ndarray:
    """Rotation vector of one rotation matrix (angle below pi), by its axis and angle."""
    th = math.acos(min(1.0, max(-1.0, 0.5 * (np.trace(R) - 1.0))))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return v * (0.5 if th < 1e-9 else th / (2.0 * math.sin(th)))


def test_random_offsets_are_rigid_seeded_and_have_their_sds() -> None:
    from gxprob.geometry.se3 import log_so3
    from gxprob.planning.pose_kernels import random_offsets

    E = random_offsets(20_000, np.array([0.001, 0.002, 0.003]), 0.05, np.random.default_rng(4))
    R = E[:, :3, :3]
    np.testing.assert_allclose(
        R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_array_equal(E[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (20_000, 4)))
    # per-axis translation sds and the rotation vector's sd, within 3 % (20k draws: the sd of a
    # sample sd is about 0.5 %)
    np.testing.assert_allclose(E[:, :3, 3].std(axis=0), [0.001, 0.002, 0.003], rtol=0.03)
    w, _ = log_so3(R)
    np.testing.assert_allclose(w.std(axis=0), [0.05, 0.05, 0.05], rtol=0.03)
    again = random_offsets(20_000, np.array([0.001, 0.002, 0.003]), 0.05, np.random.default_rng(4))
    np.testing.assert_array_equal(E, again)
