"""The planner's samplers, interchangeable behind one call ``sample(target, budget, rng)``.

A sampler (:class:`Sampler`) draws ``budget`` scored poses from a
:class:`~gxprob.planning.target.PlanTarget` and returns them as :class:`Particles` (poses,
prototype ids, ``log f1``, ``log f2`` and, when it weighs them, their importance weights);
:func:`~gxprob.planning.selection.select` then picks the grasps from them. Two samplers:

* :class:`ImportanceSampler` (the planner's): population Monte Carlo with deterministic-mixture
  weights. Round 0 draws centres from a screened pool (half object samples paired with prototype
  kernels, half antipodal hands), each proposal is a centre perturbed by an SE(3) kernel
  (:mod:`.proposal`), the log weight is ``log f(x, i) - log((1 / M) sum_{m: i_m = i} K(x; c_m))``:
  unbiased for ``Z = int f`` for any choice of centres, so the refinement rounds resample centres
  from the previous weighted particles (systematic, tempered) and shrink the kernels. All rounds
  are pooled as one deterministic mixture (AMIS-style) for the reported ESS and normaliser.
* :class:`MonteCarloSampler` (the paper's baseline, eq. 11): object samples paired with
  prototype kernels, scored as drawn, no weights and no refinement.

A third sampler (say, a sequential Monte Carlo over tempered targets) needs only a ``name`` and a
``sample(target, budget, rng) -> Particles`` that consumes ``rng``; it may use any of the target's
factors and proposal ingredients. A sampler that also takes ``deadline=`` (a
``time.perf_counter()`` value, or None) can serve a plan with a time budget
(``Planner.plan(..., budget_ms=)``): it stops drawing once the deadline has passed, after at least
one batch, and says how much it drew in ``Particles.completed``.

The samplers live here, not in :mod:`gxprob.inference`: their
proposals are SE(3) x prototype-id kernels (:mod:`gxprob.planning.pose_kernels`) around the target's
centres, planning's own machinery; what is target-agnostic (log weights, ESS, systematic
resampling) is :mod:`gxprob.inference.importance`, which they use.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import ValidationError
from gxprob.inference.importance import LogWeights
from gxprob.planning.config import ProposalConfig
from gxprob.planning.pose_kernels import logsumexp0
from gxprob.planning.proposal import log_proposal, perturb
from gxprob.planning.target import Centres, PlanTarget

__all__ = ["ImportanceSampler", "MonteCarloSampler", "Particles", "Sampler"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Particles:
    """Scored poses drawn by a sampler.

    Attributes
    ----------
    poses : (N, 4, 4) float64
    ids : (N,) int64
        Prototype ids.
    log_f1, log_f2 : (N,) float64
        The target's factors (``log f2 = -inf`` where not feasible).
    log_weights : LogWeights, optional
        Importance weights of the particles for the target (``None``: not weighed).
    found : bool
        Whether any draw has a non-zero target.
    rounds : list of dict
        Per-round diagnostics (``n``, ``ess``, ``log_normalizer``, ``sigma_t``).
    completed : float
        Share of the budget drawn (1: all of it; less when a deadline stopped the sampler).
    """

    poses: FloatArray
    ids: NDArray[np.int64]
    log_f1: FloatArray
    log_f2: FloatArray
    log_weights: LogWeights | None = None
    found: bool = False
    rounds: list[dict[str, Any]] = field(default_factory=list)
    completed: float = 1.0

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @property
    def best(self) -> float:
        """The best ``log f1 + log f2`` drawn (``-inf``: none)."""
        return float(np.max(self.log_f1 + self.log_f2, initial=-np.inf))


@runtime_checkable
class Sampler(Protocol):
    """What the planner asks of a sampler: ``budget`` scored poses of ``target`` as particles.

    ``rng`` is consumed (the selection continues from its state), so one seeded generator makes
    the whole plan reproducible.
    """

    name: str

    def sample(self, target: PlanTarget, budget: int, rng: np.random.Generator) -> Particles:
        """``budget`` poses of ``target`` drawn and scored."""
        ...


class MonteCarloSampler:
    """The paper's plain Monte Carlo (eq. 11): ``budget`` centres from object samples paired
    with prototype kernels (no tilt towards f1, no perturbation, no weights)."""

    name = "monte-carlo"

    def sample(
        self,
        target: PlanTarget,
        budget: int,
        rng: np.random.Generator,
        deadline: float | None = None,
    ) -> Particles:
        x, ids, _ = target.pair_centres(int(budget), rng, tilt=0.0)
        if deadline is None:
            lf1, lf2 = target.evaluate(x, ids)
            return Particles(x, ids, lf1, lf2, found=bool(np.isfinite(lf1 + lf2).any()))
        # in four batches, the later ones only while there is time
        lf1, lf2, done = _evaluate_until(target, x, ids, deadline, batch=-(-x.shape[0] // 4))
        x, ids = x[:done], ids[:done]
        found = bool(np.isfinite(lf1 + lf2).any())
        return Particles(x, ids, lf1, lf2, found=found, completed=done / max(int(budget), 1))


class ImportanceSampler:
    """Population Monte Carlo with deterministic-mixture weights (see the module notes).

    Parameters
    ----------
    config : ProposalConfig, optional
    """

    name = "importance"

    def __init__(self, config: ProposalConfig | None = None) -> None:
        self.config = config or ProposalConfig()

    def min_budget(self) -> int:
        """The smallest budget: 16 poses a round."""
        return 16 * self.config.rounds

    def sample(
        self,
        target: PlanTarget,
        budget: int,
        rng: np.random.Generator,
        deadline: float | None = None,
    ) -> Particles:
        """``budget`` poses in ``config.rounds`` rounds; past ``deadline`` (``perf_counter``),
        the rounds left are skipped (round 0 always runs) and the rounds drawn are pooled."""
        cfg = self.config
        if budget < self.min_budget():
            raise ValidationError(f"proposals must be at least {self.min_budget()}, got {budget}")
        n0 = round(int(budget) * (cfg.first_share if cfg.rounds > 1 else 1.0))
        sizes = [n0, *_split(budget - n0, cfg.rounds - 1)]
        # with a deadline, round 0's pool is screened until half the time left (a smaller pool)
        pool_by = None if deadline is None else (time.perf_counter() + deadline) / 2.0
        centres, cids, anch = self.screened_centres(target, sizes[0], rng, deadline=pool_by)
        st, sr = cfg.sigma_t, cfg.sigma_r
        all_x, all_i, all_f1, all_f2 = [], [], [], []
        all_c: list[tuple[FloatArray, NDArray[np.int64], float, float, FloatArray]] = []
        own: list[FloatArray] = []  # each round's log proposal density at its own particles
        rounds = []
        good: tuple[FloatArray, NDArray[np.int64], LogWeights, FloatArray] | None = None
        for r, n in enumerate(sizes):
            if r > 0:
                st, sr = st * cfg.shrink, sr * cfg.shrink
                if good is None:  # nothing found yet: pair afresh instead of refining
                    centres, cids, anch = self.screened_centres(target, n, rng)
                else:
                    # tempered resampling keeps more of the target's modes alive; any choice of
                    # centres leaves the deterministic-mixture weights unbiased
                    tempered = LogWeights(cfg.temper * good[2].values)
                    pick = tempered.resample(n, seed=int(rng.integers(2**31)))
                    centres, cids, anch = good[0][pick], good[1][pick], good[3][pick]
            x = perturb(cfg, centres, st, sr, rng, anch)
            ids = cids
            if deadline is None:
                lf1, lf2 = target.evaluate(x, ids)
            else:  # in batches; the round ends early at the deadline (its first batch runs)
                lf1, lf2, m = _evaluate_until(target, x, ids, deadline)
                # the first m particles and their centres: an i.i.d. round of size m
                x, ids, centres, cids, anch = x[:m], ids[:m], centres[:m], cids[:m], anch[:m]
                n = m
            all_c.append((centres, cids, st, sr, anch))
            lq = log_proposal(cfg, x, ids, centres, cids, st, sr, anch)
            own.append(lq)
            lw = LogWeights(lf1 + lf2 - lq)
            rounds.append(
                {"n": n, "ess": lw.ess, "log_normalizer": lw.log_normalizer, "sigma_t": st}
            )
            all_x.append(x), all_i.append(ids), all_f1.append(lf1), all_f2.append(lf2)
            if np.any(np.isfinite(lw.values)):
                good = (x, ids, lw, anch)
            if deadline is not None and r + 1 < len(sizes) and time.perf_counter() > deadline:
                break
        drawn = sum(x.shape[0] for x in all_x) / max(int(budget), 1)
        X, ID = np.concatenate(all_x), np.concatenate(all_i)
        LF1, LF2 = np.concatenate(all_f1), np.concatenate(all_f2)
        if good is None:  # nothing to pool: no weights
            return Particles(X, ID, LF1, LF2, None, False, rounds, drawn)
        pooled = LogWeights(LF1 + LF2 - self._pooled_log_q(all_x, all_i, all_c, own))
        return Particles(X, ID, LF1, LF2, pooled, True, rounds, drawn)

    def _pooled_log_q(
        self,
        all_x: list[FloatArray],
        all_i: list[NDArray[np.int64]],
        all_c: list[tuple[FloatArray, NDArray[np.int64], float, float, FloatArray]],
        own: list[FloatArray],
    ) -> FloatArray:
        """All rounds as one deterministic mixture (AMIS-style reweighting of every particle),
        ``(N,)``; a round's own particles reuse the density computed for their weights."""
        total = sum(x.shape[0] for x in all_x)
        lq = np.stack(
            [
                np.concatenate(
                    [
                        own[r]
                        if s_ == r
                        else log_proposal(self.config, x_s, i_s, c, ci, s_t, s_r, an)
                        for s_, (x_s, i_s) in enumerate(zip(all_x, all_i, strict=True))
                    ]
                )
                + math.log(c.shape[0] / total)
                for r, (c, ci, s_t, s_r, an) in enumerate(all_c)  # one term per round (a few)
            ]
        )
        return logsumexp0(lq)

    def screened_centres(
        self,
        target: PlanTarget,
        n: int,
        rng: np.random.Generator,
        pool: int = 4,
        defensive: float = 0.1,
        deadline: float | None = None,
    ) -> Centres:
        """``n`` centres resampled from a pool of ``pool * n`` candidates by their cheap factors
        (:meth:`PlanTarget.screen`) and feasibility, mixed with a ``defensive`` share drawn
        uniformly from the pool. Half the pool pairs object samples with prototype kernels (the
        paper's proposal, :meth:`PlanTarget.pair_centres`), half closes across antipodal pairs
        of the completed cloud (:meth:`PlanTarget.antipodal_centres`). The deterministic-mixture
        weights stay unbiased for any choice of centres. With a ``deadline``
        (``perf_counter``) the feasibility test runs on batches of 256 candidates, taken from
        both halves in turn, until it passes; the pool is then the candidates screened (the
        first batch always runs)."""
        cfg = self.config
        half = pool * n // 2
        c, ids, anch = target.pair_centres(pool * n - half, rng, tilt=cfg.task_tilt)
        if cfg.antipodal:
            a, a_ids, a_anch = target.antipodal_centres(half, rng, tilt=cfg.task_tilt)
            c = np.concatenate([c, a])
            ids = np.concatenate([ids, a_ids])
            anch = np.concatenate([anch, a_anch])
        if cfg.lift > 0.0 and target.low:  # hands that would meet the support, raised clear
            c = target.lifted(c, cfg.lift)
        s = target.screen(c)
        fin = np.isfinite(s)
        if deadline is not None and np.any(fin):
            keep = _screen_until(target, c, s, pool * n - half, deadline)
            c, ids, anch, s = c[keep], ids[keep], anch[keep], s[keep]
        elif np.any(fin):
            feasible = target.feasible(c[fin])
            s[np.flatnonzero(fin)[~feasible]] = -np.inf
        if not np.any(np.isfinite(s)):
            pick = rng.choice(c.shape[0], n, replace=True)
            return c[pick], ids[pick], anch[pick]
        w = np.exp(s - s[np.isfinite(s)].max())
        w = (1.0 - defensive) * w / w.sum() + defensive / w.shape[0]
        pick = rng.choice(w.shape[0], n, replace=True, p=w)
        return c[pick], ids[pick], anch[pick]


def _screen_until(
    target: PlanTarget,
    c: FloatArray,
    s: FloatArray,
    split: int,
    deadline: float,
    batch: int = 256,
) -> NDArray[np.int64]:
    """Indices of the pool ``c (P, 4, 4)`` kept when its feasibility test stops at ``deadline``:
    the candidates whose cheap factors ``s (P,)`` are finite are tested in batches, taken from
    the two halves of the pool (before and after ``split``) in turn; ``s`` is set to ``-inf``
    where a tested candidate is not feasible. The candidates not tested are dropped, and so are
    the ones the cheap factors ruled out after the last tested one."""
    idx = np.flatnonzero(np.isfinite(s))
    order = idx[np.argsort(np.where(idx < split, idx, idx - split), kind="stable")]
    done = 0
    while done < order.shape[0]:
        part = order[done : done + batch]
        s[part[~target.feasible(c[part])]] = -np.inf
        done += part.shape[0]
        if time.perf_counter() > deadline:
            break
    if done >= order.shape[0]:
        return np.arange(c.shape[0])
    return np.sort(order[:done])


def _evaluate_until(
    target: PlanTarget,
    x: FloatArray,
    ids: NDArray[np.int64],
    deadline: float,
    batch: int = 64,
) -> tuple[FloatArray, FloatArray, int]:
    """``(log f1, log f2, m)`` of the first ``m`` poses of ``x (M, 4, 4)``, evaluated in batches
    of ``batch`` until the batch that ends past ``deadline`` (the first always runs)."""
    parts, m = [], 0
    while m < x.shape[0]:
        parts.append(target.evaluate(x[m : m + batch], ids[m : m + batch]))
        m = min(m + batch, x.shape[0])
        if time.perf_counter() > deadline:
            break
    lf1, lf2 = (np.concatenate(v) for v in zip(*parts, strict=True))
    return lf1, lf2, m


def _split(n: int, parts: int) -> list[int]:
    if parts <= 0:
        return []
    base = [n // parts] * parts
    for i in range(n - sum(base)):
        base[i] += 1
    return base
