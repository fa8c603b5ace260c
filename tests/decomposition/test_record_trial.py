"""kb.record_trial feeds p(g | m_i, c) (the graspability paper): a tagged trial updates its cluster and direction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.decomposition.model import DecompositionModel
from gxprob.decomposition.regions import cluster_grasp_probability
from gxprob.decomposition.trials import TAG, tag_sweep, tag_trial, trial_tag
from gxprob.errors import ValidationError
from gxprob.geometry.synthetic import Primitive, primitive_view
from gxprob.knowledge.base import KnowledgeBase
from gxprob.models.ellipse_robustness import DIRECTIONS, EllipseRobustness
from gxprob.sim.result import TrialResult, nested

N_TRIALS = 240
RATE = 0.3


def _result(success: bool, seed: int) -> TrialResult:
    """A lift-and-hold outcome as the simulator reports it (no physics needed to record one)."""
    return TrialResult(
        success=bool(success), stage="done" if success else "lift", task=None,
        object_name="can", seed=seed, grasp=nested(np.eye(4)), width=0.05,
    )  # fmt: skip


@pytest.fixture
def kb(tmp_path):
    kb = KnowledgeBase.open(tmp_path / "kb.gxkb")
    for k, az in enumerate((0.0, math.pi)):  # the paper's two cameras facing each other
        cyl = Primitive.cylinder(0.03, 0.16)
        kb.observe(primitive_view(cyl, distance=0.6, azimuth=az, seed=k), "can")
    yield kb
    kb.close()


def test_recorded_trials_update_the_posterior_of_their_cell(kb, tmp_path):
    model = DecompositionModel.default()
    before = kb.decompose("can")
    assert not before.is_empty
    grasp = before.grasp
    c = grasp.info["cluster"]
    assert grasp.info["model"] == model.key
    y = np.random.default_rng(7).random(N_TRIALS) < RATE  # seeded Bernoulli(0.3) outcomes
    steps = 1 + np.arange(N_TRIALS) % model.steps
    for k in range(N_TRIALS):  # one at a time, as trials come in
        kb.record_trial(tag_trial(_result(y[k], k), grasp, "+z", int(steps[k])))

    combined = kb.ellipse_robustness_model().robustness
    evidence = EllipseRobustness(model.robustness.n_clusters)
    evidence.update(np.full(N_TRIALS, c), np.full(N_TRIALS, "+z"), y)  # the batch, at once
    # one at a time equals the batch, on top of the shipped model's campaign counts
    np.testing.assert_array_equal(
        combined.successes - model.robustness.successes, evidence.successes
    )
    np.testing.assert_array_equal(combined.failures - model.robustness.failures, evidence.failures)
    # the evidence's own Beta(1, 1) posterior mean is the conjugate update by hand,
    # (successes + 1) / (trials + 2) (an interval check here could not fail: issue 16)
    z = DIRECTIONS.index("+z")
    assert evidence.mean[c, z] == pytest.approx((y.sum() + 1) / (N_TRIALS + 2), rel=1e-12)
    # and the combined posterior is the exact conjugate update of the shipped one
    a = model.robustness.alpha[c, z] + y.sum()
    b = model.robustness.beta[c, z] + (~y).sum()
    assert combined.mean[c, z] == pytest.approx(a / (a + b), rel=1e-12)
    # untouched cells keep the shipped posterior
    other = np.ones_like(combined.mean, dtype=bool)
    other[c, z] = False
    np.testing.assert_array_equal(combined.mean[other], model.robustness.mean[other])

    # kb.decompose now ranks by the updated p(g | c)
    after = kb.decompose("can")
    p_new = cluster_grasp_probability(combined.mean)
    for region in after:
        assert region.probability == pytest.approx(p_new[region.cluster], rel=1e-12)
    assert p_new[c] != pytest.approx(model.robustness.grasp_probability()[c], abs=1e-6)
    # the log is the truth: a rebuild and a fresh process see the same posterior
    assert kb.verify() == []
    with KnowledgeBase.open(tmp_path / "kb.gxkb") as again:
        np.testing.assert_array_equal(
            again.ellipse_robustness_model().robustness.successes, combined.successes
        )


def test_untagged_and_unmoved_trials_change_no_cell(kb):
    model = DecompositionModel.default()
    grasp = kb.decompose("can").grasp
    kb.record_trial(_result(True, 0))
    kb.record_trial(tag_trial(_result(False, 1), grasp))  # the unmoved grasp: step 0
    assert kb.ellipse_robustness_model() is model
    stored = kb.trials()
    assert TAG not in stored[0]["info"] and stored[1]["info"][TAG]["direction"] is None


def test_tag_sweep_follows_the_sweep_order():
    model = DecompositionModel.default()
    tags = [
        r.info[TAG]
        for r in tag_sweep([_result(True, k) for k in range(12)], _FakeGraspInfo(model), 2)
    ]
    assert [(t["direction"], t["step"]) for t in tags[:4]] == [
        ("+x", 1), ("+x", 2), ("-x", 1), ("-x", 2),
    ]  # fmt: skip
    assert tags[-1]["direction"] == "-z" and all(t["cluster"] == 1 for t in tags)


class _FakeGraspInfo:
    """Only what a decomposed grasp carries in ``info`` (the tagging reads nothing else)."""

    def __init__(self, model: DecompositionModel) -> None:
        self.info = {"model": model.key, "n_clusters": model.robustness.n_clusters, "cluster": 1}


@pytest.mark.parametrize(
    ("cluster", "direction", "step", "match"),
    [
        (99, "+x", 1, "out of range"),
        (0, "up", 1, "unknown direction"),
        (0, "+x", 0, "step >= 1"),
        (0, None, 2, "step 0"),
        (-1, "+x", 1, "integer >= 0"),
    ],
)
def test_bad_tags_are_typed_errors(cluster, direction, step, match):
    with pytest.raises(ValidationError, match=match):
        trial_tag(DecompositionModel.default(), cluster, direction, step)


def test_record_trial_refuses_a_tag_with_other_clusters(kb):
    model = DecompositionModel.default()
    good = trial_tag(model, 0, "+x", 1)
    kb.record_trial(tag_trial(_result(True, 0), good))
    bad = {**good, "n_clusters": good["n_clusters"] + 1}
    with pytest.raises(ValidationError, match="clusters before"):
        kb.record_trial(tag_trial(_result(True, 1), bad))
    assert len(kb.trials()) == 1
