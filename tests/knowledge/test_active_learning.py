"""Active learning (issue 14 item 4): ``kb.suggest``'s order of label questions against random
orders, with a simulated teacher answering from the ground truth of kb/paper2014/ground_truth.yaml
(the machinery: tests/knowledge/active_learning.py)."""

from __future__ import annotations

import numpy as np
import pytest

import gxprob as gx
from gxprob.knowledge.records import Demonstration
from tests.conftest import require_ycb
from tests.knowledge.active_learning import (
    WITH_SURFACE,
    Teacher,
    capture_clouds,
    ground_truth,
    over_splits,
)

#: The splits of the acceptance test: pool / held-out permutations with these seeds. The label
#: gain was chosen on 0-15; 16-47 were not looked at before it was.
SPLITS = range(48)
#: The splits of the test with the labels that follow the attributes.
FOLLOWS_SPLITS = range(16)


@pytest.fixture(scope="module")
def clouds():
    """One simulated Kinect view of each object of the ground truth (fixed seeds)."""
    return capture_clouds(require_ycb())


@pytest.mark.slow
def test_replayed_random_orders_give_the_knowledge_base_curves(clouds):
    """The curves are replayed on the task models (``Teacher.replay``): of random orders, and of
    the order ``kb.suggest`` asks in; a knowledge base taught the same answers gives the same
    accuracies, to the bit."""
    tasks, truth = ground_truth()
    for seed, attributes, labels in (
        (0, WITH_SURFACE, truth),
        (5, WITH_SURFACE, truth),
        (0, None, follows_the_attributes(clouds)),  # the paper's attributes, the second truth
    ):
        teacher = Teacher(clouds, tasks, labels, seed=seed, attributes=attributes)
        for order in teacher.random_orders(2):
            np.testing.assert_array_equal(teacher.replay(order), teacher.curve(order))
        order = teacher.suggested_order()
        assert sorted(order) == sorted(teacher.rest)  # every question once
        np.testing.assert_array_equal(teacher.replay(order), teacher.curve())


def follows_the_attributes(clouds) -> dict[str, dict[str, bool]]:
    """Labels the paper's attributes express, read off each object's own view: pour iff elongated
    (c/a < 0.30, the paper's hypothesis for pouring), shake iff hand-sized (l_o / l_g < 2.0),
    store iff round in cross-section (roundness > 0.6)."""
    with gx.KnowledgeBase.open(":memory:", prototypes="empty") as ref:
        x = {n: ref.observe(c, name=n).attributes for n, c in clouds.items()}
    return {
        n: {
            "pour": bool(v["elongation"][1] < 0.30),
            "shake": bool(v["size"][0] < 2.0),
            "store": bool(v["roundness"][0] > 0.6),
        }
        for n, v in x.items()
    }


@pytest.mark.slow
def test_the_surface_attribute_makes_the_common_sense_labels_learnable(clouds):
    """Held-out accuracy after all 36 pool answers, averaged over 8 pool / held-out splits (seeds
    0-7): with the paper's three attributes the model learns nothing of the common-sense ground
    truth; with developability it learns pour and store (shake, "shaken in use", no shape
    attribute expresses).

    Measured (session 7): paper's attributes 0.547 (no answer) -> 0.500 (all answers); with
    developability 0.547 -> 0.740, pour 0.73, store 0.91, shake 0.58 (0.66 with no answer).
    """
    tasks, truth = ground_truth()
    result = {}
    for attributes in (None, WITH_SURFACE):
        base, final, per_task = [], [], []
        for seed in range(8):
            teacher = Teacher(clouds, tasks, truth, seed=seed, attributes=attributes)
            with gx.KnowledgeBase.open(":memory:", prototypes="empty", attributes=attributes) as kb:
                for n in teacher.pool:
                    kb.observe(clouds[n], name=n)
                base.append(teacher.accuracy(kb))
                for o, t in teacher.first + teacher.rest:
                    kb.teach(Demonstration(task=t, object=o, afforded=truth[o][t]))
                final.append(teacher.accuracy(kb))
                per_task.append(
                    {
                        t: np.mean(
                            [
                                kb.predict_affordance(teacher.x[n], t).decision == truth[n][t]
                                for n in teacher.held_out
                            ]
                        )
                        for t in tasks
                    }
                )
                assert kb.verify() == []
        result[attributes is None] = (
            np.mean(base),
            np.mean(final),
            {t: np.mean([p[t] for p in per_task]) for t in tasks},
        )
    (b0, f0, _), (b1, f1, tasks1) = result[True], result[False]
    assert f0 <= b0 + 0.02, result  # nothing learned (measured 0.547 -> 0.500)
    assert f1 >= b1 + 0.12, result  # measured +0.19
    assert tasks1["store"] >= 0.8 and tasks1["pour"] >= 0.65, result  # measured 0.91, 0.73


@pytest.mark.slow
def test_suggest_needs_thirty_percent_fewer_answers_than_random_orders(clouds):
    """Acceptance test of issue 14 item 4 with the ground truth of kb/paper2014/ground_truth.yaml,
    the knowledge bases measuring :data:`WITH_SURFACE`.

    Per split: a pool of 12 of the 20 objects (seeded permutation), 8 held out; 3 tasks, 36
    answers; every order starts with the first pool object's 3 answers; 10 random orderings
    (seeds 100-109). "Reaches" = stays at or above the random orders' final accuracy from that
    answer on. A split counts when that final accuracy beats the no-answer baseline (else there
    is nothing to reach). Over the splits :data:`SPLITS` that count (43 of 48):

    - the learning curves averaged over the splits (suggest's, and the random orders' mean):
      suggest stays at or above the final accuracy (0.766, from 0.552 with no answer) from
      answer 19, the random orders from 34 (0.56), and first reaches it at 19 against 34;
    - per split against the random orders' mean curve, summed: 708 answers against 1190 (0.59);
    - per split against each random ordering's own answers (their mean), summed: 708 against
      1016.4 (0.70; reported, not asserted).

    By blocks of 16 splits: 0-15 (the gain was chosen on these; 14 count) averaged 15 against
    32, summed 214 against 352 and 296.9; 16-31 (14 count) 15 against 34, 209 against 405 and
    349.6; 32-47 (15 count) 36 against 35 (first reach 21 against 35), 285 against 433 and
    369.9. See docs/architecture.md, "Active learning that asks about the relevance".

    Before session 10 the gain was the expected reduction of the summed entropies of the
    predictions and the relevance marginals; over all 16 splits 0-15 (the two that do not count
    included) it needed 305 answers against 387 for the mean curves (0.79) and 341.8 for the
    orderings (0.89), where the new gain needs 237 (0.61, 0.69); the other rules tried
    (sessions 7-10: predictive entropy, uncertainty sampling, expected error reduction, decision
    flips, tasks in turn, information density, typicality, a tempered predictive, a
    learnability weight) gave 0.82-1.07 of the orderings' answers.
    """
    tasks, truth = ground_truth()
    r = over_splits(clouds, tasks, truth, SPLITS, attributes=WITH_SURFACE)
    report = {k: r[k] for k in ("splits", "averaged", "reached", "summed", "final", "baseline")}
    assert r["splits"] >= 40 and r["final"] > r["baseline"] + 0.1, report
    assert r["averaged"][0] <= 0.7 * r["averaged"][1], report  # measured 19 against 34
    assert r["reached"][0] <= 0.7 * r["reached"][1], report  # measured 19 against 34
    assert r["summed"][0] <= 0.7 * r["summed"][1], report  # measured 708 against 1190


@pytest.mark.slow
def test_suggest_beats_random_orders_when_the_labels_follow_the_attributes(clouds):
    """The same experiment with a teacher whose labels the model can learn: pour iff elongated
    (c/a < 0.30, the paper's hypothesis for pouring), shake iff hand-sized (l_o / l_g < 2.0),
    store iff round in cross-section (roundness > 0.6), read off each object's own view. This
    checks suggest's ranking, not the common-sense ground truth (see the test above).

    Measured (session 7, the gain of that time): baseline 0.54, final 0.88 (36 answers); suggest
    stayed at or above it from answer 17; the 10 random orderings from [31, 15, 33, 35, 31, 35,
    25, 32, 28, 34] (mean 29.9), their mean curve from 32. Session 10, the relevance information
    gain, over the splits 0-15 (all 16 count): the averaged curves first reach the final 0.901
    (0.464 with no answer) at answer 26 (suggest) and 36 (random orders); summed per split, 371
    answers to stay against 515 for the mean curves (0.72) and 436.1 for the orderings (0.85).
    Split 0 alone, which this test used before, was a lucky split for the old gain (17 against
    29.9) and an unlucky one for the new (35): one split says little.
    """
    tasks, _ = ground_truth()
    truth = follows_the_attributes(clouds)
    r = over_splits(clouds, tasks, truth, FOLLOWS_SPLITS)
    report = {k: r[k] for k in ("splits", "averaged", "reached", "summed", "final", "baseline")}
    assert r["splits"] >= 12 and r["final"] > r["baseline"] + 0.2, report
    assert r["reached"][0] <= 0.8 * r["reached"][1], report  # measured 26 against 36
    assert r["summed"][0] <= 0.8 * r["summed"][1], report  # measured 371 against 515
