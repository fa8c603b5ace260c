"""KnowledgeBase: observe, teach, query, supersede, persist, rebuild, and leave no trace on failure."""

from __future__ import annotations

import numpy as np
import pytest
import sqlalchemy as sa

import gxprob as gx
from gxprob.errors import (
    CloudError,
    DegenerateGeometryError,
    GxprobError,
    ShapeError,
    UnknownObjectError,
    UnknownTaskError,
    ValidationError,
)
from gxprob.geometry import se3
from gxprob.knowledge import schema


def table_counts(kb: gx.KnowledgeBase) -> dict[str, object]:
    """Everything a failed call must leave unchanged: row counts, the log head, the snapshots."""
    with kb._store.read() as conn:
        counts = {
            t.name: conn.execute(sa.select(sa.func.count()).select_from(t)).scalar()
            for t in schema.metadata.sorted_tables
        }
        counts["head"] = kb._store.head(conn)
    counts["snapshots"] = kb.stored_snapshots()
    return counts


@pytest.fixture
def kb(can, carton):
    with gx.KnowledgeBase.open(":memory:") as kb:
        kb.observe(can, "can")
        kb.observe(carton, "carton")
        yield kb


def test_observe_measures_the_view_and_a_second_view_sharpens_the_belief(views):
    with gx.KnowledgeBase.open() as kb:
        first = kb.observe(views("cylinder", (0.033, 0.12), 10.0, seed=1), "can")
        assert first.n_views == 1 and first.name == "can"
        assert set(first.attributes) == set(kb.attribute_names)
        a = first.frame.extents[0]
        assert a == pytest.approx(0.12, abs=0.006)  # the height, within a few voxels
        second = kb.observe(views("cylinder", (0.033, 0.12), 10.0, seed=2), "can")
        assert second.id == first.id and second.n_views == 2
        for name in first.attributes:  # conjugate update: the posterior std shrinks with each view
            assert np.all(second.attribute_std[name] < first.attribute_std[name])
        assert len(kb.objects()) == 1
        assert len(kb.view("can", 0)) > 100 and kb.view("can").has_normals


def test_teach_a_fraction_builds_the_task_constraint(kb):
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
    tc = kb.task_constraint("pour")
    assert len(tc.components) == 1
    weight, mean, sigma = tc.components[0]
    assert (weight, mean) == pytest.approx((1.0, 0.8))
    assert sigma == pytest.approx(0.10 / 1.96)
    assert tc.mode() == pytest.approx(0.8, abs=1e-4)


def test_a_grasp_pose_is_turned_into_its_main_axis_fraction(kb):
    frame = kb.object("carton").frame
    point = frame.position_at(0.75)
    pose = se3.matrix_from_rotation_translation(np.eye(3), np.asarray(point).reshape(3))
    kb.teach(gx.Demonstration(task="shake", object="carton", grasp=pose))
    (demo,) = kb.demonstrations("shake")
    assert demo["fraction"] == pytest.approx(0.75, abs=1e-9)
    assert demo["length_ratio"] == pytest.approx(frame.extents[0] / kb.gripper.palm_height)


def test_a_later_label_supersedes_and_the_history_keeps_both(kb):
    first = kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
    second = kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.6))
    assert [c[1] for c in kb.task_constraint("pour").components] == pytest.approx([0.6])
    every = kb.demonstrations("pour", current=False)
    assert [d["id"] for d in every] == [first, second]
    assert every[0]["superseded_by"] == second and every[1]["superseded_by"] is None
    teach_events = kb.history(kind="teach")
    assert [e.payload["supersedes"] for e in teach_events] == [None, first]
    assert kb.verify() == []


def test_a_source_key_makes_teaching_idempotent(kb):
    demo = gx.Demonstration(task="pour", object="can", grasp=0.8, source="import:1")
    first, again = kb.teach(demo), kb.teach(demo)
    assert first == again
    assert len(kb.demonstrations(current=False)) == 1


def test_reopening_a_file_gives_the_same_answers(tmp_path, can, carton):
    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        kb.observe(can, "can")
        kb.observe(carton, "carton")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
        kb.teach(gx.Demonstration(task="pour", object="carton", afforded=False))
        before = (
            kb.affords("can", "pour"),
            kb.task_constraint("pour").components,
            kb.object("can"),
        )
    with gx.KnowledgeBase.open(path) as kb:
        after = (kb.affords("can", "pour"), kb.task_constraint("pour").components, kb.object("can"))
        assert after[0] == before[0]
        assert after[1] == before[1]
        assert after[2].frame == before[2].frame
        assert kb.verify() == []


def test_two_handles_on_one_file_see_each_others_writes(tmp_path, can, carton):
    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as a, gx.KnowledgeBase.open(path) as b:
        a.observe(can, "can")
        assert [o.name for o in b.objects()] == ["can"]
        b.observe(carton, "carton")
        b.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
        assert a.task_constraint("pour").components == b.task_constraint("pour").components
        assert a.verify() == [] and b.verify() == []


def test_teaching_order_does_not_change_the_posteriors(can, carton, views):
    demos = [
        gx.Demonstration(task="pour", object="can", grasp=0.8),
        gx.Demonstration(task="pour", object="carton", afforded=False),
        gx.Demonstration(task="pour", object="tin", grasp=0.7),
        gx.Demonstration(task="shake", object="can", grasp=0.5),
        gx.Demonstration(task="pour", object="can", grasp=0.75),
    ]
    tin = views("cylinder", (0.04, 0.1), 15.0)

    def build(order):
        kb = gx.KnowledgeBase.open()
        for cloud, name in ((can, "can"), (carton, "carton"), (tin, "tin")):
            kb.observe(cloud, name)
        for i in order:
            kb.teach(demos[i])
        return kb

    a, b = (
        build([0, 1, 2, 3, 4]),
        build([3, 2, 1, 0, 4]),
    )  # the supersession (4 after 0) keeps its order
    sa_, sb = a.rebuild(), b.rebuild()
    assert sa_.keys() == sb.keys()
    from gxprob.knowledge.state import snapshot_close

    assert all(snapshot_close(sa_[k], sb[k], rtol=1e-6, atol=1e-6) for k in sa_)
    assert a.affords("tin", "pour").probability == pytest.approx(
        b.affords("tin", "pour").probability, abs=1e-6
    )


def _bad_calls(can):
    pts = can.points
    line = np.c_[np.linspace(0, 0.2, 200), np.zeros(200), np.zeros(200)]
    plane = np.c_[np.random.default_rng(0).uniform(0, 0.2, (400, 2)), np.zeros(400)]
    return {
        "empty cloud": lambda kb: kb.observe(gx.PointCloud(np.zeros((0, 3))), "x"),
        "too few points": lambda kb: kb.observe(
            gx.PointCloud(pts[:5], viewpoint=can.viewpoint), "x"
        ),
        "collinear cloud": lambda kb: kb.observe(gx.PointCloud(line, viewpoint=(1, 0, 0)), "x"),
        "planar cloud": lambda kb: kb.observe(gx.PointCloud(plane, viewpoint=(0, 0, 1)), "x"),
        "no normals, no viewpoint": lambda kb: kb.observe(gx.PointCloud(pts), "x"),
        "not a cloud": lambda kb: kb.observe(pts, "x"),
        "blank name": lambda kb: kb.observe(can, "   "),
        "unknown task": lambda kb: kb.affords("can", "juggle"),
        "unknown task constraint": lambda kb: kb.task_constraint("juggle"),
        "unknown object": lambda kb: kb.teach(
            gx.Demonstration(task="pour", object="ghost", grasp=0.5)
        ),
        "unknown object id": lambda kb: kb.affords(999, "pour"),
        "fraction above 1": lambda kb: kb.teach(
            gx.Demonstration(task="pour", object="can", grasp=1.5)
        ),
        "fraction NaN": lambda kb: kb.teach(
            gx.Demonstration(task="pour", object="can", grasp=float("nan"))
        ),
        "pose not a rotation": lambda kb: kb.teach(
            gx.Demonstration(task="pour", object="can", grasp=np.ones((4, 4)))
        ),
        "negative with a grasp": lambda kb: kb.teach(
            gx.Demonstration(task="pour", object="can", grasp=0.5, afforded=False)
        ),
        "not a demonstration": lambda kb: kb.teach({"task": "pour"}),
        "trial without to_dict": lambda kb: kb.record_trial(object()),
    }


@pytest.mark.parametrize(
    "case",
    [
        "empty cloud",
        "too few points",
        "collinear cloud",
        "planar cloud",
        "no normals, no viewpoint",
        "not a cloud",
        "blank name",
        "unknown task",
        "unknown task constraint",
        "unknown object",
        "unknown object id",
        "fraction above 1",
        "fraction NaN",
        "pose not a rotation",
        "negative with a grasp",
        "not a demonstration",
        "trial without to_dict",
    ],
)
def test_bad_input_raises_a_typed_error_and_changes_nothing(kb, can, case):
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
    before = table_counts(kb)
    with pytest.raises(GxprobError) as info:
        _bad_calls(can)[case](kb)
    assert len(str(info.value)) > 20  # a message that says what to do, not a bare code
    assert table_counts(kb) == before
    assert kb.verify() == []


def test_typed_errors_are_the_specific_ones(kb, can):
    calls = _bad_calls(can)
    expected = {
        "empty cloud": CloudError,
        "collinear cloud": DegenerateGeometryError,
        "planar cloud": DegenerateGeometryError,
        "unknown task": UnknownTaskError,
        "unknown object": UnknownObjectError,
        "fraction above 1": ValidationError,
    }
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
    for case, error in expected.items():
        with pytest.raises(error):
            calls[case](kb)


def test_normals_of_the_wrong_shape_are_refused_before_the_knowledge_base(can):
    with pytest.raises(ShapeError, match=r"\(N, 3\)"):
        gx.PointCloud(can.points, normals=np.zeros((len(can), 2)))


def test_a_failure_inside_the_transaction_rolls_everything_back(kb, monkeypatch):
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
    before = table_counts(kb)
    belief_before = kb.affords("carton", "pour")

    def broken(conn, event_id, states):
        raise RuntimeError("disk full (injected)")

    monkeypatch.setattr(kb._store, "put_snapshots", broken)
    with pytest.raises(RuntimeError, match="injected"):
        kb.teach(gx.Demonstration(task="pour", object="carton", afforded=False))
    monkeypatch.undo()
    assert table_counts(kb) == before
    assert kb.affords("carton", "pour") == belief_before  # the in-memory models were rebuilt
    assert kb.verify() == []


def test_predict_affordance_on_hypothetical_attributes_matches_affords(kb):
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
    kb.teach(gx.Demonstration(task="pour", object="carton", afforded=False))
    can = kb.object("can")
    assert kb.predict_affordance(can.attributes, "pour") == kb.affords("can", "pour")
    with pytest.raises(ValidationError, match="missing"):
        kb.predict_affordance({"elongation": [0.5, 0.2]}, "pour")


def test_a_record_from_another_knowledge_base_does_not_alias_an_object(kb, can):
    with gx.KnowledgeBase.open() as other:
        foreign = other.observe(can, "someone else's can")
        assert foreign.id == kb.object("can").id  # same id, different object
        with pytest.raises(UnknownObjectError):
            kb.affords(foreign, "pour")


def test_views_are_indexed_in_observation_order(views):
    with gx.KnowledgeBase.open() as kb:
        first = views("cylinder", (0.033, 0.12), 10.0, seed=1)
        second = views("box", (0.06, 0.15, 0.2), 25.0)
        kb.observe(first, "thing")
        kb.observe(second, "thing")
        assert len(kb.view("thing", 0)) != len(kb.view("thing", 1))
        assert np.array_equal(kb.view("thing", -1).points, kb.view("thing", 1).points)
        assert np.array_equal(kb.view("thing", -2).points, kb.view("thing", 0).points)
        for bad in (2, -3):
            with pytest.raises(ValidationError, match="2 views"):
                kb.view("thing", bad)
        with pytest.raises(ValidationError, match="integer"):
            kb.view("thing", 0.5)
