"""kb.explain: the examples, relevances, demonstrations, prototypes and trials behind an answer."""

from __future__ import annotations

import dataclasses
import json

import pytest

import gxprob as gx
from gxprob.errors import UnknownObjectError, UnknownTaskError
from gxprob.knowledge.records import Demonstration


@pytest.fixture(scope="module")
def kb():
    with gx.KnowledgeBase.open(":memory:") as base:
        base.load_pack("paper2014")  # fig6: pour (spray at 0.64 +, potato -), store, shake
        yield base


def test_the_affordance_rests_on_the_nearest_examples_and_the_relevances(kb):
    e = kb.explain("salt cylinder", "pour", plan=False)
    belief = kb.affords("salt cylinder", "pour")
    assert (e.probability, e.decision, e.rule_decision) == (
        belief.probability,
        belief.decision,
        belief.rule_decision,
    )
    assert e.taught is None and [a.name for a in e.attributes] == kb.attribute_names
    for a in e.attributes:
        ev = belief.evidence[a.name]
        assert a.nearest_positive.object == "cleaning spray cylinder"
        assert a.nearest_negative.object == "mashed potato cuboid"
        assert a.nearest_positive.distance == pytest.approx(ev.nearest_positive)
        assert a.nearest_negative.distance == pytest.approx(ev.nearest_negative)
        assert (a.relevance, a.irrelevant_by_rule) == (ev.relevance, ev.irrelevant_by_rule)
        assert a.passes_rule == ev.passes_rule
    assert [(c.object, c.fraction, c.weight) for c in e.constraint] == [
        ("cleaning spray cylinder", pytest.approx(0.64), 1.0)
    ]
    assert e.constraint_mode == pytest.approx(kb.task_constraint("pour").mode())
    assert e.grasps == [] and "salt cylinder affords pour" in e.lines()[0]
    json.dumps(e.to_dict())


def test_a_taught_object_says_so_and_a_task_without_grasps_has_no_constraint(kb):
    e = kb.explain("mashed potato cuboid", "pour", plan=False)
    assert e.taught is False and e.attributes[0].nearest_negative.distance == 0.0
    with gx.KnowledgeBase.open(":memory:", prototypes="empty") as other:
        other.load_pack("paper2014", scenario="fig4")
        other.teach(Demonstration(task="lift", object="salt cuboid", afforded=True))
        e = other.explain("salt cylinder", "lift")
        assert e.constraint == [] and e.constraint_mode is None and e.grasps == []
        assert e.attributes[0].nearest_negative is None
        assert any("no grasp demonstration" in n for n in e.notes)


def test_the_top_grasps_name_their_prototypes_demonstrations_and_trials(kb):
    grasps = kb.plan("salt cylinder", "pour", k=3, seed=0)
    e = kb.explain("salt cylinder", "pour", grasps=grasps)
    assert [g.prototype for g in e.grasps] == [int(k) for k in grasps.prototypes]
    rows = kb.prototypes()
    for g in e.grasps:
        assert g.origin == rows[g.prototype]["origin"]
        assert [d["id"] for d in g.demonstrations] == rows[g.prototype]["demonstrations"]
        assert (g.successes, g.failures, g.trials) == (0, 0, [])
    planned = kb.explain("salt cylinder", "pour", k=2)
    assert len(planned.grasps) == 2 and "Grasp 1: prototype" in "\n".join(planned.lines())


@pytest.mark.slow
def test_a_taught_prototype_and_its_trial_appear_in_the_explanation():
    from gxprob import sim
    from gxprob.grasp import PROVENANCE
    from gxprob.models.grasp_success import pose_features

    with gx.KnowledgeBase.open(":memory:") as base, sim.Scene(seed=0) as scene:
        body = scene.add_cylinder(radius=0.035, height=0.19)
        can = base.observe(scene.camera.capture(body), name="can")
        base.teach(Demonstration(task="pour", object="can", grasp=0.7))
        grasps = base.plan(can, "pour", k=2, seed=0)
        result = scene.trial(grasps[0], task="pour")
        k = int(grasps.prototypes[0])
        provenance = {  # what a planned grasp carries to its trial (gxprob.grasp.PROVENANCE)
            "kb": base.id,
            "object_id": can.id,
            "object": "can",
            "task": "pour",
            "prototype": k,
            "features": pose_features(can.frame, grasps.poses[0])[0].tolist(),
        }
        base.record_trial(dataclasses.replace(result, info={**result.info, PROVENANCE: provenance}))
        e = base.explain("can", "pour", grasps=grasps)
    top = e.grasps[0]
    assert top.origin == "builtin" and len(top.trials) == 1
    assert top.successes + top.failures == 1
    assert top.trials[0]["object"] == "can"


@pytest.mark.parametrize(
    ("obj", "task", "error"),
    [
        ("ghost", "pour", UnknownObjectError),
        ("salt cylinder", "juggle", UnknownTaskError),
    ],
)
def test_bad_input_is_refused_and_nothing_is_written(kb, obj, task, error):
    head = len(kb.history())
    with pytest.raises(error, match="first"):
        kb.explain(obj, task)
    assert len(kb.history()) == head
