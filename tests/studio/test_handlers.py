"""The studio's actions without a browser (gxprob.studio.handlers and .trial), on real SQLite
knowledge bases: what each shows, what each teaches, and that a bad file, an empty cloud or a pose
off the object gets a message and writes nothing."""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import numpy as np
import pytest

import gxprob as gx
from gxprob.geometry import se3
from gxprob.geometry.synthetic import Primitive, primitive_view
from gxprob.sim.result import STAGES
from gxprob.studio import handlers as h
from gxprob.studio.trial import IMAGE_SIZE, run_trial

SPRAY = "cleaning spray cylinder"


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A knowledge base with the paper2014 pack and one observed object ("test mug")."""
    path = tmp_path_factory.mktemp("studio") / "template.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        kb.load_pack("paper2014")
        kb.observe(primitive_view(Primitive.cylinder(0.035, 0.12), seed=0), "test mug")
    return path


@pytest.fixture
def kb(template: Path, tmp_path: Path):
    path = tmp_path / "kb.sqlite"
    shutil.copy(template, path)
    with gx.KnowledgeBase.open(path) as base:
        yield base


def _state(kb) -> tuple[int, int, int]:
    return len(kb.history()), len(kb.demonstrations(current=False)), len(kb.objects())


def _npz(points: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, points=points.astype(np.float32))
    return buffer.getvalue()


def test_show_object_gives_view_axis_and_attributes(kb) -> None:
    reply = h.show_object(kb, SPRAY)
    assert reply.ok, reply.message
    points, colors = reply.data["points"], reply.data["colors"]
    assert points.shape == (len(kb.view(SPRAY)), 3) and colors.shape == points.shape
    assert colors.dtype == np.uint8 and len(np.unique(colors, axis=0)) > 10  # a gradient
    bottom, top = reply.data["axis"]
    assert np.linalg.norm(top - bottom) == pytest.approx(reply.data["length"], rel=1e-6)
    assert any(line.startswith("roundness") for line in reply.data["attributes"])
    assert h.object_names(kb)[-1] == "test mug"


def test_beliefs_per_task_and_explanation(kb) -> None:
    reply = h.beliefs(kb, "test mug", "pour")
    assert reply.ok
    tasks = [row[0] for row in reply.data["rows"]]
    assert tasks == kb.tasks() == ["pour", "shake", "store"]
    p = dict((t, prob) for t, prob, _, _ in reply.data["rows"])
    assert p["pour"] == pytest.approx(kb.affords("test mug", "pour").probability)
    assert reply.data["explanation"][0].startswith("test mug ")


def test_teach_grasp_at_a_planned_pose_and_label_update_at_once(kb) -> None:
    plans = h.plan(kb, SPRAY, "pour", k=3, seed=0)
    assert plans.ok and plans.data["poses"].shape == (3, 4, 4)
    assert plans.data["boxes"].shape == (3, 2, 3)
    before = kb.affords("test mug", "store").probability
    taught = h.teach_grasp(kb, SPRAY, "pour", plans.data["poses"][0])
    assert taught.ok, taught.message
    demo = next(d for d in kb.demonstrations("pour") if d["id"] == taught.data["demo_id"])
    assert demo["fraction"] == pytest.approx(plans.data["fractions"][0], abs=0.02)
    labelled = h.label(kb, "test mug", "store", True)
    assert labelled.ok and "affords store" in labelled.message
    assert kb.affords("test mug", "store").probability > before
    lines = h.history(kb)
    assert lines[0].endswith("taught test mug: store afforded")
    assert "grasped" not in lines[0] and "pour afforded at" in lines[1]
    assert kb.verify() == []


def test_suggestions_read_the_kb(kb) -> None:
    lines = h.suggestions(kb, k=2)
    assert len(lines) == 2 and all("nats" in line for line in lines)


def _scene_ply(tmp_path: Path) -> bytes:
    obj = primitive_view(Primitive("box", (0.06, 0.06, 0.12)), seed=1)
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.3, 0.3, (6000, 2)), np.zeros(6000)]
    cloud = gx.PointCloud(np.r_[obj.points, table], viewpoint=obj.viewpoint)
    return cloud.to_file(tmp_path / "scene.ply").read_bytes()


def test_load_cloud_file_segments_and_observes(kb, tmp_path: Path) -> None:
    n_events = len(kb.history())
    reply = h.load_cloud(kb, "scene.ply", _scene_ply(tmp_path), "juice box", segment=True)
    assert reply.ok, reply.message
    assert "juice box" in h.object_names(kb) and len(kb.history()) == n_events + 1
    assert kb.object("juice box").frame.length == pytest.approx(0.12, abs=0.02)  # no table


@pytest.mark.parametrize(
    "filename, content, expected",
    [
        ("broken.ply", b"this is not a cloud", "broken.ply"),
        ("notes.txt", b"1 2 3", "not a cloud file"),
        ("empty.npz", _npz(np.zeros((0, 3))), "empty"),
        ("garbage.npz", b"PK\x03\x04 not a zip", "garbage.npz"),
    ],
)
def test_bad_file_or_empty_cloud_gets_a_message_and_writes_nothing(
    kb, filename: str, content: bytes, expected: str
) -> None:
    before = _state(kb)
    reply = h.load_cloud(kb, filename, content, "bad object")
    assert not reply.ok and reply.message.startswith("error: ")
    assert expected in reply.message and "Traceback" not in reply.message
    assert "gxprob-studio-" not in reply.message  # the person's file, not the temporary copy
    assert _state(kb) == before


def test_pose_off_the_object_gets_a_message_and_writes_nothing(kb) -> None:
    before = _state(kb)
    pose = np.eye(4)
    pose[:3, 3] = (1.0, 1.0, 1.0)  # a metre away from every view
    reply = h.teach_grasp(kb, "test mug", "pour", pose)
    assert not reply.ok and "no object surface under the hand" in reply.message
    for bad in (
        h.teach_grasp(kb, "test mug", "", np.eye(4)),  # no task chosen
        h.label(kb, "no such object", "pour", True),
        h.teach_grasp(kb, "test mug", "pour", np.full((4, 4), np.nan)),
    ):
        assert not bad.ok and bad.message.startswith("error: "), bad
    assert _state(kb) == before and kb.verify() == []


def test_gizmo_pose_round_trip() -> None:
    pose = se3.look_at((0.3, -0.2, 0.4), (0.0, 0.0, 0.1))
    wxyz, position = h.gizmo_from_pose(pose)
    assert np.allclose(h.pose_from_gizmo(wxyz, position), pose, atol=1e-9)


def test_trial_of_a_planned_grasp_renders_and_records(kb) -> None:
    plans = h.plan(kb, SPRAY, "pour", k=2, seed=0)
    n_trials = len(kb.history(kind="trial"))
    reply = run_trial(kb, SPRAY, "pour", plans.data["grasps"], 0, seed=0)
    assert reply.ok, reply.message
    image = reply.data["image"]
    assert image.shape == (IMAGE_SIZE[1], IMAGE_SIZE[0], 3) and image.std() > 5.0
    assert reply.data["stage"] in STAGES
    assert len(kb.history(kind="trial")) == n_trials + 1
    assert h.history(kb)[0].split(" ", 2)[2].startswith(f"trial on {SPRAY}: pour")


def test_trial_without_a_counterpart_or_plan_is_refused(kb) -> None:
    before = _state(kb)
    plans = h.plan(kb, "test mug", "pour", k=1, seed=0)
    refused = run_trial(kb, "test mug", "pour", plans.data["grasps"], 0)
    assert not refused.ok and "no simulated counterpart" in refused.message
    assert not run_trial(kb, SPRAY, "pour", None).ok  # nothing planned
    assert not run_trial(kb, SPRAY, "pour", plans.data["grasps"], 0).ok  # another object's plan
    assert _state(kb) == before


def test_another_writer_is_seen_on_the_next_read(kb) -> None:
    # two tabs (or a tab and a `gxprob teach` in a shell) on one SQLite file
    with gx.KnowledgeBase.open(kb.url.removeprefix("sqlite:///")) as other:
        assert h.label(other, "test mug", "shake", False).ok
    rows = dict((t, d) for t, _, d, _ in h.beliefs(kb, "test mug", "shake").data["rows"])
    assert rows["shake"] is False
    assert h.history(kb)[0].endswith("taught test mug: shake not afforded")


def test_a_plan_costs_the_planner_and_little_more(kb) -> None:
    # the handler's own share of a plan request (the benchmark times the drawing too)
    reply = h.plan(kb, SPRAY, "pour", k=5, seed=1)
    assert reply.ok
    overhead = reply.data["handler_ms"] - reply.data["planner_ms"]
    assert 0.0 <= overhead < 200.0, reply.data


def test_an_unexpected_failure_is_one_line_not_a_traceback(caplog) -> None:
    # not a knowledge base: a bug of the caller, logged with its traceback, one line on the page
    with caplog.at_level("ERROR", logger="gxprob.studio.handlers"):
        reply = h.show_object(object(), "anything")  # type: ignore[arg-type]
    assert not reply.ok and reply.message.startswith("internal error in show_object")
    assert "\n" not in reply.message and "Traceback" not in reply.message
    assert caplog.records and caplog.records[0].exc_info is not None
