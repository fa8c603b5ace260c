"""Scene: own client per scene, objects resting where asked, meshes through a cached VHACD, bad input."""

from __future__ import annotations

import re

import numpy as np
import pytest

from gxprob.errors import (
    DegenerateGeometryError,
    FileFormatError,
    PoseError,
    SimulationError,
    ValidationError,
)
from gxprob.sim.scene import DEFAULT_DENSITY, DEFAULT_FRICTION, SHELF_HEIGHT, TABLE_HEIGHT, Scene


def _write_obj(path, vertices, faces):
    lines = [f"v {x} {y} {z}" for x, y, z in vertices] + [f"f {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def _box_obj(path, size=(0.05, 0.04, 0.1)):
    sx, sy, sz = (s / 2 for s in size)
    v = [(x, y, z) for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)]
    f = [(1, 2, 4), (1, 4, 3), (5, 7, 8), (5, 8, 6), (1, 5, 6), (1, 6, 2),
         (3, 4, 8), (3, 8, 7), (1, 3, 7), (1, 7, 5), (2, 6, 8), (2, 8, 4)]  # fmt: skip
    return _write_obj(path, v, f)


def test_scenes_have_their_own_clients_and_do_not_interfere():
    with Scene(seed=0) as a, Scene(seed=1) as b:
        assert a.client.id != b.client.id
        box = a.add_box((0.05, 0.05, 0.05), position=(0.0, 0.0, 0.5))
        assert b.objects == {}
        for _ in range(60):
            a.client.call("stepSimulation")
        assert a.pose(box)[2, 3] < 0.45  # falls in a
        assert b.client.call("getNumBodies") == 2  # plane and hand only
    with pytest.raises(SimulationError, match="closed"):
        a.add_box((0.05, 0.05, 0.05))


def test_objects_rest_on_the_plane_or_the_table_with_documented_defaults():
    with Scene(seed=0) as scene:
        body = scene.add_box((0.06, 0.06, 0.12))
        assert scene.pose(body)[2, 3] == pytest.approx(0.06)
        info = scene.client.call("getDynamicsInfo", body, -1)
        assert info[0] == pytest.approx(DEFAULT_DENSITY * 0.06 * 0.06 * 0.12)
        assert info[1] == pytest.approx(DEFAULT_FRICTION)
        cyl = scene.add_cylinder(
            0.03, 0.2, position=(0.3, 0.1), mass=0.25, friction=0.8, name="can"
        )
        np.testing.assert_allclose(scene.pose(cyl)[:3, 3], (0.3, 0.1, 0.1), atol=1e-9)
        assert scene.objects["can"].mass == pytest.approx(0.25)
        assert scene.body("can") == cyl and scene.name_of(cyl) == "can"
    with Scene(seed=0, table=True, shelf=True) as scene:
        body = scene.add_box((0.06, 0.06, 0.12))
        assert scene.pose(body)[2, 3] == pytest.approx(TABLE_HEIGHT + 0.06)
        assert scene.shelf_top == pytest.approx(TABLE_HEIGHT + SHELF_HEIGHT)
        for _ in range(120):  # resting, it does not move
            scene.client.call("stepSimulation")
        assert scene.pose(body)[2, 3] == pytest.approx(TABLE_HEIGHT + 0.06, abs=1e-3)


def test_restore_state_returns_the_world_as_it_was():
    with Scene(seed=0) as scene:
        body = scene.add_box((0.05, 0.05, 0.05))
        before = scene.pose(body)
        scene.base_state()
        scene.client.call("resetBasePositionAndOrientation", body, [0.3, 0.3, 0.5], [0, 0, 0, 1])
        scene.reset()
        np.testing.assert_array_equal(scene.pose(body), before)


def test_mesh_is_decomposed_once_and_cached_by_file_hash(tmp_path):
    mesh = _box_obj(tmp_path / "block.obj")
    cache = tmp_path / "cache"
    with Scene(seed=0, cache=cache) as scene:
        body = scene.add_mesh(mesh)
        hulls = list((cache / "vhacd").glob("*.obj"))
        assert len(hulls) == 1
        stamp = hulls[0].stat().st_mtime_ns
        lo, hi = scene.aabb(body)
        np.testing.assert_allclose(
            hi - lo, (0.05, 0.04, 0.1), atol=0.01
        )  # VHACD hull and AABB margin
        assert lo[2] == pytest.approx(0.0, abs=0.005)
        # the hull volume sets the default mass (density x 0.05 x 0.04 x 0.1 m^3)
        assert scene.objects[scene.name_of(body)].mass == pytest.approx(
            DEFAULT_DENSITY * 2e-4, rel=0.15
        )
    with Scene(seed=0, cache=cache) as scene:
        scene.add_mesh(mesh, scale=2.0)
        assert [h.stat().st_mtime_ns for h in (cache / "vhacd").glob("*.obj")] == [
            stamp
        ]  # cache hit
    _box_obj(mesh, size=(0.05, 0.05, 0.05))  # new content, new key
    with Scene(seed=0, cache=cache) as scene:
        scene.add_mesh(mesh)
        assert len(list((cache / "vhacd").glob("*.obj"))) == 2


def test_stl_meshes_load_too(tmp_path):
    o3d = pytest.importorskip("open3d")
    box = o3d.geometry.TriangleMesh.create_box(0.04, 0.04, 0.08)
    box.compute_triangle_normals()
    path = tmp_path / "box.stl"
    o3d.io.write_triangle_mesh(str(path), box)
    with Scene(seed=0, cache=tmp_path / "cache") as scene:
        body = scene.add_mesh(path)
        lo, hi = scene.aabb(body)
        assert hi[2] - lo[2] == pytest.approx(0.08, abs=0.01)


def test_bad_meshes_and_urdfs_raise_typed_errors(tmp_path):
    flat = _write_obj(
        tmp_path / "flat.obj",
        [(0, 0, 0), (0.1, 0, 0), (0.1, 0.1, 0), (0, 0.1, 0)],
        [(1, 2, 3), (1, 3, 4)],
    )
    (tmp_path / "notes.txt").write_text("not a mesh")
    (tmp_path / "broken.urdf").write_text("<robot><link")
    with Scene(seed=0, cache=tmp_path / "cache") as scene:
        with pytest.raises(FileFormatError, match="does not exist"):
            scene.add_mesh(tmp_path / "missing.obj")
        with pytest.raises(FileFormatError, match="extension"):
            scene.add_mesh(tmp_path / "notes.txt")
        with pytest.raises(DegenerateGeometryError, match="no volume"):
            scene.add_mesh(flat)
        with pytest.raises(ValidationError):  # DegenerateGeometryError is a ValidationError
            scene.add_mesh(flat)
        with pytest.raises(FileFormatError, match="does not exist"):
            scene.add_urdf(tmp_path / "missing.urdf")
        with pytest.raises(FileFormatError, match="could not load"):
            scene.add_urdf(tmp_path / "broken.urdf")
        assert scene.objects == {}


@pytest.mark.parametrize(
    "call",
    [
        lambda s: s.add_box((0.1, 0.1)),
        lambda s: s.add_box((0.1, -0.1, 0.1)),
        lambda s: s.add_box((0.1, 0.1, 0.1), mass=0.0),
        lambda s: s.add_box((0.1, 0.1, 0.1), friction=float("nan")),
        lambda s: s.add_cylinder(0.0, 0.1),
        lambda s: s.add_mesh("x.obj", scale=-1.0),
    ],
)
def test_bad_object_arguments_raise_validation_errors(call):
    with Scene(seed=0) as scene, pytest.raises(ValidationError):
        call(scene)


def test_bad_positions_orientations_and_names():
    with Scene(seed=0) as scene:
        with pytest.raises(PoseError):
            scene.add_box((0.1, 0.1, 0.1), position=(0.0, float("nan"), 0.0))
        with pytest.raises(PoseError):
            scene.add_box((0.1, 0.1, 0.1), orientation=np.ones((3, 3)))
        scene.add_box((0.1, 0.1, 0.1), name="a")
        with pytest.raises(ValidationError, match="already"):
            scene.add_box((0.1, 0.1, 0.1), name="a")
        with pytest.raises(ValidationError, match="no object"):
            scene.body("b")
    with pytest.raises(ValidationError):
        Scene(seed=1.5)


@pytest.mark.shared
def test_urdf_mass_and_friction_come_from_the_file_unless_given(ycb_dir):
    urdf = ycb_dir / "YcbTomatoSoupCan" / "model.urdf"
    with Scene(seed=0) as scene:
        a = scene.add_urdf(urdf)
        b = scene.add_urdf(urdf, position=(0.3, 0.0), mass=1.2, friction=0.3)
        info_a = scene.client.call("getDynamicsInfo", a, -1)
        info_b = scene.client.call("getDynamicsInfo", b, -1)
        assert (info_a[0], info_a[1]) == pytest.approx(
            (0.349, 0.8)
        )  # the URDF's <mass>, <lateral_friction>
        assert (info_b[0], info_b[1]) == pytest.approx((1.2, 0.3))
        assert sorted(scene.objects) == ["YcbTomatoSoupCan", "YcbTomatoSoupCan1"]


def test_object_spec_from_a_pack_shape():
    from gxprob.errors import ValidationError
    from gxprob.sim.jobs import ObjectSpec

    cylinder = {"kind": "cylinder", "radius": 0.035, "height": 0.19}
    assert ObjectSpec.from_shape(cylinder).size == (0.035, 0.19)  # (radius, height)
    assert ObjectSpec.from_shape({"kind": "box", "size": [0.05, 0.1, 0.2]}).size == (0.05, 0.1, 0.2)
    with pytest.raises(ValidationError, match="'radius': R, 'height': H"):
        ObjectSpec.from_shape({"kind": "cone", "size": [0.1]})
    # a pack format 1 cylinder's [diameter, height] is refused here, with the radius to write
    # (read_pack converts such a pack), never read either way
    with pytest.raises(ValidationError, match=re.escape("write 'radius': 0.035, 'height': 0.19")):
        ObjectSpec.from_shape({"kind": "cylinder", "size": [0.07, 0.19]})
    for bad in (0.0, -0.03, float("nan"), "0.03", True, None):
        with pytest.raises(ValidationError, match="radius must be a positive number"):
            ObjectSpec.from_shape({**cylinder, "radius": bad})
