"""Errors seen through the CLI name its commands and flags (``gxprob observe``, ``--create``,
``--fraction``), not the Python calls the knowledge base advises (``kb.observe(...)``,
``create=True``): the real commands on real SQLite files."""

from __future__ import annotations

import re

import pytest

from gxprob.cli import main
from gxprob.cli_common import for_cli

PYTHON = re.compile(r"kb\.\w+\(|create=True|gxprob\.Demonstration|Demonstration\(|\w+=\s|\w+=$")


@pytest.fixture(scope="module")
def kb(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("kb") / "kb.sqlite")
    assert main(["load-pack", "paper2014", "--kb", path, "--scenario", "fig4"]) == 0
    assert main(["teach", "salt cylinder", "juggle", "--kb", path]) == 0  # no grasp
    return path


def error_of(capsys, *args: str) -> str:
    capsys.readouterr()
    assert main(list(args)) == 2
    out = " ".join(capsys.readouterr().out.split())
    assert "error: " in out, out
    out = "error: " + out.split("error: ", 1)[1]  # after a progress bar's line
    assert not PYTHON.search(out), out
    return out


def test_unknown_object_and_task(kb, capsys):
    out = error_of(capsys, "affords", "ghost", "pour", "--kb", kb)
    assert "unknown object 'ghost'; observe it first with gxprob observe CLOUD NAME" in out
    out = error_of(capsys, "why", "salt cylinder", "dance", "--kb", kb)
    assert "teach it first with gxprob teach OBJECT 'dance'" in out


def test_empty_knowledge_base(tmp_path, capsys):
    empty = str(tmp_path / "empty.sqlite")
    out = error_of(capsys, "plan", "bottle", "--kb", empty)
    assert "pass --create" in out
    assert main(["kb", "info", "--kb", empty, "--create"]) == 0
    out = error_of(capsys, "affords", "bottle", "pour", "--kb", empty)
    assert "holds no object yet: gxprob load-pack paper2014, or gxprob observe" in out


def test_no_demonstrated_grasp(kb, capsys):
    out = error_of(capsys, "plan", "salt cylinder", "--task", "juggle", "--kb", kb)
    assert (
        "no demonstrated grasp yet; teach one with a grasp: gxprob teach OBJECT TASK --fraction"
        in out
    )
    out = error_of(capsys, "fraction", "salt cylinder", "juggle", "--kb", kb)
    assert "--fraction" in out


def test_no_simulated_counterpart_and_bad_flags(kb, capsys):
    out = error_of(capsys, "practice", "salt cylinder", "pour", "--trials", "1", "--kb", kb)
    assert "gxprob observe NAME --sim SHAPE, or --ycb NAME" in out
    out = error_of(capsys, "plan", "salt cylinder", "--proposals", "16", "--kb", kb)
    assert out.startswith("error: --proposals must lie in")


def test_a_cloud_without_normals_names_the_flag():
    said = "the cloud has neither normals nor a viewpoint; pass viewpoint= (the sensor position) so"
    assert "pass --viewpoint X,Y,Z (the sensor position) so" in for_cli(said)
    python = "no knowledge base at x; check the path, or create one (KnowledgeBase.open(path, create=True); in the CLI --create)"
    assert for_cli(python) == "no knowledge base at x; check the path, or create one with --create"


def test_a_cylinder_is_given_by_its_radius_by_name(tmp_path, capsys):
    from gxprob.cli_sim import parse_shape

    spec = parse_shape("cylinder:r=0.033,h=0.12")
    assert spec.kind == "cylinder" and spec.size == (0.033, 0.12)  # ObjectSpec.cylinder(radius, h)
    assert parse_shape("cylinder:radius=0.033,height=0.12") == spec
    kb = str(tmp_path / "kb.sqlite")
    out = error_of(capsys, "observe", "can", "--sim", "cylinder:0.066x0.12", "--kb", kb)
    assert "ambiguous: radius or diameter" in out and "cylinder:r=0.033,h=0.12" in out
    assert main(["observe", "can", "--sim", "cylinder:r=0.033,h=0.12", "--kb", kb]) == 0


def test_a_session_cylinder_takes_its_radius_by_name(tmp_path, capsys):
    from gxprob.knowledge.base import KnowledgeBase
    from gxprob.knowledge.session import Session

    with KnowledgeBase.open(":memory:") as base:
        runner = Session(base, seed=0)
        assert len(list(runner.run(["observe can cylinder r=0.033 h=0.12"]))) == 1
        assert base.object("can").n_views == 1
        with pytest.raises(Exception, match="r=<radius> h=<height>"):
            list(runner.run(["observe can2 cylinder 0.066 0.12"]))
    script = tmp_path / "s.txt"
    script.write_text("observe can cylinder r=0.033 h=0.12\n")
    assert main(["session", "--script", str(script), "--kb", str(tmp_path / "kb.sqlite")]) == 0
    out = capsys.readouterr().out
    assert "observed can" in out and not re.search(r"\d\.\d{4}", out)  # 3 significant digits


def test_teach_takes_object_then_task_like_the_queries(tmp_path, capsys):
    kb = str(tmp_path / "kb.sqlite")
    assert main(["load-pack", "paper2014", "--kb", kb, "--scenario", "fig4"]) == 0
    out = error_of(capsys, "teach", "pour", "salt cuboid", "--kb", kb)  # the old order
    assert "takes OBJECT TASK" in out and "gxprob teach 'salt cuboid' 'pour'" in out
    from gxprob.knowledge.base import KnowledgeBase

    with KnowledgeBase.open(kb) as base:
        before = len(base.history(kind="teach"))
    assert main(["teach", "salt cuboid", "pour", "--fraction", "0.6", "--kb", kb]) == 0
    assert "salt cuboid / pour (positive)" in capsys.readouterr().out
    with KnowledgeBase.open(kb) as base:
        assert len(base.history(kind="teach")) == before + 1  # the refused one wrote nothing
