"""Pack format 2 (a cylinder by its radius) and the reading of format 1 (``size: [diameter,
height]``): the same objects, the same knowledge base, the same plans; ambiguous or impossible
cylinders refused before any write.

``fixtures/paper2014_v1/pack.yaml`` is ``kb/paper2014/pack.yaml`` as it was before format 2
(session 9); its views are the shipped pack's, copied beside it at test time.
"""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

import gxprob as gx
from gxprob.errors import PackError
from gxprob.geometry import se3
from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.geometry.raycast import box_mesh, capture, cylinder_mesh, plane_mesh
from gxprob.geometry.synthetic import Primitive, orbit_pose, primitive_view
from gxprob.knowledge import read_pack
from gxprob.knowledge.export import export_pack
from gxprob.knowledge.pack_shapes import FORMAT_1, PACK_FORMAT, read_shape
from gxprob.sim.jobs import ObjectSpec
from tests.conftest import ROOT

FIXTURE = Path(__file__).parent / "fixtures" / "paper2014_v1" / "pack.yaml"
SHIPPED = ROOT / "kb" / "paper2014"


@pytest.fixture
def old_pack(tmp_path) -> Path:
    """A format-1 copy of the paper2014 pack: the fixture's pack.yaml, the shipped views."""
    root = tmp_path / "paper2014_v1"
    root.mkdir()
    shutil.copy(FIXTURE, root / "pack.yaml")
    shutil.copytree(SHIPPED / "views", root / "views")
    return root


def test_the_fixture_is_format_1_and_the_shipped_pack_format_2():
    old = yaml.safe_load(FIXTURE.read_text())
    new = yaml.safe_load((SHIPPED / "pack.yaml").read_text())
    assert old["format"] == FORMAT_1 and new["format"] == PACK_FORMAT
    cylinders = [o["shape"] for o in old["objects"] if o["shape"]["kind"] == "cylinder"]
    assert len(cylinders) == 2 and all(len(s["size"]) == 2 for s in cylinders)
    for o in new["objects"]:
        assert ("size" in o["shape"]) == (o["shape"]["kind"] == "box"), o  # radius, height


def test_an_old_pack_reads_as_the_same_objects(old_pack):
    old, new = read_pack(old_pack), read_pack("paper2014")
    assert (old.version, new.version) == (1, 2)
    raw = {o["name"]: o["shape"] for o in yaml.safe_load(FIXTURE.read_text())["objects"]}
    for a, b in zip(old.objects, new.objects, strict=True):
        assert (a.name, a.shape, a.info, a.simulated) == (b.name, b.shape, b.info, b.simulated)
        assert [p.read_bytes() for p in a.views] == [p.read_bytes() for p in b.views]
        if a.shape["kind"] == "cylinder":  # converted exactly: the radius is half the diameter
            d, h = raw[a.name]["size"]
            assert a.shape == {"kind": "cylinder", "radius": d / 2.0, "height": h}
            assert a.shape["radius"] * 2.0 == d
        # the simulated object is the one earlier releases built from [diameter, height]
        old_spec = (
            ObjectSpec.cylinder(float(raw[a.name]["size"][0]) / 2.0, raw[a.name]["size"][1])
            if a.shape["kind"] == "cylinder"
            else ObjectSpec.box(raw[a.name]["size"])
        )
        assert ObjectSpec.from_shape(a.shape) == ObjectSpec.from_shape(b.shape) == old_spec
    assert (old.scenarios, old.default_scenario) == (new.scenarios, new.default_scenario)


def _state(kb: gx.KnowledgeBase) -> dict:
    """What a knowledge base knows, without ids and times."""
    objects = {}
    for record in kb.objects():
        views = [kb.view(record, i) for i in range(record.n_views)]
        objects[record.name] = (
            record.n_views,
            [v.points.tobytes() for v in views],
            {k: np.asarray(v).tobytes() for k, v in record.attributes.items()},
        )
    demos = [
        {k: d[k] for k in ("task", "object", "afforded", "fraction")}
        for d in kb.demonstrations(current=False)
    ]
    beliefs = {(o, t): kb.affords(o, t).probability for o in objects for t in kb.tasks()}
    return {"objects": objects, "demonstrations": demos, "beliefs": beliefs}


def test_an_old_pack_gives_the_same_knowledge_base_and_plans(old_pack):
    with gx.KnowledgeBase.open() as old, gx.KnowledgeBase.open() as new:
        assert old.load_pack(old_pack, scenario="fig5") == new.load_pack(
            "paper2014", scenario="fig5"
        )
        assert _state(old) == _state(new)
        for obj, task in (("salt cylinder", "shake"), ("cleaning spray cylinder", "pour")):
            a, b = old.plan(obj, task, k=3, seed=0), new.plan(obj, task, k=3, seed=0)
            assert len(a) == len(b) == 3
            assert a.poses.tobytes() == b.poses.tobytes()
            assert a.scores.tobytes() == b.scores.tobytes()


def _old_primitive_view(kind, size, **capture_args):
    """A view as ``primitive_view(Primitive(kind, size))`` gave it before format 2: the body of
    the old ``Primitive.mesh`` (a cylinder's ``size[0] / 2.0`` as its radius), verbatim."""
    pose = se3.matrix_from_rotation_translation(
        se3.rotation_about_axis([0.0, 0.0, 1.0], 0.0), np.zeros(3), check=False
    )
    mesh = (
        box_mesh(size, pose)
        if kind == "box"
        else cylinder_mesh(size[0] / 2.0, size[1], pose, resolution=96)
    )
    d, e, a, noise, seed = (capture_args[k] for k in ("distance", "el", "az", "noise", "seed"))
    camera = orbit_pose((0.0, 0.0, size[-1] / 2.0), d, e, a)
    return capture(
        [mesh, plane_mesh((3.0, 3.0))], Intrinsics.kinect(), camera, noise, seed, target=0
    )


def test_the_pack_objects_clouds_are_those_of_the_old_diameter_call():
    raw = {o["name"]: o for o in yaml.safe_load(FIXTURE.read_text())["objects"]}
    for obj in read_pack("paper2014").objects:
        cap = raw[obj.name]["info"]["capture"]
        noise = DepthNoise(
            grazing_start_deg=cap["grazing_start_deg"], grazing_full_deg=cap["grazing_full_deg"]
        )
        args = {
            "distance": cap["distance"],
            "el": math.radians(cap["elevation_deg"]),
            "az": math.radians(cap["azimuth_deg"]),
            "noise": noise,
            "seed": cap["seed"],
        }
        new = primitive_view(
            Primitive.from_shape(obj.shape),
            distance=args["distance"],
            elevation=args["el"],
            azimuth=args["az"],
            noise=noise,
            seed=args["seed"],
        )
        old = _old_primitive_view(
            raw[obj.name]["shape"]["kind"], raw[obj.name]["shape"]["size"], **args
        )
        assert len(new) > 1000
        assert new.points.tobytes() == old.points.tobytes(), obj.name
        assert np.array_equal(new.viewpoint, old.viewpoint)


def _cylinder(doc: dict, **shape) -> None:
    doc["objects"][1]["shape"] = {"kind": "cylinder", **shape}


@pytest.mark.parametrize(
    "fmt, shape, message",
    [
        (PACK_FORMAT, {"size": [0.07146, 0.19451]}, "write radius: 0.03573, height: 0.19451"),
        (PACK_FORMAT, {"size": [0.07146, 0.19451], "radius": 0.03573}, "both a size and a radius"),
        (FORMAT_1, {"size": [0.07146, 0.19451], "radius": 0.03573}, "both a size and a radius"),
        (PACK_FORMAT, {"size": [0.07, 0.19], "height": 0.19}, "both a size and a radius or height"),
        (PACK_FORMAT, {"radius": 0.0, "height": 0.19}, "radius must be a positive number"),
        (PACK_FORMAT, {"radius": -0.03, "height": 0.19}, "radius must be a positive number"),
        (FORMAT_1, {"radius": -0.03, "height": 0.19}, "radius must be a positive number"),
        (PACK_FORMAT, {"radius": "3 cm", "height": 0.19}, "radius must be a positive number"),
        (PACK_FORMAT, {"radius": 0.03}, "height must be a positive number"),
        (PACK_FORMAT, {"diameter": 0.07, "height": 0.19}, "never by a size or a diameter"),
        (FORMAT_1, {"size": [0.07, 0.0]}, "height must be a positive number"),
        (FORMAT_1, {"size": [0.07, 0.19, 0.1]}, r"size is \[diameter, height\]"),
        (FORMAT_1, {"size": "0.07x0.19"}, r"size is \[diameter, height\]"),
    ],
)
def test_a_cylinder_given_twice_or_impossibly_is_refused_before_any_write(
    old_pack, fmt, shape, message
):
    doc = yaml.safe_load((old_pack / "pack.yaml").read_text())
    doc["format"] = fmt
    _cylinder(doc, **shape)
    (old_pack / "pack.yaml").write_text(yaml.safe_dump(doc))
    with gx.KnowledgeBase.open() as kb:
        with pytest.raises(PackError, match=message) as err:
            kb.load_pack(old_pack)
        assert "cleaning spray cylinder" in str(err.value)
        assert kb.objects() == [] and kb.history() == []


def test_a_format_2_box_and_another_kind():
    assert read_pack(SHIPPED).object("salt cuboid").shape == {
        "kind": "box",
        "size": [0.03357, 0.07343, 0.134],
    }
    doc = {"kind": "box", "size": [0.05, 0.1], "radius": 0.02}
    with pytest.raises(PackError, match="a box has no radius"):
        read_shape(doc, 2, "x")
    # a kind gxprob does not simulate is kept as given, for another simulator
    assert read_shape({"kind": "mesh", "file": "a.obj"}, 2, "x") == {
        "kind": "mesh",
        "file": "a.obj",
    }
    assert read_shape({}, 1, "x") == {}


def test_an_exported_pack_is_format_2_and_reads_back(tmp_path, old_pack):
    with gx.KnowledgeBase.open() as kb:
        kb.load_pack(old_pack, scenario="fig6")
        folder = export_pack(kb, tmp_path / "out", name="again")
    assert yaml.safe_load((folder / "pack.yaml").read_text())["format"] == PACK_FORMAT
    assert read_pack(folder).version == 2


def test_an_unknown_format_names_the_ones_read(old_pack):
    doc = yaml.safe_load((old_pack / "pack.yaml").read_text())
    doc["format"] = "gxprob-pack/3"
    (old_pack / "pack.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(PackError, match=re.escape(f"{PACK_FORMAT} (or the older {FORMAT_1})")):
        read_pack(old_pack)
