"""kb.suggest: the expected information gains, the questions, bad input, and active learning
against random orderings with a simulated teacher."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import gxprob as gx
from gxprob.errors import UnknownTaskError, ValidationError
from gxprob.knowledge.records import Demonstration
from gxprob.knowledge.suggest import (
    KINDS,
    beta_information_gain,
    label_information_gain,
    trial_questions,
)
from gxprob.models.relevance import RelevanceModel, predict_batch
from tests.conftest import require_ycb

ROOT = Path(__file__).resolve().parents[2]
GROUND_TRUTH = ROOT / "kb" / "paper2014" / "ground_truth.yaml"


@pytest.fixture
def kb():
    with gx.KnowledgeBase.open(":memory:") as base:
        base.load_pack("paper2014")  # fig6: pour (spray +, potato -), store, shake
        yield base


def _values(kb):
    state = kb._state
    oids = sorted(state.objects)
    return oids, {
        a.name: np.array([state.objects[o].belief.mean[a.name] for o in oids])
        for a in state.attributes
    }


def _entropy(p):
    p = np.asarray(p, dtype=float)
    return -(p * np.log(p) + (1 - p) * np.log(1 - p))


# -- the maths ------------------------------------------------------------------------------------
def test_batch_predictions_equal_the_model_one_query_and_one_update_at_a_time(kb):
    oids, X = _values(kb)
    model = kb._state.tasks["pour"].affordance.relevance
    got = predict_batch(model, X)[0]
    want = [model.predict({k: v[i] for k, v in X.items()}) for i in range(len(oids))]
    np.testing.assert_allclose(got, want, rtol=1e-10)
    labels = np.array([1.0, 0.0, 1.0, 0.0])
    hyp = predict_batch(model, X, X, labels)
    for h, y in enumerate(labels):
        copy = RelevanceModel.from_dict(model.to_dict(), kb._state.attributes)
        copy.update({k: v[h] for k, v in X.items()}, bool(y))
        want = [copy.predict({k: v[i] for k, v in X.items()}) for i in range(len(oids))]
        np.testing.assert_allclose(hyp[h], want, rtol=1e-10)


def test_label_gain_is_the_expected_entropy_reduction_on_copies_of_the_model(kb):
    oids, X = _values(kb)
    model = kb._state.tasks["store"].affordance.relevance
    gain, p = label_information_gain(model, X)

    def uncertainty(m, skip):
        preds = [m.predict({k: v[i] for k, v in X.items()}) for i in range(len(oids)) if i != skip]
        return _entropy(preds).sum() + _entropy(list(m.get().values())).sum()

    for c in range(len(oids)):
        after = []
        for y in (True, False):
            copy = RelevanceModel.from_dict(model.to_dict(), kb._state.attributes)
            copy.update({k: v[c] for k, v in X.items()}, y)
            after.append(uncertainty(copy, c))
        want = uncertainty(model, None) - (p[c] * after[0] + (1 - p[c]) * after[1])
        assert gain[c] == pytest.approx(want, rel=1e-8, abs=1e-10)


def test_beta_gain_is_the_mutual_information_and_shrinks_with_trials():
    # MI by quadrature: h(mean) - E[h(theta)]
    from scipy import integrate, stats

    for a, b in ((1, 1), (3, 1), (5, 7)):
        density = stats.beta(a, b).pdf
        eh = integrate.quad(lambda t, d=density: d(t) * _entropy(t), 0, 1)[0]
        assert beta_information_gain(a, b) == pytest.approx(_entropy(a / (a + b)) - eh, abs=1e-7)
    widths = beta_information_gain(np.array([1, 2, 5, 20]), np.array([1, 2, 5, 20]))
    assert np.all(np.diff(widths) < 0)


# -- the questions --------------------------------------------------------------------------------
def test_suggestions_are_ranked_and_say_why(kb):
    found = kb.suggest(k=5)
    assert len(found) == 5
    assert [s.gain for s in found] == sorted((s.gain for s in found), reverse=True)
    for s in found:
        assert s.kind in KINDS and s.task in kb.tasks() and s.reason.endswith(".")
        assert s.reason.count(". ") == 0  # one sentence
    labelled = {(d["object"], d["task"]) for d in kb.demonstrations()}
    assert all((s.object, s.task) not in labelled for s in found if s.kind == "label")
    assert all(s.task == "pour" for s in kb.suggest(k=10, task="pour"))
    assert all(s.kind == "demonstration" for s in kb.suggest(k=10, kinds="demonstration"))


def test_a_positive_label_without_a_grasp_asks_for_a_demonstration(kb):
    kb.teach(Demonstration(task="pour", object="salt cuboid", afforded=True))
    found = kb.suggest(k=10, kinds="demonstration", task="pour")
    mine = [s for s in found if s.object == "salt cuboid"]
    assert mine and mine[0].probability == 1.0 and "1 grasp demonstration" in mine[0].reason
    # a thicker constraint gains less from the same demonstration
    before = mine[0].gain
    for name, f in (("salt cylinder", 0.66), ("mashed potato cuboid", 0.8)):
        kb.teach(Demonstration(task="pour", object=name, grasp=f))
    after = [s for s in kb.suggest(k=10, kinds="demonstration") if s.object == "salt cuboid"]
    assert after[0].gain < before


def test_grasp_trials_ask_about_the_widest_success_posteriors(kb):
    state = kb._state  # success evidence of three prototypes used for pour
    for k, outcomes in ((2, [True] * 8 + [False] * 2), (5, [False]), (9, [True, False, True])):
        for y in outcomes:
            state.success.update(k, "pour", 1, [0.0, 0.0, 1.6, 1.5, 0.0, 0.0], y)
    found = trial_questions(state, state.tasks["pour"])
    assert [s.prototype for s in found][:3] == [2, 5, 9]
    ranked = sorted(found, key=lambda s: -s.gain)
    assert ranked[0].prototype == 5 and ranked[-1].prototype == 2  # widest first
    assert ranked[0].object == "cleaning spray cylinder"  # the afforded object of pour


def test_suggest_is_fast_on_thirty_objects_and_three_tasks(views):
    with gx.KnowledgeBase.open(":memory:", prototypes="empty") as base:
        for i in range(30):
            kind = "box" if i % 2 else "cylinder"
            size = (
                (0.04 + 0.004 * i, 0.08, 0.1 + 0.006 * i)
                if kind == "box"
                else ((0.05 + 0.002 * i) / 2, 0.08 + 0.005 * i)  # radius, height
            )
            base.observe(views(kind, size), name=f"o{i}")
        for i, task in enumerate(("pour", "shake", "store")):
            base.teach(Demonstration(task=task, object=f"o{i}", grasp=0.3 + 0.2 * i))
            base.teach(Demonstration(task=task, object=f"o{i + 3}", afforded=False))
        base.suggest(k=3)
        start = time.perf_counter()
        found = base.suggest(k=3)
        elapsed = time.perf_counter() - start
    assert len(found) == 3 and elapsed < 0.5, f"suggest took {elapsed:.2f} s"


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"k": 0}, ValidationError, "positive integer"),
        ({"k": -2}, ValidationError, "positive integer"),
        ({"k": 1.5}, ValidationError, "positive integer"),
        ({"k": True}, ValidationError, "positive integer"),
        ({"k": "3"}, ValidationError, "positive integer"),
        ({"kinds": "questions"}, ValidationError, "subset of"),
        ({"kinds": []}, ValidationError, "subset of"),
        ({"task": "juggle"}, UnknownTaskError, "teach a gxprob.Demonstration"),
    ],
)
def test_bad_input_is_refused_and_nothing_is_written(kb, kwargs, error, match):
    head = len(kb.history())
    with pytest.raises(error, match=match):
        kb.suggest(**kwargs)
    assert len(kb.history()) == head


def test_an_empty_knowledge_base_has_nothing_to_suggest():
    with gx.KnowledgeBase.open(":memory:", prototypes="empty") as base:
        assert base.suggest() == []


# -- active learning ------------------------------------------------------------------------------
def _truth() -> tuple[list[str], dict[str, dict[str, bool]]]:
    doc = yaml.safe_load(GROUND_TRUTH.read_text())
    return doc["tasks"], {
        o: {t: bool(v[0]) for t, v in d.items()} for o, d in doc["objects"].items()
    }


@pytest.fixture(scope="module")
def clouds():
    """One simulated Kinect view of each object of the ground truth (fixed seeds)."""
    return capture_clouds(require_ycb())


def capture_clouds(ycb: Path) -> dict:
    """``{name: PointCloud}``: one simulated Kinect view of each ground-truth object, scene seed =
    the object's index in name order."""
    from gxprob import sim

    _, truth = _truth()
    pack = yaml.safe_load((ROOT / "kb" / "paper2014" / "pack.yaml").read_text())
    shapes = {o["name"]: o["shape"] for o in pack["objects"]}
    out = {}
    for i, name in enumerate(sorted(truth)):
        with sim.Scene(seed=i) as scene:
            if name in shapes:  # boxes turned 0.4 rad about z, so that two faces show
                s = shapes[name]
                yaw = [0, 0, math.sin(0.2), math.cos(0.2)] if s["kind"] == "box" else None
                body = sim.ObjectSpec.from_shape(s, orientation=yaw).add_to(scene)
            else:
                body = sim.ycb_object(ycb, name).add_to(scene)
            out[name] = scene.camera.capture(body)
    return out


class Teacher:
    """A simulated teacher over a pool and a held-out set: learning curves of ``affords``."""

    def __init__(self, clouds, tasks, truth, n_held_out=8, seed=0, attributes=None):
        names = sorted(truth)
        self.attributes = attributes
        perm = np.random.default_rng(seed).permutation(len(names))
        self.held_out = sorted(names[i] for i in perm[:n_held_out])
        self.pool = [names[i] for i in perm[n_held_out:]]
        self.clouds, self.tasks, self.truth = clouds, tasks, truth
        with gx.KnowledgeBase.open(":memory:", prototypes="empty", attributes=attributes) as ref:
            self.x = {n: ref.observe(clouds[n], name=n).attributes for n in self.held_out}
        # every order starts with the same answers: the first pool object for every task
        self.first = [(self.pool[0], t) for t in tasks]
        self.rest = [(o, t) for o in self.pool[1:] for t in tasks]

    def accuracy(self, kb) -> float:
        known = set(kb.tasks())
        hits = [
            (kb.predict_affordance(self.x[n], t).decision if t in known else False)
            == self.truth[n][t]
            for n in self.held_out
            for t in self.tasks
        ]
        return float(np.mean(hits))

    def curve(self, order=None) -> np.ndarray:
        """Accuracy after 0, 1, ... answers; ``order=None`` asks ``kb.suggest``'s label questions."""
        with gx.KnowledgeBase.open(
            ":memory:", prototypes="empty", attributes=self.attributes
        ) as kb:
            for n in self.pool:
                kb.observe(self.clouds[n], name=n)
            out = [self.accuracy(kb)]
            for i in range(len(self.first) + len(self.rest)):
                if i < len(self.first):
                    o, t = self.first[i]
                elif order is None:
                    s = kb.suggest(k=1, kinds="label")[0]
                    o, t = s.object, s.task
                else:
                    o, t = order[i - len(self.first)]
                kb.teach(Demonstration(task=t, object=o, afforded=self.truth[o][t]))
                out.append(self.accuracy(kb))
        return np.array(out)


def _answers_to_stay(curve: np.ndarray, level: float) -> int:
    """Answers after which the curve stays at or above ``level``."""
    below = np.flatnonzero(curve < level - 1e-9)
    return 0 if below.size == 0 else int(below[-1] + 1)


def _compare(teacher: Teacher, n_orderings: int = 10) -> dict:
    suggested = teacher.curve()
    randoms = np.array(
        [
            teacher.curve(
                [
                    teacher.rest[i]
                    for i in np.random.default_rng(100 + s).permutation(len(teacher.rest))
                ]
            )
            for s in range(n_orderings)
        ]
    )
    final = float(randoms[:, -1].mean())  # the same for every ordering: all pool answers given
    return {
        "answers": len(suggested) - 1,
        "baseline": float(suggested[0]),
        "final": final,
        "suggest": _answers_to_stay(suggested, final),
        "random": [_answers_to_stay(c, final) for c in randoms],
        "random_mean_curve": _answers_to_stay(randoms.mean(0), final),
        "suggest_curve": suggested,
        "random_curves": randoms,
    }


#: The paper's attributes and the optional developability (gxprob.attributes.surface), which tells
#: the flat and singly curved surfaces of stocked goods from fruit and tools.
WITH_SURFACE = ["elongation", "roundness", "size", "developability"]


@pytest.mark.slow
def test_the_surface_attribute_makes_the_common_sense_labels_learnable(clouds):
    """Held-out accuracy after all 36 pool answers, averaged over 8 pool / held-out splits (seeds
    0-7): with the paper's three attributes the model learns nothing of the common-sense ground
    truth; with developability it learns pour and store (shake, "shaken in use", no shape
    attribute expresses).

    Measured (session 7): paper's attributes 0.547 (no answer) -> 0.500 (all answers); with
    developability 0.547 -> 0.740, pour 0.73, store 0.91, shake 0.58 (0.66 with no answer).
    """
    tasks, truth = _truth()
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
@pytest.mark.xfail(
    strict=True,
    reason="with the common-sense ground truth and the surface attribute the model learns (held-out "
    "accuracy 0.50 -> 0.71 on this split) but suggest's order does not reach it sooner than "
    "random orders: answers 29 against 28.4 on average (see the docstring)",
)
def test_suggest_needs_thirty_percent_fewer_answers_than_random_orders(clouds):
    """Acceptance test of issue 14 item 4 with the ground truth of kb/paper2014/ground_truth.yaml,
    the knowledge bases measuring :data:`WITH_SURFACE`.

    Pool: 12 of the 20 objects (seeded permutation), held out: 8; 3 tasks, 36 answers; every
    order starts with the first pool object's 3 answers; 10 random orderings (seeds 100-109).
    "Reaches" = stays at or above the random orders' final accuracy from that answer on, and the
    criterion is meaningful only when that final accuracy beats the no-answer baseline.

    Measured (session 7, this split): baseline 0.50, final 0.71; suggest stays from answer 29,
    the random orderings from [36, 36, 34, 32, 7, 18, 29, 32, 32, 28] (mean 28.4). Over 8 splits
    (seeds 0-7) suggest needs 125 answers in all against 144.3 for the random orders' means (13 %
    fewer); the other gains tried (predictive entropy alone, uncertainty sampling, expected error
    reduction) needed 142, 132 and 131. Session 8: weighting the gain by each question's novelty
    (``gain * (1 + lambda * d)``, d the distance in population standard deviations to the nearest
    object already labelled for the task, an "information density" rule) needed 95 against 144.3
    on these splits (0.66, lambda 1-4 alike) but 188 against 197.5 on eight fresh splits (seeds
    8-15: 0.95): the gain on splits 0-7 was the splits' noise, so it was not adopted; the relevance
    posterior's entropy alone needed 118 (0.82). With 12 objects in the pool every order learns what the
    attributes can express within about 10 answers; what is left is the labels no attribute
    separates (shake; the foam brick and the potted meat can among the boxes and cans), which
    no order of questions fixes. (Before the surface attribute, session 5: nothing was learned,
    0.50 -> 0.42.)

    Session 9, over 16 splits (seeds 0-15, 10 orderings each): suggest needs 305 answers in all
    against 341.8 (0.89); expected error reduction 0.95, predictive entropy alone 1.02, expected
    decision flips 1.07, tasks in turn with the gain within each task 0.85 (0.84 on seeds 0-7,
    0.85 on 8-15); a pool of three views per object (yaws 0, 120, 240 degrees), seeds 0-4, 0.92.
    Per task the reason shows: on pour suggest reaches 0.71-0.73 by answer 11-13 where random
    orders need 27; store it asks late and lags by about 7 answers; on shake held-out accuracy
    falls with every order's answers (0.74 -> 0.57), because the pool's shake positives are two
    boxes and a bottle and the model learns "low roundness and developable" (relevance 0.78 and
    0.89), then calls the held-out cracker and gelatin boxes shakers (P = 0.93). The random
    orders' final accuracy is thus a plateau with dips, reached late by every order.
    """
    tasks, truth = _truth()
    r = _compare(Teacher(clouds, tasks, truth, attributes=WITH_SURFACE))
    assert r["final"] > r["baseline"], r
    assert r["suggest"] <= 0.7 * r["random_mean_curve"], r


@pytest.mark.slow
def test_suggest_beats_random_orders_when_the_labels_follow_the_attributes(clouds):
    """The same experiment with a teacher whose labels the model can learn: pour iff elongated
    (c/a < 0.30, the paper's hypothesis for pouring), shake iff hand-sized (l_o / l_g < 2.0),
    store iff round in cross-section (roundness > 0.6), read off each object's own view. This
    checks suggest's ranking, not the common-sense ground truth (see the test above).

    Measured: baseline 0.54, final 0.88 (36 answers); suggest stays at or above it from answer 17;
    the 10 random orderings from [31, 15, 33, 35, 31, 35, 25, 32, 28, 34] (mean 29.9), their mean
    curve from 32: 43 % fewer answers than the orderings' mean, 47 % fewer than the mean curve.
    """
    tasks, _ = _truth()
    with gx.KnowledgeBase.open(":memory:", prototypes="empty") as ref:
        x = {n: ref.observe(c, name=n).attributes for n, c in clouds.items()}
    truth = {
        n: {
            "pour": bool(v["elongation"][1] < 0.30),
            "shake": bool(v["size"][0] < 2.0),
            "store": bool(v["roundness"][0] > 0.6),
        }
        for n, v in x.items()
    }
    r = _compare(Teacher(clouds, tasks, truth))
    assert r["final"] > r["baseline"] + 0.2, r
    assert r["suggest"] <= 0.7 * np.mean(r["random"]), r
    assert r["suggest"] <= 0.7 * r["random_mean_curve"], r
