"""Packs: the shipped pack, safety of pack files, and the pack inside a built wheel."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml

import gxprob as gx
from gxprob.errors import PackError
from gxprob.knowledge import available_packs, read_pack

ROOT = Path(__file__).resolve().parents[2]


def test_the_paper_pack_is_shipped_and_valid():
    assert "paper2014" in available_packs()
    pack = read_pack("paper2014")
    assert len(pack.objects) == 4
    assert set(pack.scenarios) == {"fig4", "fig5", "fig6"}
    assert len(pack.scenarios["fig5"]) == 12  # store, pour, shake for all four objects
    negatives = [d for d in pack.scenarios["fig6"] if d.get("afforded") is False]
    assert negatives == [{"task": "pour", "object": "mashed potato cuboid", "afforded": False}]


@pytest.fixture
def pack_copy(tmp_path):
    dest = tmp_path / "mypack"
    shutil.copytree(ROOT / "kb" / "paper2014", dest)
    return dest


def edit(pack: Path, fn) -> None:
    doc = yaml.safe_load((pack / "pack.yaml").read_text())
    fn(doc)
    (pack / "pack.yaml").write_text(yaml.safe_dump(doc))


def test_a_pack_folder_loads_like_a_shipped_pack(pack_copy):
    with gx.KnowledgeBase.open() as kb:
        counts = kb.load_pack(pack_copy, scenario="fig6")
        assert counts == {"objects": 4, "views": 4, "demonstrations": 4}


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d["objects"][0].update(views=["../../etc/passwd.npz"]), "leaves the pack"),
        (lambda d: d["objects"][0].update(views=["/etc/hosts"]), "leaves the pack|must be an .npz"),
        (lambda d: d["objects"][0].update(views=["views/missing.npz"]), "does not exist"),
        (lambda d: d["objects"][0].update(views=["pack.yaml"]), "npz"),
        (lambda d: d.update(format="gxprob-pack/99"), "format"),
        (
            lambda d: d["scenarios"]["fig6"]["demonstrations"].append(
                {"task": "pour", "object": "ghost"}
            ),
            "unknown object",
        ),
        (
            lambda d: d["scenarios"]["fig6"]["demonstrations"].append(
                {"task": "pour", "object": "salt cuboid", "fraction": 3}
            ),
            r"\[0, 1\]",
        ),
        (
            lambda d: d["scenarios"]["fig6"]["demonstrations"].append(
                {"task": "pour", "object": "salt cuboid", "code": "x"}
            ),
            "unknown fields",
        ),
        (lambda d: d.update(default_scenario="nope"), "default_scenario"),
    ],
)
def test_malformed_or_unsafe_packs_are_refused_before_any_write(pack_copy, mutate, message):
    edit(pack_copy, mutate)
    with gx.KnowledgeBase.open() as kb:
        with pytest.raises(PackError, match=message):
            kb.load_pack(pack_copy)
        assert kb.objects() == [] and kb.history() == []


def test_yaml_that_would_build_python_objects_is_refused(pack_copy):
    (pack_copy / "pack.yaml").write_text("!!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(PackError, match="not valid YAML"):
        read_pack(pack_copy)


def test_a_pickled_view_is_refused(pack_copy):
    import numpy as np

    view = pack_copy / "views" / "salt_cuboid.npz"
    np.savez(view, points=np.array([object()], dtype=object))
    with gx.KnowledgeBase.open() as kb:
        with pytest.raises(PackError):
            kb.load_pack(pack_copy)
        assert kb.objects() == []


def test_unknown_pack_names_say_what_exists():
    with pytest.raises(PackError, match="paper2014"):
        read_pack("no-such-pack")


@pytest.mark.slow
def test_the_pack_ships_inside_the_wheel(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    (wheel,) = tmp_path.glob("gxprob-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "gxprob/_kb/paper2014/pack.yaml" in names
    assert {
        f"gxprob/_kb/paper2014/views/{p.name}" for p in (ROOT / "kb/paper2014/views").iterdir()
    } <= names


def test_an_interrupted_import_resumes_the_missing_views(pack_copy, can):
    # a two-view object whose import stopped after its first view
    import numpy as np

    (pack_copy / "views" / "second.npz").write_bytes(can.to_bytes())
    edit(pack_copy, lambda d: d["objects"][0]["views"].append("views/second.npz"))
    first_view = gx.PointCloud.from_file(pack_copy / "views" / "mashed_potato_cuboid.npz")
    with gx.KnowledgeBase.open() as kb:
        kb.observe(first_view, "mashed potato cuboid")
        counts = kb.load_pack(pack_copy, scenario="none")
        assert counts == {"objects": 3, "views": 4, "demonstrations": 0}
        assert kb.object("mashed potato cuboid").n_views == 2
        assert np.isfinite(kb.object("mashed potato cuboid").attributes["size"]).all()
        assert kb.load_pack(pack_copy, scenario="none") == {
            "objects": 0,
            "views": 0,
            "demonstrations": 0,
        }
