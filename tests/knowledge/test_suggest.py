"""kb.suggest: the expected information gains, the questions and bad input (active learning
against random orders with a simulated teacher: tests/knowledge/test_active_learning.py)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import gxprob as gx
from gxprob.errors import UnknownTaskError, ValidationError
from gxprob.knowledge.records import Demonstration
from gxprob.knowledge.suggest import (
    KINDS,
    beta_information_gain,
    relevance_information_gain,
    trial_questions,
)
from gxprob.models.relevance import RelevanceModel, predict_batch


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


def test_label_gain_is_the_information_about_relevance_on_copies_of_the_model(kb):
    """I(y_c; r | x_c, D) = H(r | x_c, D) - E_y H(r | x_c, y, D), each term from copies of the
    model updated with either answer (the relevance posterior factorises over the attributes
    given the labels): a computation that shares nothing with the enumeration under test."""
    oids, X = _values(kb)
    for task, taught in (("store", ()), ("pour", (("salt cylinder", False),))):
        model = kb._state.tasks[task].affordance.relevance
        model = RelevanceModel.from_dict(model.to_dict(), kb._state.attributes)
        for name, y in taught:  # a negative makes the relevance less certain somewhere
            model.update({k: v[oids.index(kb.object(name).id)] for k, v in X.items()}, y)
        gain, p = relevance_information_gain(model, X)
        names = [a.name for a in kb._state.attributes]
        configs = np.array(np.meshgrid(*[[0, 1]] * len(names), indexing="ij")).reshape(
            len(names), -1
        )
        for c in range(len(oids)):
            x = {k: v[c] for k, v in X.items()}
            pc = model.predict(x)
            assert p[c] == pytest.approx(pc, rel=1e-10)
            mixture, expected = 0.0, 0.0
            for y, w in ((True, pc), (False, 1.0 - pc)):
                copy = RelevanceModel.from_dict(model.to_dict(), kb._state.attributes)
                copy.update(x, y)
                rho = np.array([copy.get()[n] for n in names])[:, None]
                mixture = mixture + w * np.prod(np.where(configs == 1, rho, 1.0 - rho), axis=0)
                expected += w * _entropy(np.clip(rho, 1e-300, 1 - 1e-16)).sum()
            h_mixture = -(mixture * np.log(np.maximum(mixture, 1e-300))).sum()
            assert gain[c] == pytest.approx(h_mixture - expected, rel=1e-7, abs=1e-10)
        assert np.all(gain >= 0.0) and np.all(gain <= math.log(2.0) + 1e-12)


def test_label_gain_is_zero_for_an_answer_the_model_is_sure_of(kb):
    attrs = list(kb._state.attributes)
    model = RelevanceModel(attrs)
    x = {a.name: np.asarray(a.population_mean, dtype=float) for a in attrs}
    for _ in range(60):  # one value afforded, again and again: every configuration predicts 1
        model.update(x, True)
    gain, p = relevance_information_gain(model, {k: v[None] for k, v in x.items()})
    assert p[0] > 0.98 and gain[0] < 0.02 * math.log(2.0)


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


def test_label_gain_in_blocks_of_queries_equals_one_block(kb, monkeypatch):
    from gxprob.knowledge import suggest

    _, X = _values(kb)
    model = kb._state.tasks["pour"].affordance.relevance
    whole = relevance_information_gain(model, X)
    monkeypatch.setattr(suggest, "ENTRIES_PER_BLOCK", 2 ** len(X))  # one query a block
    for a, b in zip(relevance_information_gain(model, X), whole, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)  # BLAS sums by block width


def test_label_gain_refuses_more_attributes_than_it_enumerates(kb):
    import dataclasses

    from gxprob.knowledge.suggest import MAX_ATTRIBUTES

    base = kb._state.attributes[0]
    attrs = [dataclasses.replace(base, name=f"a{i}") for i in range(MAX_ATTRIBUTES + 1)]
    model = RelevanceModel(attrs)
    x = {a.name: np.zeros((1, a.dim)) for a in attrs}
    with pytest.raises(ValidationError, match="fewer attributes"):
        relevance_information_gain(model, x)


def test_too_many_attributes_for_the_label_gain_leave_the_other_questions(kb, monkeypatch, caplog):
    from gxprob.knowledge import suggest

    monkeypatch.setattr(suggest, "MAX_ATTRIBUTES", 2)  # the pack measures 3
    with caplog.at_level("WARNING", logger="gxprob.knowledge.suggest"):
        assert kb.suggest(k=5, kinds="label") == []
    assert "no label questions" in caplog.text
    found = kb.suggest(k=5)
    assert found and all(s.kind != "label" for s in found)


def test_attribute_terms_recombine_into_the_model_prediction(kb):
    """predict's own formula from attribute_log_predictives' (K, M) terms: per attribute the
    relevance-weighted mixture for each label, the label counts, then the normalisation."""
    from gxprob.models.relevance import attribute_log_predictives

    oids, X = _values(kb)
    model = kb._state.tasks["pour"].affordance.relevance
    afforded, not_afforded, irrelevant, odds = attribute_log_predictives(model, X)
    assert afforded.shape == (len(kb._state.attributes), len(oids)) == irrelevant.shape
    r1, r0 = -np.logaddexp(0, -odds)[:, None], -np.logaddexp(0, odds)[:, None]
    log1 = math.log(model.n_positive + 1) + np.logaddexp(r1 + afforded, r0 + irrelevant).sum(0)
    log0 = math.log(model.n_negative + 1) + np.logaddexp(r1 + not_afforded, r0 + irrelevant).sum(0)
    want = [model.predict({k: v[i] for k, v in X.items()}) for i in range(len(oids))]
    np.testing.assert_allclose(1.0 / (1.0 + np.exp(log0 - log1)), want, rtol=1e-10)
