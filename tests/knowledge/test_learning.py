"""The knowledge base learns how to grasp (issue 14): the part under a taught pose joins its own
prototype dictionary, planned grasps carry their provenance, a recorded trial is evidence for its
prototype and the object's tried poses, and all of it is event-logged on SQLite and PostgreSQL."""

from __future__ import annotations

import numpy as np
import pytest

import gxprob as gx
from gxprob.errors import (
    CloudError,
    KnowledgeBaseError,
    UnknownObjectError,
    ValidationError,
)
from gxprob.grasp import PROVENANCE
from gxprob.knowledge import loading
from gxprob.knowledge.prototype_book import PrototypeBook, part_from_payload, part_payload
from gxprob.models.prototypes import PrototypeDictionary, extract_part
from tests.knowledge._support import FakeTrial
from tests.planning.conftest import side_grasp

CAN = ("cylinder", (0.033, 0.12))
BOTTLE = ("cylinder", (0.025, 0.19))


def _taught(kb: gx.KnowledgeBase, views, heights=(0.05, 0.07)) -> list[int]:
    kb.observe(views(*CAN), "can")
    kb.observe(views(*BOTTLE), "bottle")
    ids = []
    for name, h in (("can", heights[0]), ("bottle", heights[1]), ("can", heights[1])):
        ids.append(kb.teach(gx.Demonstration(task="pour", object=name, grasp=side_grasp(h))))
    return ids


def test_a_pose_adds_its_part_and_the_log_rebuilds_it(location, views) -> None:
    _, where = location
    with gx.KnowledgeBase.open(where) as kb:
        builtin = len(PrototypeDictionary.builtin())
        ids = _taught(kb, views)
        rows = kb.prototypes()
        joined = sorted(i for r in rows for i in r["demonstrations"])
        assert joined == sorted(ids)  # every pose joined or opened exactly one prototype
        assert len(rows) >= builtin and all(r["origin"] == "builtin" for r in rows[:builtin])
        counts = kb.prototype_dictionary().counts
        base = PrototypeDictionary.builtin().counts
        assert int(counts.sum() - base.sum()) == 3
        assert kb.verify() == []
        taught = {k: v for k, v in kb.stored_snapshots().items() if k.startswith("prototype/")}
        assert taught and taught == {k: v for k, v in kb.rebuild().items() if k in taught}
    with gx.KnowledgeBase.open(where) as again, gx.KnowledgeBase.open(where, replay=True) as full:
        with again._store.read() as conn:  # the fast open reads the prototype snapshots
            loaded, reason = loading.load_state(conn, again._new_state())
        assert loaded is not None, reason
        assert [{**r, "success": {}} for r in loaded.book.rows()] == rows
        assert again.prototypes() == rows == full.prototypes()
        assert np.array_equal(again.prototype_dictionary().counts, counts)


def test_one_at_a_time_equals_the_dictionary_fitted_in_order(views) -> None:
    kb = gx.KnowledgeBase.open(":memory:")
    _taught(kb, views)
    # the same parts, cut from the same stored views, added to a fresh book in teaching order
    book = PrototypeBook("builtin")
    for demo, (name, h) in zip(
        range(3), (("can", 0.05), ("bottle", 0.07), ("can", 0.07)), strict=True
    ):
        part = extract_part(kb.view(name), side_grasp(h), kb.gripper)
        book.add(part_from_payload(part_payload(part)), side_grasp(h), demo)
    mine = kb.prototype_dictionary()
    assert np.array_equal(mine.counts, book.dictionary.counts) and len(mine) == len(book)
    # each part went to the same prototype (the book numbers its demonstrations 0, 1, 2)
    ids = [d["id"] for d in kb.demonstrations(current=False)]
    assert [[ids[i] for i in j] for j in book.joined] == [
        r["demonstrations"] for r in kb.prototypes()
    ]


def test_an_empty_start_learns_only_the_taught_grasps(tmp_path, views) -> None:
    path = tmp_path / "empty.sqlite"
    with gx.KnowledgeBase.open(path, prototypes="empty") as kb:
        assert kb.prototypes() == []
        kb.observe(views(*CAN), "can")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.6))  # a fraction: no part
        assert kb.prototypes() == []
        with pytest.raises(ValidationError, match="empty"):
            kb.plan("can", "pour", k=1)
        demo = kb.teach(gx.Demonstration(task="pour", object="can", grasp=side_grasp(0.06)))
        (row,) = kb.prototypes()
        assert row["origin"] == "taught" and row["opened_by"] == demo
        assert len(kb.plan("can", "pour", k=1, proposals=256)) == 1
    with pytest.raises(KnowledgeBaseError, match="started 'empty'"):
        gx.KnowledgeBase.open(path, prototypes="builtin")
    with pytest.raises(ValidationError, match="prototypes must be one of"):
        gx.KnowledgeBase.open(tmp_path / "other.sqlite", prototypes="mine")


def test_a_pose_with_no_surface_under_the_hand_is_refused_and_writes_nothing(views) -> None:
    kb = gx.KnowledgeBase.open(":memory:")
    kb.observe(views(*CAN), "can")
    before = len(kb.history())
    for dz in (10.0, -0.5):
        far = side_grasp(0.06)
        far[2, 3] += dz
        with pytest.raises(CloudError, match="no object surface under the hand"):
            kb.teach(gx.Demonstration(task="pour", object="can", grasp=far))
    assert len(kb.history()) == before and kb.demonstrations() == []


def _outcome(grasp: gx.Grasp, success: bool) -> FakeTrial:
    return FakeTrial(success, "pour", "can", {PROVENANCE: grasp.info[PROVENANCE]})


def test_a_planned_grasp_carries_its_provenance_and_its_trial_is_evidence(location, views):
    _, where = location
    with gx.KnowledgeBase.open(where) as kb:
        _taught(kb, views)
        plans = kb.plan("can", "pour", k=2, seed=0, proposals=256)
        top = plans[0]
        prov = top.info[PROVENANCE]
        assert prov["kb"] == kb.id and prov["object"] == "can" and prov["task"] == "pour"
        assert prov["prototype"] == int(plans.prototypes[0]) and len(prov["features"]) == 6
        assert "success" not in plans.info  # no evidence yet: the planner's own ranking
        kb.record_trial(_outcome(top, False))
        kb.record_trial(_outcome(top, False))
        k = prov["prototype"]
        assert kb.prototypes()[k]["success"]["pour"] == {
            "successes": 0,
            "failures": 2,
            "mean": pytest.approx(0.25),
        }
        tried, outcome = kb.grasp_success().tried(kb.object("can").id, "pour")
        assert tried.shape == (2, 6) and not outcome.any()
        again = kb.plan("can", "pour", k=2, seed=0, proposals=256)
        assert len(again.info["success"]) == len(again) and max(again.info["success"]) < 0.5
        assert kb.verify() == []
    with gx.KnowledgeBase.open(where) as reopened:  # the evidence loads from its snapshots
        with reopened._store.read() as conn:
            loaded, reason = loading.load_state(conn, reopened._new_state())
        assert loaded is not None, reason
        assert loaded.success.counts(k, "pour") == (0, 2)
        assert loaded.success.tried(reopened.object("can").id, "pour")[0].shape == (2, 6)
        assert reopened.prototypes()[k]["success"]["pour"]["failures"] == 2
        assert reopened.verify() == []


def test_a_trial_from_elsewhere_is_refused_and_writes_nothing(views) -> None:
    kb = gx.KnowledgeBase.open(":memory:")
    _taught(kb, views)
    top = kb.plan("can", "pour", k=1, seed=0, proposals=256)[0]
    other = gx.KnowledgeBase.open(":memory:")
    _taught(other, views)
    before = len(kb.history())
    with pytest.raises(ValidationError, match="another knowledge base"):
        other.record_trial(_outcome(top, True))
    forged = dict(top.info[PROVENANCE], object_id=99, object="ghost")
    with pytest.raises(UnknownObjectError, match="ghost"):
        kb.record_trial(FakeTrial(True, "pour", "ghost", {PROVENANCE: forged}))
    with pytest.raises(ValidationError, match="planned for 'pour'"):
        kb.record_trial(FakeTrial(True, "shake", "can", {PROVENANCE: top.info[PROVENANCE]}))
    for bad in (
        dict(top.info[PROVENANCE], prototype=10_000),
        dict(top.info[PROVENANCE], prototype=True),
        dict(top.info[PROVENANCE], features=[None] * 6),
        dict(top.info[PROVENANCE], features=["x"] * 6),
    ):
        with pytest.raises(ValidationError, match=r"prototype|pose features"):
            kb.record_trial(FakeTrial(True, "pour", "can", {PROVENANCE: bad}))
    assert len(kb.history()) == before and kb.trials() == []


def test_practice_refuses_bad_arguments_before_writing(views) -> None:
    kb = gx.KnowledgeBase.open(":memory:")
    _taught(kb, views)
    before = len(kb.history())
    with pytest.raises(ValidationError, match="trials as a positive integer"):
        kb.practice("can", "pour", trials=0)
    with pytest.raises(ValidationError, match="workers as a positive integer"):
        kb.practice("can", "pour", trials=2, workers=0)
    with pytest.raises(ValidationError, match="no simulated counterpart"):
        kb.practice("can", "pour", trials=2)
    assert len(kb.history()) == before


def test_export_and_import_carry_the_taught_parts(location, tmp_path, views) -> None:
    from gxprob.knowledge.export import export_pack

    _, where = location
    source = gx.KnowledgeBase.open(":memory:")
    _taught(source, views)
    folder = export_pack(source, tmp_path / "pack")
    assert len(list((folder / "parts").glob("*.npz"))) == 3  # the superseded pose too
    with gx.KnowledgeBase.open(where) as copy:
        copy.load_pack(folder)
        strip = [{k: r[k] for k in ("id", "origin", "count")} for r in source.prototypes()]
        assert [{k: r[k] for k in ("id", "origin", "count")} for r in copy.prototypes()] == strip
        assert [len(r["demonstrations"]) for r in copy.prototypes()] == [
            len(r["demonstrations"]) for r in source.prototypes()
        ]
        mine, theirs = source.prototype_dictionary(), copy.prototype_dictionary()
        for a, b in zip(mine.parts, theirs.parts, strict=True):  # the same parts, to the bit
            np.testing.assert_array_equal(a.locations, b.locations)
            np.testing.assert_array_equal(a.normals, b.normals)
        assert copy.verify() == []


def test_the_planning_usage_weighs_the_shipped_parts_as_a_bounded_prior(views) -> None:
    kb = gx.KnowledgeBase.open(":memory:")
    builtin = PrototypeDictionary.builtin()
    assert np.array_equal(kb.prototype_dictionary().usage, builtin.usage)  # untouched: the same
    kb.observe(views(*CAN), "can")
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=side_grasp(0.06)))
    d = kb.prototype_dictionary()
    (row,) = [r for r in kb.prototypes() if r["demonstrations"]]
    k, K = row["id"], len(builtin)
    taught = np.zeros(len(d))
    taught[k] = 1.0
    trained = builtin.counts.astype(float)
    prior = np.concatenate([K * trained / trained.sum(), np.zeros(len(d) - K)])
    want = (d.alpha0 + prior + taught) / (d.alpha0 + prior + taught).sum()  # by hand
    np.testing.assert_allclose(d.usage, want, rtol=1e-12)
    assert d.usage[k] > 0.04  # a taught part draws its share of proposals (0.5 % if counted raw)
    assert row["usage"] == pytest.approx(float(d.usage[k]))


def test_a_teach_that_fails_while_applied_changes_nothing(views) -> None:
    from gxprob.distributions.surface_density import SurfaceDensity

    kb = gx.KnowledgeBase.open(":memory:")
    _taught(kb, views)
    before = (kb.demonstrations(), kb.prototypes(), kb.stored_snapshots())
    part = extract_part(kb.view("can"), side_grasp(0.05), kb.gripper)
    wide = SurfaceDensity(part.locations, part.normals, 0.006, part.ori_h)  # other bandwidths
    with pytest.raises(ValidationError, match="bandwidths"):
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=side_grasp(0.05), part=wide))
    assert (kb.demonstrations(), kb.prototypes(), kb.stored_snapshots()) == before
    assert kb.verify() == []


def test_a_plan_with_another_dictionary_carries_no_evidence(views) -> None:
    kb = gx.KnowledgeBase.open(":memory:")
    _taught(kb, views)
    plans = kb.plan("can", "pour", k=1, proposals=256, dictionary=PrototypeDictionary.builtin())
    assert PROVENANCE not in plans.info and "success" not in plans.info


def test_thompson_draws_are_common_whatever_the_other_prototypes() -> None:
    from gxprob.models.grasp_success import GraspSuccess

    s = GraspSuccess()
    s.update(5, "pour", 1, [0.0] * 6, False)
    alone = s.thompson([5], "pour", None, [[0.0] * 6], seed=4)
    mixed = s.thompson([0, 5, 9], "pour", None, [[0.0] * 6] * 3, seed=4)
    assert alone[0] == mixed[1]


def test_a_grasp_that_worked_is_planned_again_on_the_next_view(views) -> None:
    from gxprob.geometry import se3
    from gxprob.models.grasp_success import frame_symmetries, local_pose

    def nearest(frame, local, pose) -> float:  # metres, over the frame's symmetries
        got = frame_symmetries(frame) @ se3.matrix_from_pos_quat(local[:3], local[3:])
        return float(np.min(np.linalg.norm(got[:, :3, 3] - local_pose(frame, pose)[0, :3], axis=1)))

    with gx.KnowledgeBase.open(":memory:") as kb:
        _taught(kb, views)
        box = views("box", (0.06, 0.15, 0.2), 25.0)
        kb.observe(box, "carton")
        plans = kb.plan("carton", "pour", k=5, seed=0, proposals=256)
        failed, worked = plans[0], plans[1]  # the planner's first pick fails, its second works
        for g, ok in ((failed, False), (failed, False), (worked, True), (worked, True)):
            kb.record_trial(FakeTrial(ok, "pour", "carton", {PROVENANCE: g.info[PROVENANCE]}))
        _, ids = kb.grasp_success().successes(kb.object("carton").id, "pour")
        assert ids.tolist() == [int(plans.prototypes[1])]  # the pose tried twice: kept once
        # the carton turned by 1.1 rad about the vertical through its middle: a new placement
        about = se3.matrix_from_rotation_translation(
            se3.rotation_about_axis([0.0, 0.0, 1.0], 1.1), np.zeros(3)
        )
        centre = np.eye(4)
        centre[:3, 3] = box.points.mean(axis=0)
        kb.observe(box.transformed(centre @ about @ np.linalg.inv(centre)), "carton")
        again = kb.plan("carton", "pour", k=1, seed=1, proposals=256)
        frame = kb.object("carton").frame
        # the top plan is the grasp that worked, moved with the box (within 1.5 cm), not the
        # one that failed
        assert nearest(frame, np.asarray(worked.info[PROVENANCE]["local"]), again.poses) < 0.015
        assert nearest(frame, np.asarray(failed.info[PROVENANCE]["local"]), again.poses) > 0.02
        assert again.info["success"][0] > 0.6
        assert kb.verify() == []


def test_a_grasp_that_failed_is_not_planned_again_unchanged(views) -> None:
    with gx.KnowledgeBase.open(":memory:") as kb:
        _taught(kb, views)
        kb.observe(views("box", (0.06, 0.15, 0.2), 25.0), "carton")
        first = kb.plan("carton", "pour", k=1, seed=0, proposals=256)[0]
        for _ in range(2):
            kb.record_trial(
                FakeTrial(False, "pour", "carton", {PROVENANCE: first.info[PROVENANCE]})
            )
        again = kb.plan("carton", "pour", k=1, seed=0, proposals=256)
        # the same view and seed: without the evidence the plan would be the same pose; now the
        # top is another grasp, 2 cm or more away, with a better predictive than the failure's
        assert np.linalg.norm(again.poses[0, :3, 3] - first.pose[:3, 3]) > 0.02
        worse = kb.grasp_success().predictive(
            [first.info[PROVENANCE]["prototype"]],
            "pour",
            kb.object("carton").id,
            [first.info[PROVENANCE]["features"]],
        )
        assert again.info["success"][0] > float(worse[0])
