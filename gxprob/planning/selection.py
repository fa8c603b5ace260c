"""The planner's final pick: from the pooled particles to the ``k`` grasps it returns.

A first non-maximum suppression keeps diverse candidates by ``f1 f2``. Each is turned so that
its pads lie flat on the faces it closes on (:meth:`ObjectModel.aligned`), then centred on the
object's axis (:meth:`ObjectModel.centred`) or, failing that, between its contacts
(:meth:`ObjectModel.contact_centred`); the first feasible variant stands for it, the raw particle
only when none is. Copies a few millimetres deeper along the approach (:meth:`ObjectModel.advanced`)
join them. All are ranked by ``log f1`` plus the jittered ``log f2`` (:meth:`Planner.robust_log_f2`)
plus the lever term (:meth:`ObjectModel.log_lever`); on a round section, closing lines off its
axis rank last. A final suppression keeps ``k``. See docs/architecture.md (sessions 3 and 4).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from gxprob.planning.pose_kernels import nms

if TYPE_CHECKING:
    from gxprob.planning.planner import Planner

__all__ = ["Selection", "select"]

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


def select(
    planner: Planner,
    X: FloatArray,
    ID: NDArray[np.int64],
    LF1: FloatArray,
    LF2: FloatArray,
    k: int,
    rng: np.random.Generator,
) -> Selection:
    """The ``k`` grasps to return from particles ``X (N, 4, 4)`` with prototype ids ``ID (N,)``
    and ``log f1``, ``log f2`` ``(N,)`` each; ``rng`` draws the ranking's jitter."""
    cfg = planner.config
    # diverse candidates first (a wider NMS pass), then re-centred and robustly re-ranked
    top = nms(X, LF1 + LF2, max(cfg.centre_top, 4 * k), cfg.nms_distance, cfg.nms_angle)
    # each candidate turned square onto the faces it closes on, then centred on the axis
    # and, failing that, between its contacts; the unturned variants come next, and the raw
    # particle competes only where no variant is feasible
    Xt, it = X[top], ID[top]
    turned = planner.model.aligned(Xt)
    variants = [
        planner.model.centred(turned),
        planner.model.contact_centred(turned),
        planner.model.centred(Xt),
        planner.model.contact_centred(Xt),
    ]
    lf1v, lf2v = planner.evaluate(np.concatenate(variants), np.tile(it, len(variants)))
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
        deeper = np.concatenate([planner.model.advanced(Xc, float(d)) for d in steps])
        ids_d = np.tile(IDc, steps.shape[0])
        lf1d, lf2d = planner.evaluate(deeper, ids_d)
        ok = np.isfinite(lf1d + lf2d)
        Xc, IDc = np.concatenate([Xc, deeper[ok]]), np.concatenate([IDc, ids_d[ok]])
        lf1c, lf2c = np.concatenate([lf1c, lf1d[ok]]), np.concatenate([lf2c, lf2d[ok]])
        best = max(best, float(np.max(lf1d + lf2d, initial=-np.inf)))
    rank = lf1c + planner.robust_log_f2(Xc, IDc, lf2c, rng) + planner.model.log_lever(Xc)
    if planner.model.round_section and cfg.round_miss > 0.0:
        # a parallel jaw that closes off a round section's axis squeezes the object out
        # along its curve: such poses rank only when no centred one is left
        off = planner.model.axis_miss(Xc) > cfg.round_miss
        if np.any(np.isfinite(rank) & ~off):
            rank = np.where(off, -np.inf, rank)
    if np.any(np.isfinite(rank)):
        sel = nms(Xc, rank, k, cfg.nms_distance, cfg.nms_angle)
        return Selection(Xc[sel], IDc[sel], lf1c[sel], lf2c[sel], np.exp(rank[sel]), best)
    keep = nms(X, LF1 + LF2, k, cfg.nms_distance, cfg.nms_angle)
    return Selection(X[keep], ID[keep], LF1[keep], LF2[keep], np.exp(LF1[keep] + LF2[keep]), best)
