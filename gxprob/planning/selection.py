"""The planner's final pick: from the sampler's particles to the ``k`` grasps it returns.

``select(target, particles, k, rng)``: a first non-maximum suppression keeps diverse candidates by
``f1 f2``. Each is turned so that its pads lie flat on the faces it closes on
(:meth:`ObjectModel.aligned`), then centred on the object's axis (:meth:`ObjectModel.centred`) or,
failing that, between its contacts (:meth:`ObjectModel.contact_centred`); the first feasible variant
stands for it, the raw particle only when none is. Copies a few millimetres deeper along the
approach (:meth:`ObjectModel.advanced`) join them. All are ranked by ``log f1`` plus the jittered
``log f2`` (:func:`robust_log_f2`) plus the lever term (:meth:`ObjectModel.log_lever`); on a round
section, closing lines off its axis rank last. A final suppression keeps ``k``.
:func:`select_top` is the plain suppression the Monte Carlo baseline keeps its best with.
See docs/architecture.md (sessions 3 and 4).
"""

from __future__ import annotations

import logging
import math
import warnings
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from gxprob.planning.config import SelectionConfig
from gxprob.planning.pose_kernels import logsumexp0, nms, random_offsets
from gxprob.planning.samplers import Particles
from gxprob.planning.target import PlanTarget

__all__ = ["Selection", "robust_log_f2", "select", "select_top", "trusted"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


class Selection(NamedTuple):
    """The ``K <= k`` grasps picked, best first."""

    poses: FloatArray  # (K, 4, 4)
    ids: NDArray[np.int64]  # (K,) prototype ids
    log_f1: FloatArray  # (K,)
    log_f2: FloatArray  # (K,)
    ranking: FloatArray  # (K,) what they are ranked by (exp of the rank)
    best: float  # the best log f1 f2 among the variants and deeper copies scored (-inf: none)


def robust_log_f2(
    target: PlanTarget,
    poses: FloatArray,
    ids: NDArray[np.int64],
    lf2: FloatArray,
    rng: np.random.Generator,
    config: SelectionConfig | None = None,
) -> FloatArray:
    """log of f2 times feasibility averaged over ``robust_draws`` jittered copies of each
    pose (``(M,)``), an estimate of the target under execution noise: ranks broad maxima of
    f2 that stay feasible when the hand lands a few millimetres off (a pad that clears the
    surface by a millimetre, an approach that grazes an edge) above narrow ones. A jittered
    pose that is not feasible counts ``robust_infeasible`` times its f2, so that a pose all of
    whose copies fail still ranks by its shape match. Infeasible poses stay ``-inf``.
    ``config`` defaults to the target's selection settings."""
    cfg = target.config.selection if config is None else config
    S = cfg.robust_draws
    if S < 1 or poses.shape[0] == 0:
        return lf2
    # common random numbers: every pose gets the same S offsets, in its own frame, so that
    # the ranking compares poses, not the luck of their draws
    E = random_offsets(S, cfg.robust_t, cfg.robust_r, rng)
    jit = (poses[:, None] @ E[None]).reshape(-1, 4, 4)
    lj = target.log_f2(jit, np.repeat(ids, S))
    fin = np.isfinite(lj)
    if np.any(fin):
        feasible = np.zeros(lj.shape[0], dtype=bool)
        feasible[fin] = target.feasible(jit[fin])
        lj = np.where(feasible, lj, lj + math.log(cfg.robust_infeasible))
    avg = logsumexp0(lj.reshape(-1, S).T) - math.log(S)  # log of the mean over the copies
    return np.where(np.isfinite(lf2), avg, -np.inf)


def trusted(rank: FloatArray, log_success: FloatArray, cfg: SelectionConfig) -> FloatArray:
    """``(M,)`` the ranking with the evidence: ``min(r - max r + w, 0) + e r + log P``, with
    ``r`` the model's ranking (``log f1 f2`` with its robust and lever terms), ``w`` the trust
    window and ``e`` the tie-break. Inside the window the candidates differ by their success
    probability (and by ``e r``, the model's order, where that is equal); below it, by the model
    and the evidence together. The map of ``r`` is strictly increasing, so with an equal ``P``
    everywhere the order is the model's own. ``log f2`` is a density on SE(3) whose peaks span
    several nats within millimetres, which would otherwise drown a posterior whose logarithm
    moves by one or two: a grasp that failed twice would be planned again."""
    fin = np.isfinite(rank)
    if not np.any(fin):
        return rank + log_success
    top = float(rank[fin].max())
    w, e = float(cfg.trust_window), float(cfg.trust_tiebreak)
    return np.minimum(rank - top + w, 0.0) + e * rank + log_success


def select_top(
    target: PlanTarget, particles: Particles, k: int, config: SelectionConfig | None = None
) -> Selection:
    """The ``k`` best particles by ``f1 f2`` after non-maximum suppression (no refinement)."""
    cfg = target.config.selection if config is None else config
    X, lf1, lf2 = particles.poses, particles.log_f1, particles.log_f2
    keep = nms(X, lf1 + lf2, int(k), cfg.nms_distance, cfg.nms_angle)
    score = lf1[keep] + lf2[keep]
    return Selection(
        X[keep], particles.ids[keep], lf1[keep], lf2[keep], np.exp(score), particles.best
    )


def select(
    target: PlanTarget,
    particles: Any,
    k: Any,
    rng: Any,
    *old: Any,
    config: SelectionConfig | None = None,
) -> Selection:
    """The ``k`` grasps to return from the sampler's particles; ``rng`` draws the ranking's
    jitter; ``config`` defaults to the target's selection settings.

    The call of release 0.2, ``select(planner, X, ID, LF1, LF2, k, rng)``, still works for one
    release with a ``DeprecationWarning``.
    """
    if not isinstance(particles, Particles):
        warnings.warn(
            "select(planner, X, ID, LF1, LF2, k, rng) is deprecated; call "
            "select(target, Particles(X, ID, LF1, LF2), k, rng) (the old form goes in the next "
            "release)",
            DeprecationWarning,
            stacklevel=2,
        )
        particles, k, rng = Particles(particles, k, rng, old[0]), old[1], old[2]
        target = getattr(target, "target", target)  # a Planner stands for its target
    return _select(
        target, particles, int(k), rng, target.config.selection if config is None else config
    )


def _select(
    target: PlanTarget,
    particles: Particles,
    k: int,
    rng: np.random.Generator,
    cfg: SelectionConfig,
) -> Selection:
    X, ID, LF1, LF2 = particles.poses, particles.ids, particles.log_f1, particles.log_f2
    model = target.model
    # diverse candidates first (a wider NMS pass), then re-centred and robustly re-ranked
    prior = target.log_prior
    first = LF1 + LF2 if prior is None else LF1 + LF2 + prior(X, ID)
    top = nms(X, first, max(cfg.centre_top, 4 * k), cfg.nms_distance, cfg.nms_angle)
    if target.candidates is not None:  # the caller's own (grasps that worked here before)
        Xe, ie = target.candidates
        lf1e, lf2e = target.evaluate(Xe, ie)
        top = np.concatenate([top, X.shape[0] + np.arange(Xe.shape[0])])
        X, ID = np.concatenate([X, Xe]), np.concatenate([ID, ie])
        LF1, LF2 = np.concatenate([LF1, lf1e]), np.concatenate([LF2, lf2e])
    # each candidate turned square onto the faces it closes on, then centred on the axis
    # and, failing that, between its contacts; the unturned variants come next, and the raw
    # particle competes only where no variant is feasible
    Xt, it = X[top], ID[top]
    turned = model.aligned(Xt)
    variants = [
        model.centred(turned),
        model.contact_centred(turned),
        model.centred(Xt),
        model.contact_centred(Xt),
    ]
    lf1v, lf2v = target.evaluate(np.concatenate(variants), np.tile(it, len(variants)))
    lf1v, lf2v = lf1v.reshape(len(variants), -1), lf2v.reshape(len(variants), -1)
    # the best target value found counts the variants too: they were scored
    best = float(np.max(lf1v + lf2v))
    feasible = np.isfinite(lf1v + lf2v)  # (variants, candidates)
    choice = np.where(feasible.any(axis=0), feasible.argmax(axis=0), -1)
    pick, cols, raw = np.maximum(choice, 0), np.arange(Xt.shape[0]), choice < 0
    Xc = np.where(raw[:, None, None], Xt, np.stack(variants)[pick, cols])
    lf1c = np.where(raw, LF1[top], lf1v[pick, cols])
    lf2c = np.where(raw, LF2[top], lf2v[pick, cols])
    IDc = it
    logger.debug("variants chosen (raw first): %s", np.bincount(choice + 1, minlength=5))
    if cfg.advance_steps > 0:
        # deeper copies along the approach (the fraction kept): a deeper hand holds a box by
        # more of its pads and nearer its centre of mass; the ranking decides
        steps = cfg.advance_step * np.arange(1, cfg.advance_steps + 1)
        copies = [model.advanced(Xc, float(d)) for d in steps]
        if cfg.to_support and target.low:  # as deep as the table lets it
            copies.append(target.down_to_support(Xc, float(steps[-1])))
        deeper = np.concatenate(copies)
        ids_d = np.tile(IDc, len(copies))
        lf1d, lf2d = target.evaluate(deeper, ids_d)
        ok = np.isfinite(lf1d + lf2d)
        Xc, IDc = np.concatenate([Xc, deeper[ok]]), np.concatenate([IDc, ids_d[ok]])
        lf1c, lf2c = np.concatenate([lf1c, lf1d[ok]]), np.concatenate([lf2c, lf2d[ok]])
        best = max(best, float(np.max(lf1d + lf2d, initial=-np.inf)))
    rank = lf1c + robust_log_f2(target, Xc, IDc, lf2c, rng, cfg) + model.log_lever(Xc)
    if prior is not None:
        rank = trusted(rank, prior(Xc, IDc), cfg)
    if model.round_section and cfg.round_miss > 0.0:
        # a parallel jaw that closes off a round section's axis squeezes the object out
        # along its curve: such poses rank only when no centred one is left
        off = model.axis_miss(Xc) > cfg.round_miss
        if np.any(np.isfinite(rank) & ~off):
            rank = np.where(off, -np.inf, rank)
    if np.any(np.isfinite(rank)):
        sel = nms(Xc, rank, k, cfg.nms_distance, cfg.nms_angle)
        return Selection(Xc[sel], IDc[sel], lf1c[sel], lf2c[sel], np.exp(rank[sel]), best)
    keep = nms(X, LF1 + LF2, k, cfg.nms_distance, cfg.nms_angle)
    return Selection(X[keep], ID[keep], LF1[keep], LF2[keep], np.exp(LF1[keep] + LF2[keep]), best)
