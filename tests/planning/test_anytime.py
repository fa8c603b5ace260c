"""The anytime plan (issue 15, item 4): ``kb.plan(..., budget_ms=)`` returns the best grasps found
within a time budget, says how much of the search ran, and is the full plan when the budget does
not bind (up to the float32 rounding of f2 in batches: the scores to 1e-5)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import gxprob as gx
from gxprob.errors import ValidationError
from gxprob.planning.planner import SEARCH_SHARE
from gxprob.planning.samplers import MonteCarloSampler

OBJECT = "salt cylinder"


@pytest.fixture(scope="module")
def kb():
    base = gx.KnowledgeBase.open(":memory:")
    base.load_pack("paper2014")
    yield base
    base.close()


def test_a_budget_that_does_not_bind_gives_the_full_plan(kb) -> None:
    full = kb.plan(OBJECT, "pour", k=3, seed=0)
    roomy = kb.plan(OBJECT, "pour", k=3, seed=0, budget_ms=60_000)
    np.testing.assert_allclose(roomy.poses, full.poses, atol=1e-9)
    np.testing.assert_allclose(roomy.scores, full.scores, rtol=1e-5)
    assert roomy.info["search_completed"] == 1.0 and roomy.info["within_budget"]
    assert roomy.info["budget_ms"] == 60_000.0
    assert "search_completed" not in full.info  # no budget, no word of it


def test_a_tight_budget_stops_the_search_early_and_says_so(kb) -> None:
    t0 = time.perf_counter()
    quick = kb.plan(OBJECT, "pour", k=3, seed=0, budget_ms=1)
    elapsed = time.perf_counter() - t0
    full = kb.plan(OBJECT, "pour", k=3, seed=0)
    assert len(quick) >= 1 and np.isfinite(quick.scores).all()
    # one batch of 64 of round 0's 512 proposals, no refinement rounds, no escalation
    assert quick.info["search_completed"] == pytest.approx(64 / 1024)
    assert len(quick.info["rounds"]) == 1 and quick.info["rounds"][0]["n"] == 64
    assert quick.info["escalations"] == 0 and not quick.info["within_budget"]
    assert quick.scores[0] <= full.scores[0]  # the full search finds at least as good a top
    assert elapsed < full.info["plan_time"] + 1.0  # and the short one is not slower


@pytest.mark.parametrize("bad", [0, -5.0, math.nan, math.inf, "100", True])
def test_a_bad_budget_is_a_typed_error(kb, bad) -> None:
    with pytest.raises(ValidationError, match="budget_ms"):
        kb.plan(OBJECT, "pour", budget_ms=bad)


def test_kb_plan_takes_a_sampler(kb) -> None:
    plans = kb.plan(OBJECT, "pour", k=1, sampler=MonteCarloSampler(), budget_ms=2000.0)
    assert plans.info["planner"] == "monte-carlo" and len(plans) == 1
    assert kb.plan(OBJECT, "pour", k=1).info["planner"] == "importance"  # the default
    head = len(kb.history())
    with pytest.raises(ValidationError, match="sample"):
        kb.plan(OBJECT, "pour", sampler="monte-carlo")
    assert len(kb.history()) == head


def test_monte_carlo_stops_at_its_deadline_in_batches(kb) -> None:
    from gxprob.planning.planner import Planner

    rec = kb.object(OBJECT)
    p = Planner(
        kb.view(rec),
        rec.frame,
        kb.prototype_dictionary(),
        kb.task_constraint("pour"),
        gripper=kb.gripper,
        sampler=MonteCarloSampler(),
    )
    rng = np.random.default_rng(0)
    past = time.perf_counter() - 1.0  # already over: the first of four batches runs
    particles = p.sampler.sample(p.target, 400, rng, deadline=past)
    assert len(particles) == 100 and particles.completed == pytest.approx(0.25)
    whole = p.sampler.sample(p.target, 400, np.random.default_rng(0), deadline=None)
    assert len(whole) == 400 and whole.completed == 1.0
    # the batches are the same poses, scored the same (f2 in float32 blocks: to 1e-6)
    np.testing.assert_array_equal(particles.poses, whole.poses[:100])
    fin = np.isfinite(whole.log_f2[:100])
    np.testing.assert_array_equal(np.isfinite(particles.log_f2), fin)
    np.testing.assert_allclose(particles.log_f2[fin], whole.log_f2[:100][fin], rtol=1e-6)
    assert 0.0 < SEARCH_SHARE < 1.0
