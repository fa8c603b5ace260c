"""What the teacher should show next (active learning): the questions whose answers are expected
to reduce the knowledge base's uncertainty most. A mixin of
:class:`~gxprob.knowledge.base.KnowledgeBase`.

Three kinds of question, each scored by an expected information gain in nats:

``"label"``
    Does object ``o`` afford task ``T``? What is uncertain about ``T``'s affordance is which
    attributes decide it: the relevance indicators ``r = (r_1 .. r_K)`` of
    :class:`~gxprob.models.relevance.RelevanceModel`, whose posterior the answers update. The gain
    of asking about ``c`` is the mutual information between its answer ``y_c`` and ``r`` (the
    expected information gain on the relevance posterior; "BALD", Houlsby et al. 2011)::

        IG(c) = h(P(y_c = 1 | x_c, D)) - sum_r P(r | x_c, D) h(P(y_c = 1 | x_c, r, D))

    with ``h`` the binary entropy; the joint ``P(r, y | x_c, D)`` is proportional to
    ``prod_k P(r_k | D) * P(y | y_D) * prod_k p(x_k | y, r_k, D_k)`` (the model's own factors), so
    its sum over ``r`` is the model's predictive. The ``2^K`` configurations are enumerated, as a
    matrix product over the attributes, for every open question at once. An answer the model is
    sure of tells nothing, and neither does one on which every likely configuration agrees: the
    class centres are integrated out, so once a task's relevance is certain every label gain is
    0 and the demonstrations and grasp trials come first. A knowledge base measuring more than
    :data:`MAX_ATTRIBUTES` attributes gets no label questions (a warning says why).
    Measured on the common-sense ground truth (docs/architecture.md, "Active learning that asks
    about the relevance", session 10), this needs fewer answers than the expected reduction of
    the summed prediction and relevance entropies that ``suggest`` used before.
``"demonstration"``
    Show a grasp on ``o`` for ``T``: ``o`` is labelled afforded without a grasp, or unlabelled and
    predicted afforded. The task constraint (Hjelm et al. 2014, eq. 3-5) places components of width
    ``sigma`` at the demonstrated fractions with weights ``alpha_n = l_n / l_g``; read as
    measurements of where ``T`` wants the hand, with precision ``alpha_n / sigma^2`` each and a
    uniform prior on [0, 1] (variance 1/12), one more demonstration of weight ``alpha_c`` tells
    ``1/2 log(1 + alpha_c / (sigma^2 lambda))`` nats, ``lambda`` the current precision, times
    the probability that ``o`` affords ``T`` at all. A thin constraint (few components) gains
    most.
``"grasp trials"``
    Try a prototype for ``T`` (one used for ``T``: tried for it, or holding a part of one of its
    demonstrations): the mutual information between the next outcome and the success rate of its
    Beta posterior (:class:`~gxprob.models.grasp_success.GraspSuccess`),
    ``h(E theta) - E h(theta)``, largest for the widest posteriors.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gxprob.errors import ValidationError
from gxprob.hand import GripperSpec
from gxprob.knowledge.access import KnowledgeBaseAccess
from gxprob.knowledge.state import KnowledgeState, TaskState
from gxprob.models.base import FloatArray
from gxprob.models.relevance import RelevanceModel, attribute_log_predictives, predict_batch

__all__ = [
    "KINDS",
    "LOCATION_PRIOR_VARIANCE",
    "SuggestMixin",
    "Suggestion",
    "beta_information_gain",
    "predict_batch",
    "relevance_information_gain",
]

log = logging.getLogger(__name__)

KINDS = ("label", "demonstration", "grasp trials")
"""The kinds of question :meth:`SuggestMixin.suggest` asks, in their order for equal gains."""

LOCATION_PRIOR_VARIANCE = 1.0 / 12.0
"""Variance of the uniform prior on [0, 1] of a task's grasp location (demonstration gains)."""


@dataclass(frozen=True)
class Suggestion:
    """One question for the teacher.

    Attributes
    ----------
    kind : {"label", "demonstration", "grasp trials"}
    object : str or None
        The object to show (None for a grasp trial when the task has no afforded object yet).
    task : str
    gain : float
        Expected information gain of the answer (nats).
    reason : str
        Why, in one sentence.
    probability : float
        ``P(affords)`` of the object for labels and demonstrations; the posterior mean success of
        the prototype for grasp trials.
    prototype : int or None
        The prototype to try (grasp trials only).
    """

    kind: str
    object: str | None
    task: str
    gain: float
    reason: str
    probability: float
    prototype: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return dict(vars(self))


# ------------------------------------------------------------------------------------------------
# The maths, vectorised
# ------------------------------------------------------------------------------------------------
def _entropy(p: FloatArray) -> FloatArray:
    """Binary entropy (nats) elementwise."""
    q = np.clip(p, 1e-300, 1.0)
    r = np.clip(1.0 - p, 1e-300, 1.0)
    return -(p * np.log(q) + (1.0 - p) * np.log(r))


def _log_sigmoid(z: FloatArray) -> FloatArray:
    return -np.logaddexp(0.0, -np.asarray(z, dtype=np.float64))


MAX_ATTRIBUTES = 12
"""The label gain enumerates ``2^K`` relevance configurations; more attributes are refused."""

ENTRIES_PER_BLOCK = 1 << 18
"""(configuration, query) pairs of one block of the label gain: bounds its memory (about 20 MB)."""


def _block_gain(
    C: FloatArray, prior: FloatArray, log_n: tuple[float, float], terms: Sequence[FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """:func:`relevance_information_gain` of one block of queries: ``C`` (R, K) configurations,
    ``prior`` (R,) their log posterior, ``log_n`` the log label counts plus one (not afforded,
    afforded), ``terms`` the (K, m) per-attribute log predictives (afforded, not afforded,
    irrelevant)."""
    afforded, not_afforded, irrelevant = terms
    shared = (1.0 - C) @ irrelevant  # (R, m)
    log_joint = (
        np.stack([log_n[0] + C @ not_afforded + shared, log_n[1] + C @ afforded + shared], axis=-1)
        + prior[:, None, None]
    )  # (R, m, 2) log P(r, y, x | D) up to a constant
    joint = np.exp(log_joint - log_joint.max(axis=(0, 2), keepdims=True))
    joint /= joint.sum(axis=(0, 2), keepdims=True)  # P(r, y | x, D)
    p = joint[..., 1].sum(0)
    per_r = joint.sum(-1)  # (R, m) P(r | x, D)
    given_r = joint[..., 1] / np.maximum(per_r, 1e-300)
    return np.maximum(_entropy(p) - (per_r * _entropy(given_r)).sum(0), 0.0), p


def relevance_information_gain(
    model: RelevanceModel, X: Mapping[str, FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """Mutual information between the answer of each of M label questions and the relevance
    configuration of the task's attributes (module docstring).

    Parameters
    ----------
    model : RelevanceModel
        The task's relevance model (left unchanged).
    X : dict name -> (M, dim) array
        The attribute values of the unlabelled objects.

    Returns
    -------
    gain : (M,) float64
        In nats, in ``[0, log 2]``.
    probability : (M,) float64
        The current ``P(affords)`` of each object (the model's predictive).

    Raises
    ------
    ValidationError
        The model has more than :data:`MAX_ATTRIBUTES` attributes.
    """
    afforded, not_afforded, irrelevant, odds = attribute_log_predictives(model, X)  # (K, M)
    K, M = afforded.shape
    if K > MAX_ATTRIBUTES:
        raise ValidationError(
            f"the label gain enumerates 2^K relevance configurations; {K} attributes are more "
            f"than {MAX_ATTRIBUTES}: open the knowledge base with fewer attributes"
        )
    C = ((np.arange(2**K)[:, None] >> np.arange(K)) & 1).astype(np.float64)  # (R, K)
    prior = C @ _log_sigmoid(odds) + (1.0 - C) @ _log_sigmoid(-odds)  # (R,) log P(r | D)
    log_n = (math.log(model.n_negative + 1.0), math.log(model.n_positive + 1.0))
    step = max(1, ENTRIES_PER_BLOCK // len(C))
    gain, p = np.zeros(M), np.zeros(M)
    for start in range(0, M, step):  # blocks of queries: bounded memory for many objects
        block = slice(start, start + step)
        terms = (afforded[:, block], not_afforded[:, block], irrelevant[:, block])
        gain[block], p[block] = _block_gain(C, prior, log_n, terms)
    return gain, p


def beta_information_gain(a: FloatArray, b: FloatArray) -> FloatArray:
    """Mutual information (nats) between the next Bernoulli outcome and ``theta ~ Beta(a, b)``:
    ``h(a / (a + b)) - E[h(theta)]``, elementwise."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    m = a / (a + b)
    from scipy.special import digamma  # lazily: scipy.special costs 0.3 s at start

    expected = digamma(a + b + 1.0) - m * digamma(a + 1.0) - (1.0 - m) * digamma(b + 1.0)
    return _entropy(m) - expected


# ------------------------------------------------------------------------------------------------
# The questions of one task
# ------------------------------------------------------------------------------------------------
def _values(state: KnowledgeState, oids: Sequence[int]) -> dict[str, FloatArray]:
    means = [state.objects[o].belief.mean for o in oids]
    return {
        a.name: np.array([m[a.name] for m in means], dtype=np.float64).reshape(len(oids), a.dim)
        for a in state.attributes
    }


def _labels(state: KnowledgeState, task: TaskState) -> dict[int, tuple[bool, float | None]]:
    """Object id -> (afforded, fraction) of the task's current demonstrations."""
    return {oid: (afforded, f) for oid, afforded, f, _ in task.demos.values()}


def label_questions(state: KnowledgeState, task: TaskState) -> list[Suggestion]:
    """The label question of every object without a label for ``task``."""
    labelled = _labels(state, task)
    open_ = sorted(o for o in state.objects if o not in labelled)
    if not open_:
        return []
    if len(state.attributes) > MAX_ATTRIBUTES:
        log.warning(
            "no label questions: the label gain enumerates 2^K relevance configurations and the "
            "knowledge base measures %d attributes (at most %d)",
            len(state.attributes),
            MAX_ATTRIBUTES,
        )
        return []
    gain, p = relevance_information_gain(task.affordance.relevance, _values(state, open_))
    return [
        Suggestion(
            "label",
            state.objects[o].name,
            task.name,
            float(g),
            f"P(affords {task.name}) = {pr:.2f} for {state.objects[o].name}; its answer is "
            f"expected to tell {g:.2f} nats about which attributes decide {task.name}.",
            float(pr),
        )
        for o, g, pr in zip(open_, gain, p, strict=True)
    ]


def demonstration_questions(
    state: KnowledgeState, task: TaskState, gripper: GripperSpec
) -> list[Suggestion]:
    """A grasp demonstration on each object that affords ``task`` (or probably does) but has no
    demonstrated grasp for it."""
    labelled = _labels(state, task)
    candidates = [o for o, (aff, f) in labelled.items() if aff and f is None]
    unlabelled = sorted(o for o in state.objects if o not in labelled)
    probability = dict.fromkeys(candidates, 1.0)
    if unlabelled:
        p = predict_batch(task.affordance.relevance, _values(state, unlabelled))[0]
        probability.update({o: float(q) for o, q in zip(unlabelled, p, strict=True) if q > 0.5})
    sigma2 = task.constraint.sigma**2
    precision = 1.0 / LOCATION_PRIOR_VARIANCE + task.weight_total / sigma2
    out = []
    for o in sorted(probability):
        obj = state.objects[o]
        if obj.frame is None:
            continue
        alpha = float(obj.frame.extents[0]) / gripper.palm_height
        gain = probability[o] * 0.5 * math.log1p(alpha / (sigma2 * precision))
        out.append(
            Suggestion(
                "demonstration",
                obj.name,
                task.name,
                gain,
                f"the {task.name} constraint rests on {task.n_components} grasp "
                f"demonstration(s); a grasp on {obj.name} (l/l_g = {alpha:.2f}, P(affords) = "
                f"{probability[o]:.2f}) is expected to tell {gain:.2f} nats about where to grasp.",
                probability[o],
            )
        )
    return out


def trial_questions(state: KnowledgeState, task: TaskState) -> list[Suggestion]:
    """A grasp trial of each prototype used for ``task`` (tried for it, or holding a part of one
    of its demonstrations)."""
    cells, _ = state.success.keys()
    used = {k for k, t in cells if t == task.name}
    demos = set(task.demos)
    book = state.book if (state._book is not None or used) else None
    if book is not None:
        for k in range(len(book)):
            if book.opened_by[k] in demos or demos.intersection(book.joined[k]):
                used.add(k)
    if not used:
        return []
    positives = [o for o, (aff, _) in _labels(state, task).items() if aff]
    target = None
    if positives:  # the afforded object least tried for the task, a simulated one first
        target = min(
            positives,
            key=lambda o: (
                state.objects[o].simulated is None,
                len(state.success.tried(o, task.name)[1]),
                state.objects[o].name,
            ),
        )
    ks = np.array(sorted(used))
    s, f = np.array([state.success.counts(int(k), task.name) for k in ks], dtype=float).T
    a, b = state.success.alpha0 + s, state.success.beta0 + f
    gains = beta_information_gain(a, b)
    name = None if target is None else state.objects[target].name
    out = []
    for k, ak, bk, g in zip(ks, a, b, gains, strict=True):
        mean = ak / (ak + bk)
        sd = math.sqrt(ak * bk / ((ak + bk) ** 2 * (ak + bk + 1.0)))
        where = f" on {name}" if name else ""
        out.append(
            Suggestion(
                "grasp trials",
                name,
                task.name,
                float(g),
                f"prototype {int(k)}'s success for {task.name} is uncertain (Beta({ak:g}, "
                f"{bk:g}): mean {mean:.2f}, sd {sd:.2f}); a trial{where} is expected to tell "
                f"{g:.2f} nats about it.",
                float(mean),
                int(k),
            )
        )
    return out


# ------------------------------------------------------------------------------------------------
# The mixin
# ------------------------------------------------------------------------------------------------
def _check_k(k: Any) -> int:
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k <= 0:
        raise ValidationError(f"k is how many suggestions to return, a positive integer; got {k!r}")
    return int(k)


def _check_kinds(kinds: Iterable[str] | str | None) -> tuple[str, ...]:
    if kinds is None:
        return KINDS
    if not isinstance(kinds, str | Iterable):
        raise ValidationError(
            f"kinds must be a kind or a non-empty subset of {KINDS}, got {kinds!r}"
        )
    chosen = (kinds,) if isinstance(kinds, str) else tuple(kinds)
    bad = [c for c in chosen if c not in KINDS]
    if bad or not chosen:
        raise ValidationError(f"kinds must be a non-empty subset of {KINDS}, got {kinds!r}")
    return chosen


class SuggestMixin(KnowledgeBaseAccess):
    """``suggest``: what the teacher should show next, and why."""

    def suggest(
        self,
        k: int = 3,
        *,
        task: str | None = None,
        kinds: Iterable[str] | str | None = None,
    ) -> list[Suggestion]:
        """The ``k`` questions whose answers are expected to reduce the uncertainty most.

        A read: nothing is written. See the module docstring for the gains.

        Parameters
        ----------
        k : int
            How many suggestions (> 0).
        task : str, optional
            Only questions about this task (default: every task taught so far).
        kinds : str or sequence of str, optional
            Only these kinds (:data:`KINDS`; default all).

        Returns
        -------
        list of Suggestion
            Best first (largest gain; ties by kind, task, object). Empty before any
            demonstration: a first one for a task is the teacher's to choose.

        Raises
        ------
        ValidationError
            ``k`` is not a positive integer, or ``kinds`` names an unknown kind.
        UnknownTaskError
            ``task`` has not been taught.
        """
        self._check_open()
        k, chosen = _check_k(k), _check_kinds(kinds)
        out: list[Suggestion] = []
        with self._reading() as state:
            tasks = [self._task(state, task)] if task is not None else state.tasks.values()
            for t in tasks:
                if "label" in chosen:
                    out += label_questions(state, t)
                if "demonstration" in chosen:
                    out += demonstration_questions(state, t, self._gripper)
                if "grasp trials" in chosen:
                    out += trial_questions(state, t)
        if not out:
            log.info("nothing to suggest: teach a first demonstration, or observe more objects")
        out.sort(key=lambda s: (-s.gain, KINDS.index(s.kind), s.task, s.object or ""))
        return out[:k]
