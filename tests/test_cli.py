"""The gxprob command, run in-process through main(argv) on a real SQLite file."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from gxprob.cli import main


def _image(path):
    """(H, W, 3) floats in [0, 1] of a PNG."""
    import matplotlib.image

    return matplotlib.image.imread(path)[..., :3]


def test_pack_then_queries(tmp_path, capsys):
    kb = str(tmp_path / "kb.sqlite")
    assert main(["load-pack", "paper2014", "--kb", kb, "--scenario", "fig4"]) == 0
    assert main(["affords", "salt cylinder", "pour", "--kb", kb]) == 0
    out = capsys.readouterr().out
    assert "salt cylinder affords pour" in out and "elongation" in out
    assert main(["affords", "mashed potato cuboid", "pour", "--kb", kb]) == 0
    assert "does not afford" in capsys.readouterr().out
    assert main(["teach", "mashed potato cuboid", "pour", "--kb", kb]) == 0
    assert main(["affords", "mashed potato cuboid", "pour", "--kb", kb]) == 0
    assert "rule: yes" in capsys.readouterr().out
    assert main(["fraction", "salt cylinder", "pour", "--kb", kb]) == 0
    assert "of its main axis" in capsys.readouterr().out
    assert main(["kb", "info", "--kb", kb]) == 0
    assert "salt cuboid" in capsys.readouterr().out


def test_plan_json_gives_poses_as_position_and_xyzw_quaternion(tmp_path, capsys):
    import json

    import gxprob as gx
    from gxprob.geometry import se3

    kb = str(tmp_path / "kb.sqlite")
    assert main(["load-pack", "paper2014", "--kb", kb]) == 0
    capsys.readouterr()
    assert main(["plan", "salt cuboid", "--task", "pour", "-k", "2", "--json", "--kb", kb]) == 0
    doc = json.loads(capsys.readouterr().out)  # JSON alone on stdout
    assert doc["object"] == "salt cuboid" and doc["task"] == "pour" and doc["frame_id"] == "world"
    with gx.KnowledgeBase.open(kb) as base:
        want = base.plan("salt cuboid", "pour", k=2, seed=0)
    assert len(doc["grasps"]) == len(want) == 2
    for got, pose in zip(doc["grasps"], want.poses, strict=True):
        q = np.array(got["quaternion_xyzw"])
        np.testing.assert_allclose(se3.rotation_from_quat(q), pose[:3, :3], atol=1e-9)
        np.testing.assert_allclose(got["position"], pose[:3, 3], atol=1e-12)
        assert abs(np.linalg.norm(q) - 1.0) < 1e-9


def test_a_verdict_the_rule_disagrees_with_is_explained():
    import gxprob as gx
    from gxprob.cli import _disagreement

    with gx.KnowledgeBase.open(":memory:") as kb:
        kb.load_pack("paper2014", scenario="fig4")
        x = {"elongation": [0.637, 0.27], "roundness": [0.041], "size": [0.558]}
        belief = kb.predict_affordance(x, "pour")
    assert belief.rule_decision and not belief.decision  # the rule says yes, the model no
    said = _disagreement(belief)
    kept = [n for n, ev in belief.evidence.items() if not ev.irrelevant_by_rule]
    assert said.startswith("The verdict is the Bayesian model's") and "says yes" in said
    assert all(n in said for n in kept) and said.count(". ") == 0  # one sentence


def test_observe_a_cloud_file(tmp_path, capsys):
    from gxprob.geometry.synthetic import Primitive, primitive_view

    path = primitive_view(Primitive("box", (0.05, 0.08, 0.15))).to_file(tmp_path / "view.ply")
    kb = str(tmp_path / "kb.sqlite")
    assert main(["observe", str(path), "carton", "--kb", kb]) == 0
    assert "carton" in capsys.readouterr().out


def test_observe_a_file_without_normals_needs_a_viewpoint(tmp_path, capsys):
    import gxprob as gx
    from gxprob.geometry.pointcloud import PointCloud
    from gxprob.geometry.synthetic import Primitive, primitive_view

    seen = primitive_view(Primitive.cylinder(0.035, 0.15))
    path = PointCloud(seen.points).to_file(tmp_path / "bare.ply")  # points only
    kb = str(tmp_path / "kb.sqlite")
    assert main(["observe", str(path), "can", "--kb", kb]) == 2
    said = capsys.readouterr().out
    assert "--viewpoint" in said and "viewpoint=" not in said  # phrased for the CLI
    with gx.KnowledgeBase.open(kb) as base:
        assert base.objects() == []
    vp = ",".join(f"{v:.4f}" for v in seen.viewpoint)
    assert main(["observe", str(path), "can", "--viewpoint", vp, "--kb", kb]) == 0
    assert "can" in capsys.readouterr().out
    for bad in ("1,2", "a,b,c", "0,0,inf"):
        assert main(["observe", str(path), "can", "--viewpoint", bad, "--kb", kb]) == 2
        assert "X,Y,Z" in capsys.readouterr().out


def test_observe_warns_when_the_view_holds_its_table(tmp_path, capsys):
    from gxprob.geometry.pointcloud import PointCloud
    from gxprob.geometry.synthetic import Primitive, primitive_view

    box = primitive_view(Primitive("box", (0.06, 0.06, 0.12)))
    g = np.arange(-0.3, 0.3, 0.004)
    X, Y = np.meshgrid(g, g)
    table = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    table = table[(np.abs(table[:, 0]) > 0.04) | (np.abs(table[:, 1]) > 0.04)]  # under the box
    both = PointCloud(np.vstack([table, box.points]), viewpoint=box.viewpoint)
    path = both.to_file(tmp_path / "scene.ply")
    kb = str(tmp_path / "kb.sqlite")
    assert main(["observe", str(path), "scene", "--kb", kb]) == 0
    said = capsys.readouterr().out
    assert "looks like the table" in said and "--segment" in said
    assert main(["observe", str(path), "box", "--segment", "--kb", kb]) == 0
    assert "looks like the table" not in capsys.readouterr().out
    assert main(["observe", str(box.to_file(tmp_path / "box.ply")), "box2", "--kb", kb]) == 0
    assert "warning" not in capsys.readouterr().out


def test_errors_are_reported_with_exit_code_2(tmp_path, capsys):
    kb = str(tmp_path / "kb.sqlite")
    # a query on a path where no knowledge base is creates none (a mistyped --kb)
    for query in (["affords", "ghost", "pour"], ["kb", "info"], ["trials"], ["suggest"]):
        assert main([*query, "--kb", kb]) == 2
        assert "no knowledge base there" in capsys.readouterr().out
    assert not (tmp_path / "kb.sqlite").exists()
    assert main(["load-pack", "paper2014", "--kb", kb]) == 0  # a teaching command creates it
    capsys.readouterr()
    assert main(["affords", "ghost", "pour", "--kb", kb]) == 2
    assert "observe it first" in capsys.readouterr().out
    assert main(["teach", "x", "pour", "--fraction", "2", "--kb", kb]) == 2
    assert main(["no-such-command"]) == 2


def test_version_prints_the_package_version(capsys):
    import gxprob

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"gxprob {gxprob.__version__}"


def test_console_script_is_installed():
    out = subprocess.run(
        [sys.executable, "-m", "gxprob.cli", "--help"], capture_output=True, text=True, check=False
    )
    assert out.returncode == 0 and "affords" in out.stdout


def test_demo_writes_the_report(tmp_path, capsys):
    import json

    from gxprob import __version__ as gxprob_version

    out = tmp_path / "report"
    assert main(["demo", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Fig. 6" in text and "salt cylinder" in text
    report = json.loads((out / "report.json").read_text())
    assert set(report) == {"meta", "fig3", "fig4", "fig5", "fig6", "fig6_observed", "executed"}
    meta = report["meta"]  # how the numbers were made: version, seeds, date and units
    assert meta["gxprob_version"] == gxprob_version and meta["seeds"]["trials"] == 0
    assert meta["date"].endswith("+00:00") and meta["units"]["length, position, width, lift"] == "m"
    assert report["fig4"]["elongation_relevance_after_relabel"] < 0.5
    assert (out / "fig5_task_constraints.png").stat().st_size > 1000
    # Fig. 6 as a matrix (3 objects x 3 tasks: 4 taught cells, 5 inferred) and Fig. 7's pictures
    assert len(report["fig6_observed"]) + len(report["fig6"]) == 9
    planned = [r for r in report["executed"] if r["planned"] is not None]
    for name, min_width in (("fig6_matrix.png", 600), ("fig7_grasps.png", 250 * len(planned))):
        image = _image(out / name)
        assert image.shape[1] >= min_width and image.shape[0] >= 300, (name, image.shape)
        colours = np.unique((image[::4, ::4] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
        assert image.std() > 0.05 and len(colours) > 50, name  # drawn, not a blank canvas
    # the report's Fig. 6 is the knowledge base's own inference (to the bit), not a loose match
    # to the paper's executed fractions (0.4 of [0, 1] could not fail: issue 16; FIG6_NOTES
    # says why the two differ)
    import gxprob as gx

    with gx.KnowledgeBase.open(":memory:") as fresh:
        fresh.load_pack("paper2014", scenario="fig6")
        for r in report["fig6"]:
            assert r["gxprob"] == fresh.infer_fraction(r["object"], r["task"]), r
            assert r["why_different"], r
    # every inferred entry of Fig. 6 was planned and executed in PyBullet; the plans sit where the
    # task constraint wants them (issue 4: within 0.05 of the clipped mode)
    assert len(report["executed"]) == len(report["fig6"])
    for row in report["executed"]:
        assert row["stage"]
        if row["planned"] is not None:
            assert abs(row["planned"] - row["inferred"]) <= 0.05, row


def test_export_then_import_gives_the_same_answers(tmp_path):
    import gxprob as gx

    src, dst = str(tmp_path / "a.sqlite"), str(tmp_path / "b.sqlite")
    assert main(["load-pack", "paper2014", "--kb", src, "--scenario", "fig6"]) == 0
    assert main(["kb", "export", str(tmp_path / "pack"), "--kb", src]) == 0
    assert main(["kb", "import", str(tmp_path / "pack"), "--kb", dst]) == 0
    with gx.KnowledgeBase.open(src) as a, gx.KnowledgeBase.open(dst) as b:
        assert [o.name for o in a.objects()] == [o.name for o in b.objects()]
        for obj in ("salt cylinder", "cleaning spray cylinder"):
            for task in ("store", "shake"):
                # the exported views are voxelised again on import: attributes move by < 1 %
                assert b.infer_fraction(obj, task) == pytest.approx(
                    a.infer_fraction(obj, task), abs=0.01
                )
        pa, pb = (
            a.affords("mashed potato cuboid", "pour"),
            b.affords("mashed potato cuboid", "pour"),
        )
        assert pa.rule_decision == pb.rule_decision
        assert pb.probability == pytest.approx(pa.probability, abs=0.05)
    assert main(["kb", "export", str(tmp_path / "pack"), "--kb", src]) == 2  # not empty: refused


def test_suggest_and_why(tmp_path, capsys):
    import json

    kb = str(tmp_path / "kb.sqlite")
    assert main(["load-pack", "paper2014", "--kb", kb]) == 0
    capsys.readouterr()
    assert main(["suggest", "--kb", kb, "-k", "2"]) == 0
    out = capsys.readouterr().out
    assert "what to teach next" in out and "nats" in out
    assert main(["suggest", "--kb", kb, "--task", "pour", "--json"]) == 0
    found = json.loads(capsys.readouterr().out)
    assert len(found) == 3 and {s["task"] for s in found} == {"pour"}
    assert main(["why", "salt cylinder", "pour", "--kb", kb, "--no-plan"]) == 0
    out = capsys.readouterr().out
    assert "nearest +" in out and "cleaning spray cylinder" in out and "constraint" in out
    assert main(["why", "salt cylinder", "pour", "--kb", kb, "-k", "2"]) == 0
    assert "top grasps and their prototypes" in capsys.readouterr().out
    assert main(["why", "salt cylinder", "pour", "--kb", kb, "--no-plan", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["object"] == "salt cylinder"


def test_suggest_and_why_refuse_bad_input(tmp_path, capsys):
    kb = str(tmp_path / "kb.sqlite")
    assert main(["load-pack", "paper2014", "--kb", kb]) == 0
    capsys.readouterr()
    assert main(["suggest", "--kb", kb, "-k", "0"]) == 2
    assert "positive integer" in capsys.readouterr().out
    assert main(["suggest", "--kb", kb, "--task", "juggle"]) == 2
    assert main(["why", "ghost", "pour", "--kb", kb]) == 2
    assert "observe it first" in capsys.readouterr().out
    assert main(["why", "salt cylinder", "juggle", "--kb", kb]) == 2
    from gxprob.knowledge.base import KnowledgeBase

    with KnowledgeBase.open(kb) as base:  # only the pack's events: suggest and why are reads
        kinds = {e.kind for e in base.history()}
    assert kinds <= {"observe", "teach", "simulated"}


def test_practice_shows_its_curve_and_prototypes_their_record(tmp_path, capsys):
    kb = str(tmp_path / "kb.sqlite")
    assert main(["load-pack", "paper2014", "--kb", kb]) == 0
    assert main(["observe", "bottle", "--sim", "cylinder:r=0.03,h=0.16", "--kb", kb]) == 0
    png = tmp_path / "curve.png"
    capsys.readouterr()
    code = main(["practice", "bottle", "shake", "--kb", kb, "--trials", "2", "--curve", str(png)])
    out = capsys.readouterr().out
    assert code == 0 and "of 2 succeeded" in out and png.read_bytes()[:4] == b"\x89PNG"
    assert main(["prototypes", "--kb", kb]) == 0
    out = capsys.readouterr().out
    assert "builtin" in out and "shake" in out  # the practised prototype's trial record
    assert main(["practice", "bottle", "shake", "--kb", kb, "--trials", "0"]) == 2
    assert "trials as a positive integer" in capsys.readouterr().out
