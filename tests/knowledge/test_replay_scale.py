"""The fast replay (issue 18, Scale) changes no result: the rule's deferred pair counts are the
integers an update-by-update count gives, the attribute belief's cached posterior is the one it
recomputes, and a knowledge base's state after a replay equals the incremental one to the bit."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import gxprob as gx
from gxprob.attributes.registry import Attribute
from gxprob.models.affordance import AffordanceModel
from gxprob.models.attribute_belief import AttributeBelief
from gxprob.models.induction import TransferByAttribute
from tests.knowledge.test_fast_open import describe, replayed


def _unused(*_: Any) -> np.ndarray:
    raise AssertionError("the models never call the attribute function")


def _attribute(name: str, dim: int, epsilon: float) -> Attribute:
    return Attribute(
        name=name,
        dim=dim,
        fn=_unused,
        low=(0.0,) * dim,
        high=(1.0,) * dim,
        noise=(0.02,) * dim,
        scale=(0.07,) * dim,
        epsilon=epsilon,
    )


ATTRS = [_attribute("a", 2, 0.15), _attribute("b", 1, 0.05), _attribute("c", 3, 0.3)]


def _state(rule: TransferByAttribute) -> tuple[Any, ...]:
    irrelevant = rule.irrelevant  # counts the deferred rows first
    return irrelevant, dict(rule._pairs), rule.to_dict()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_deferred_pair_counts_are_the_update_by_update_counts(seed):
    """Random adds, supersedes, relabels and removals (with and without forget) on an eager and a
    deferred rule, read at random moments: the same pair counts, decisions and storage."""
    rng = np.random.default_rng(seed)
    eager, deferred = TransferByAttribute(ATTRS), TransferByAttribute(ATTRS, deferred_counts=True)
    # few distinct points on a coarse grid, so that many pairs fall within epsilon
    grid = rng.uniform(0, 1, (12, 6)).round(1)
    nonzero_seen = False
    for step in range(400):
        op = rng.random()
        key = int(rng.integers(0, 25))
        if op < 0.7:
            p = grid[rng.integers(0, len(grid))]
            x = {"a": p[:2], "b": p[2:3], "c": p[3:]}
            afforded, was_negative = bool(rng.random() < 0.6), bool(rng.random() < 0.1)
            for rule in (eager, deferred):
                rule.update(key, x, afforded, was_negative=was_negative)
        elif key in eager:
            forget = bool(rng.random() < 0.3)
            a, b = eager.remove(key, forget=forget), deferred.remove(key, forget=forget)
            assert (a.afforded, a.ever_negative) == (b.afforded, b.ever_negative)
        if rng.random() < 0.15 or step == 399:
            assert _state(deferred) == _state(eager)
            q = grid[rng.integers(0, len(grid))]
            query = {"a": q[:2], "b": q[2:3], "c": q[3:]}
            assert vars(deferred.decide(query)) == vars(eager.decide(query))
            nonzero_seen |= any(c > 0 for c in eager._pairs.values())
    assert nonzero_seen  # the counts were exercised, not all zero
    # the count from scratch agrees too: every row deferred at once
    fresh = TransferByAttribute(ATTRS, deferred_counts=True)
    for key in eager:
        ex = eager.example(key)
        fresh.update(key, ex.x, ex.afforded, was_negative=ex.ever_negative)
    assert fresh.irrelevant == eager.irrelevant and fresh._pairs == eager._pairs


def test_deferred_affordance_model_answers_as_the_eager_one():
    rng = np.random.default_rng(3)
    eager, deferred = AffordanceModel(ATTRS, "t"), AffordanceModel(ATTRS, "t", deferred_counts=True)
    X = rng.uniform(0, 1, (60, 6)).round(1)
    for i, p in enumerate(X):
        for m in (eager, deferred):
            m.update(i % 40, {"a": p[:2], "b": p[2:3], "c": p[3:]}, bool(i % 3))
    query = {"a": X[0, :2], "b": X[0, 2:3], "c": X[0, 3:]}
    assert deferred.predict(query) == eager.predict(query)
    assert deferred.to_dict() == eager.to_dict()


def test_the_cached_posterior_is_the_recomputed_one_and_cannot_be_mutated():
    belief = AttributeBelief(ATTRS)
    rng = np.random.default_rng(4)
    views = [{"a": rng.uniform(0, 1, 2), "b": rng.uniform(0, 1, 1), "c": rng.uniform(0, 1, 3)}]
    views += [{k: v + 0.01 for k, v in views[0].items()}]
    belief.update(views[0])
    first = belief.mean
    first["a"][:] = 99.0  # a caller's copy
    belief.update(views[1])
    again = AttributeBelief(ATTRS)
    for v in views:
        again.update(v)
    for name, (mean, std) in belief.get().items():
        m2, s2 = again._posterior(again._specs[[s.name for s in again._specs].index(name)])
        assert np.array_equal(mean, m2) and np.array_equal(std, s2)
        assert not np.array_equal(belief.mean[name], first[name])
    belief.remove(views[1])
    restored = AttributeBelief.from_dict(belief.to_dict(), ATTRS)
    assert all(np.array_equal(belief.mean[k], restored.mean[k]) for k in "abc")
    merged = belief.merge(again)
    assert merged.n_views == 3
    want = AttributeBelief(ATTRS)
    for v in (views[0], views[0], views[1]):
        want.update(v)
    assert all(np.allclose(merged.mean[k], want.mean[k], rtol=1e-15) for k in "abc")


def test_a_replayed_state_is_the_incremental_one_to_the_bit(tmp_path, views):
    """Many relabels, negatives turned positive and observes that move labelled beliefs: the
    state a write built event by event, one replayed and one loaded from the snapshots agree
    (the rule's irrelevance included, read after all the deferred rows)."""
    path = tmp_path / "kb.sqlite"
    shapes = [
        views("cylinder", ((0.05 + 0.01 * i) / 2, 0.1 + 0.02 * i), 10.0 + 5 * i) for i in range(5)
    ]
    rng = np.random.default_rng(5)
    with gx.KnowledgeBase.open(path) as kb:
        for i, cloud in enumerate(shapes):
            kb.observe(cloud, f"object {i}")
        for k in range(60):
            task, obj = f"task {k % 3}", f"object {int(rng.integers(0, 5))}"
            if rng.random() < 0.3:
                demo = gx.Demonstration(task=task, object=obj, afforded=False)
            else:
                demo = gx.Demonstration(task=task, object=obj, grasp=float(rng.uniform(0.1, 0.9)))
            kb.teach(demo)
            if k % 17 == 0:
                kb.observe(shapes[int(rng.integers(0, 5))], obj)
        incremental = describe(kb._state)
        assert describe(replayed(kb)) == incremental
        assert kb.verify() == []
    with gx.KnowledgeBase.open(path) as fast, gx.KnowledgeBase.open(path, replay=True) as full:
        assert describe(fast._state) == describe(full._state) == incremental


@pytest.mark.parametrize(
    "damage", ["fraction = 1.5", "length_ratio = -1.0", "length_ratio = NULL"], ids=str
)
def test_a_grasp_component_out_of_range_is_refused_at_open(tmp_path, views, caplog, damage):
    """The constraint models are built on first use, but their components are checked at open:
    a damaged row makes the open fall back to the replay instead of failing later."""
    import logging

    import sqlalchemy as sa

    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        kb.observe(views("cylinder", (0.033, 0.12), 10.0), "can")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.7))
    engine = sa.create_engine(f"sqlite:///{path}")
    with engine.begin() as conn:
        conn.exec_driver_sql(f"UPDATE gx_demonstrations SET {damage}")
    engine.dispose()
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="gxprob.knowledge.base"):
        kb = gx.KnowledgeBase.open(path, check=False)
    with kb:
        lines = " ".join(r.getMessage() for r in caplog.records)
        assert "grasp component" in lines and "loaded from the snapshots" not in lines
        assert len(kb._state.tasks["pour"].constraint) == 1  # the replay's, from the log


def test_opening_a_file_from_its_snapshots_imports_no_heavy_library(tmp_path, views):
    """A fresh process that opens a taught file from its snapshots (the fast open) imports
    neither torch, pyro, open3d, scipy nor pybullet."""
    import subprocess
    import sys

    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        kb.observe(views("cylinder", (0.033, 0.12), 10.0), "can")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.7))
    code = (
        "import logging, sys, gxprob as gx\n"
        "logging.basicConfig(level=logging.INFO, format='%(message)s')\n"
        f"gx.KnowledgeBase.open({str(path)!r}).close()\n"
        "heavy = ('torch', 'pyro', 'open3d', 'scipy', 'pybullet')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "loaded from the snapshots" in out.stderr
    assert out.stdout.strip() == "[]"
