"""``--json`` on every query command: one JSON document alone on stdout (json.loads reads it),
poses as position + xyzw quaternion with a frame id, the same answers as the Python API."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

import gxprob as gx
from gxprob.cli import main


@pytest.fixture(scope="module")
def base_kb(tmp_path_factory):
    """paper2014 and a simulated bottle with one executed (recorded) grasp."""
    path = str(tmp_path_factory.mktemp("kb") / "kb.sqlite")
    assert main(["load-pack", "paper2014", "--kb", path]) == 0
    for azimuth in ("0", "180"):
        args = ["observe", "carton", "--sim", "box:0.06x0.06x0.12", "--azimuth", azimuth]
        assert main([*args, "--kb", path]) == 0
    args = ["plan", "carton", "--task", "pour", "-k", "1", "--proposals", "64", "--execute"]
    assert main([*args, "--kb", path]) == 0
    return path


@pytest.fixture
def kb(base_kb, tmp_path):
    path = tmp_path / "kb.sqlite"
    shutil.copy(base_kb, path)
    return str(path)


def query(capsys, *args):
    """Run ``gxprob ARGS --json`` and parse its whole stdout."""
    capsys.readouterr()
    code = main([*args, "--json"])
    out = capsys.readouterr().out
    assert code == 0, out
    return json.loads(out)


def assert_pose(pose, T):
    """A JSON pose is the (4, 4) pose ``T`` in the world frame."""
    from gxprob.geometry import se3

    assert pose["frame_id"] == "world"
    q = np.array(pose["quaternion_xyzw"])
    assert abs(np.linalg.norm(q) - 1.0) < 1e-9
    np.testing.assert_allclose(se3.rotation_from_quat(q), np.asarray(T)[:3, :3], atol=1e-9)
    np.testing.assert_allclose(pose["position"], np.asarray(T)[:3, 3], atol=1e-12)


def test_kb_info_json(kb, capsys):
    doc = query(capsys, "kb", "info", "--kb", kb)
    with gx.KnowledgeBase.open(kb) as base:
        names = [o.name for o in base.objects()]
        assert doc["tasks"][0]["task"] in base.tasks()
    assert [o["name"] for o in doc["objects"]] == names and "carton" in names
    carton = next(o for o in doc["objects"] if o["name"] == "carton")
    assert carton["views"] == 2 and set(carton["attributes"]) == set(doc["attribute_names"])


def test_affords_and_fraction_json(kb, capsys):
    doc = query(capsys, "affords", "salt cylinder", "pour", "--kb", kb)
    with gx.KnowledgeBase.open(kb) as base:
        belief = base.affords("salt cylinder", "pour")
        want = float(base.infer_fraction("salt cylinder", "pour"))
    assert doc["object"] == "salt cylinder" and doc["decision"] == belief.decision
    assert doc["probability"] == pytest.approx(belief.probability, abs=1e-12)
    assert set(doc["evidence"]) == set(belief.evidence)
    assert (doc["disagreement"] is None) == (belief.decision == belief.rule_decision)
    doc = query(capsys, "fraction", "salt cylinder", "pour", "--kb", kb)
    assert doc == {"object": "salt cylinder", "task": "pour", "fraction": pytest.approx(want)}


def test_history_json(kb, capsys):
    doc = query(capsys, "history", "--kb", kb)
    with gx.KnowledgeBase.open(kb) as base:
        events = base.history()
    assert [e["id"] for e in doc] == [e.id for e in events]
    assert {e["kind"] for e in doc} >= {"observe", "teach"}
    assert len(query(capsys, "history", "--kb", kb, "--kind", "teach", "--limit", "2")) == 2
    capsys.readouterr()
    assert main(["history", "--kb", kb, "--limit", "3"]) == 0
    assert "3 events, oldest first" in capsys.readouterr().out


def test_trials_json_gives_poses(kb, capsys):
    doc = query(capsys, "trials", "--kb", kb)
    with gx.KnowledgeBase.open(kb) as base:
        rows = base.trials()
    assert len(doc) == len(rows) == 1 and doc[0]["id"] == rows[0]["id"]
    assert doc[0]["success"] == rows[0]["success"] and doc[0]["object_name"] == "carton"
    assert_pose(doc[0]["grasp"], rows[0]["grasp"])
    assert query(capsys, "trials", "--kb", kb, "--task", "shake") == []


def test_prototypes_suggest_why_json(kb, capsys):
    doc = query(capsys, "prototypes", "--kb", kb)
    with gx.KnowledgeBase.open(kb) as base:
        assert [p["id"] for p in doc] == [p["id"] for p in base.prototypes()]
    assert {p["origin"] for p in doc} <= {"builtin", "taught"}
    found = query(capsys, "suggest", "--kb", kb, "-k", "2")
    assert len(found) == 2 and all("gain" in s for s in found)
    why = query(capsys, "why", "salt cylinder", "pour", "--kb", kb, "-k", "1")
    assert why["object"] == "salt cylinder" and len(why["grasps"]) == 1


def test_decompose_json_gives_poses(kb, capsys):
    doc = query(capsys, "decompose", "carton", "--kb", kb)
    with gx.KnowledgeBase.open(kb) as base:
        d = base.decompose("carton")
    assert (
        doc["object"] == "carton" and doc["frame_id"] == "world" and len(doc["regions"]) == len(d)
    )
    assert len(d) >= 1
    for got, region in zip(doc["regions"], d.regions, strict=True):
        assert got["probability"] == pytest.approx(region.probability)
        assert_pose(got["grasp"], region.grasp.pose)


def test_observe_json(kb, capsys):
    doc = query(capsys, "observe", "cup", "--sim", "cylinder:r=0.02,h=0.1", "--kb", kb)
    with gx.KnowledgeBase.open(kb) as base:
        record = base.object("cup")
    assert doc["name"] == "cup" and doc["id"] == record.id and doc["warnings"] == []
    np.testing.assert_allclose(doc["attributes"]["size"], record.attributes["size"])


def test_evaluate_json_is_the_summary(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["evaluate", "decomposition", "--objects", "procedural:0-0", "--pairs", "1"]
    doc = query(capsys, *args, "--backend", "local", "--workers", "1", "--out", str(out))
    saved = json.loads((out / "summary.json").read_text())
    assert doc["rows"] == 1 and doc["overall"]["n"] == 1
    assert doc["overall"] == saved["summary"]["overall"]


def test_tables_print_rounded_figures(kb, capsys):
    """Without --json, the tables' figures have at most 3 decimals (3 significant digits for the
    scores and attributes), never a float's 17 digits."""
    long_number = re.compile(r"\d\.\d{4,}")
    for args in (
        ["kb", "info"], ["affords", "salt cylinder", "pour"], ["fraction", "salt cylinder", "pour"],
        ["plan", "carton", "--task", "pour", "-k", "2", "--proposals", "64"], ["trials"],
        ["history", "--limit", "5"], ["prototypes"], ["why", "salt cylinder", "pour", "--no-plan"],
    ):  # fmt: skip
        capsys.readouterr()
        assert main([*args, "--kb", kb]) == 0
        out = capsys.readouterr().out
        assert out.strip() and not long_number.search(out), (args, long_number.findall(out))
