"""Simulated counterparts (issue 18): every stored spec field is checked, and the mesh or URDF an
imported pack names stays in the pack's folder or a declared asset root."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import pytest
import yaml

import gxprob as gx
from gxprob.errors import PackError, ValidationError
from gxprob.knowledge.assets import ASSET_ROOTS_ENV
from gxprob.sim.jobs import ObjectSpec
from tests.knowledge._support import table_state

ROOT = Path(gx.__file__).resolve().parent.parent
SECRET = "the-secret-token-7f3a"


@pytest.fixture
def pack(tmp_path):
    dest = tmp_path / "pack"
    shutil.copytree(ROOT / "kb" / "paper2014", dest)
    return dest


@pytest.fixture
def outside(tmp_path):
    """A mesh outside the pack whose content is a secret."""
    folder = tmp_path / "elsewhere"
    folder.mkdir()
    mesh = folder / "secret.obj"
    mesh.write_text(f"# {SECRET}\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    return mesh


def _with_simulated(pack: Path, spec: dict) -> str:
    doc = yaml.safe_load((pack / "pack.yaml").read_text())
    doc["objects"][0]["simulated"] = spec
    (pack / "pack.yaml").write_text(yaml.safe_dump(doc))
    return doc["objects"][0]["name"]


def _refused(kb, pack, match, **kw) -> str:
    before = table_state(kb)
    start = time.perf_counter()
    with pytest.raises(PackError, match=match) as caught:
        kb.load_pack(pack, **kw)
    assert time.perf_counter() - start < 1.0
    assert table_state(kb) == before
    said = str(caught.value)
    assert SECRET not in said
    return said


def test_a_foreign_absolute_asset_is_refused_fast_and_imports_nothing(pack, outside):
    _with_simulated(pack, {"kind": "mesh", "path": str(outside)})
    with gx.KnowledgeBase.open() as kb:
        said = _refused(kb, pack, "outside the pack's folder")
        assert str(outside) in said and ASSET_ROOTS_ENV in said


@pytest.mark.parametrize("relative", ["../elsewhere/secret.obj", "assets/link.obj"])
def test_a_relative_asset_may_not_leave_the_pack(pack, outside, relative):
    (pack / "assets").mkdir()
    (pack / "assets" / "link.obj").symlink_to(outside)  # a link out of the pack
    _with_simulated(pack, {"kind": "mesh", "path": relative})
    with gx.KnowledgeBase.open() as kb:
        _refused(kb, pack, "leaves the pack's folder")


def test_an_asset_inside_the_pack_is_stored_resolved(pack, outside):
    (pack / "assets").mkdir()
    shutil.copy(outside, pack / "assets" / "mug.obj")
    name = _with_simulated(pack, {"kind": "mesh", "path": "assets/mug.obj", "scale": 0.5})
    with gx.KnowledgeBase.open() as kb:
        kb.load_pack(pack, scenario="none")
        stored = kb.simulated(name)
    assert stored == {"kind": "mesh", "path": str((pack / "assets" / "mug.obj").resolve()),
                      "scale": 0.5}  # fmt: skip
    assert ObjectSpec.from_dict(stored).path == stored["path"]


def test_a_declared_asset_root_admits_its_files(pack, outside, monkeypatch):
    name = _with_simulated(pack, {"kind": "mesh", "path": str(outside)})
    with gx.KnowledgeBase.open() as kb:
        kb.load_pack(pack, scenario="none", asset_roots=[outside.parent])
        assert kb.simulated(name)["path"] == str(outside.resolve())
    monkeypatch.setenv(ASSET_ROOTS_ENV, f"/nonexistent{':'}{outside.parent}")
    with gx.KnowledgeBase.open() as kb:
        kb.load_pack(pack, scenario="none")
        assert kb.simulated(name)["path"] == str(outside.resolve())


def test_a_missing_asset_is_refused(pack):
    _with_simulated(pack, {"kind": "urdf", "path": "assets/none.urdf"})
    with gx.KnowledgeBase.open() as kb:
        _refused(kb, pack, "is not a file")


BAD_SPECS = [
    ({"kind": "box", "size": "abc"}, "size must be a list of 3 numbers"),
    ({"kind": "box", "size": [0.1, 0.1]}, "size must be a list of 3"),
    ({"kind": "box", "size": [0.1, -0.1, 0.1]}, "size must be a number > 0"),
    ({"kind": "box", "size": [0.1, True, 0.1]}, "size must be a number"),
    ({"kind": "cylinder", "size": [0.1, 0.1, 0.1]}, "size must be a list of 2"),
    ({"kind": "box", "size": [0.1] * 3, "position": "up"}, "position must be a list of 3"),
    ({"kind": "box", "size": [0.1] * 3, "orientation": [0, 0, 0, 0]}, "zero quaternion"),
    ({"kind": "box", "size": [0.1] * 3, "orientation": [0, 0, 1]}, "orientation"),
    ({"kind": "box", "size": [0.1] * 3, "mass": -1}, "mass must be a number > 0"),
    ({"kind": "box", "size": [0.1] * 3, "friction": "x"}, "friction must be a number >= 0"),
    ({"kind": "box", "size": [0.1] * 3, "name": 5}, "name must be text"),
    ({"kind": "box", "size": [0.1] * 3, "path": "a.obj"}, "has no path"),
    ({"kind": "box", "size": [0.1] * 3, "colour": "red"}, "got also \\['colour'\\]"),
    ({"kind": "mesh"}, "needs a path to a .obj or .stl"),
    ({"kind": "mesh", "path": "notes.txt"}, "needs a path"),
    ({"kind": "mesh", "path": "m.obj", "scale": 0}, "scale must be a number > 0"),
    ({"kind": "urdf", "path": "m.urdf", "size": [1, 1, 1]}, "has no size"),
]


@pytest.mark.parametrize(("spec", "match"), BAD_SPECS)
def test_every_spec_field_is_checked_when_stored(can, spec, match):
    with gx.KnowledgeBase.open() as kb:
        kb.observe(can, "can")
        before = table_state(kb)
        with pytest.raises(ValidationError, match=match):
            kb.set_simulated("can", spec)
        with pytest.raises(ValidationError, match=match):
            kb.observe(can, "other", simulated=spec)
        assert table_state(kb) == before


@pytest.mark.parametrize(("spec", "match"), BAD_SPECS[:3])
def test_a_pack_with_a_bad_spec_field_imports_nothing(pack, spec, match):
    _with_simulated(pack, spec)
    with gx.KnowledgeBase.open() as kb:
        _refused(kb, pack, match)


def test_good_specs_and_other_simulators_kinds_are_kept(can):
    with gx.KnowledgeBase.open() as kb:
        kb.observe(can, "can", simulated=ObjectSpec.box((0.06, 0.06, 0.1), position=(0, 0, 1)))
        kb.set_simulated("can", ObjectSpec.cylinder(0.03, 0.1, mass=0.2, friction=0.0))
        kb.set_simulated("can", {"kind": "mujoco-xml", "file": "x.xml", "size": "any"})
        assert kb.simulated("can")["kind"] == "mujoco-xml"
