"""Reading OBJ meshes: polygons, CRLF and the face syntaxes open3d's reader drops."""

from __future__ import annotations

import numpy as np
import pytest

from gxprob.errors import FileFormatError
from gxprob.sim.mesh import hull_volume, read_mesh

# a 2 x 3 x 4 cm box as six quads, CINEMA 4D style: "v//vn" faces, CRLF line ends
_CORNERS = [(x, y, z) for x in (0.0, 0.02) for y in (0.0, 0.03) for z in (0.0, 0.04)]
_QUADS = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]


def _write(path, lines):
    path.write_bytes(("\r\n".join(lines) + "\r\n").encode())
    return path


def test_quads_with_normals_and_crlf_are_fan_triangulated(tmp_path):
    lines = ["# WaveFront *.obj file", "mtllib ./missing.mtl", "o box"]
    lines += [f"v {x} {y} {z}" for x, y, z in _CORNERS] + ["vn 0 0 1"]
    lines += ["f " + " ".join(f"{i}//1" for i in q) for q in _QUADS]
    vertices, triangles = read_mesh(_write(tmp_path / "quads.obj", lines))
    assert vertices.shape == (8, 3) and triangles.shape == (12, 3)  # 6 quads -> 2 triangles each
    assert hull_volume(vertices) == pytest.approx(0.02 * 0.03 * 0.04)
    # every triangle of quad (a, b, c, d) is (a, b, c) or (a, c, d): the quad's own corners
    first = {tuple(t) for t in triangles[:2]}
    assert first == {(0, 1, 3), (0, 3, 2)}
    # the triangles cover the whole surface: each of the 18 edges is shared by two triangles
    edges = np.sort(
        np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), 1
    )
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert set(counts) == {2} and len(counts) == 18


def test_mixed_polygons_texture_indices_and_negative_indices(tmp_path):
    lines = [f"v {x} {y} {z} 0.5 0.5 0.5" for x, y, z in _CORNERS]  # vertex colours
    lines += [
        "vt 0 0",
        "f 1/1 2/1 4/1",
        "f -8/1/1 -5/1/1 -6/1/1",
        "f 5 7 8 6 5",
    ]  # tri, tri, pentagon
    vertices, triangles = read_mesh(_write(tmp_path / "mixed.obj", lines))
    assert vertices.shape == (8, 3)
    np.testing.assert_array_equal(triangles[:2], [[0, 1, 3], [0, 3, 2]])  # negative = from the end
    assert len(triangles) == 2 + 3  # a pentagon gives three triangles


def test_bad_obj_files_raise_typed_errors(tmp_path):
    with pytest.raises(FileFormatError, match="missing vertices"):
        read_mesh(_write(tmp_path / "a.obj", ["v 0 0 0", "v 1 0 0", "v 0 1 0", "f 1 2 9"]))
    with pytest.raises(FileFormatError, match="no triangles"):
        read_mesh(_write(tmp_path / "b.obj", ["v 0 0 0", "v 1 0 0"]))
    with pytest.raises(FileFormatError, match="not a valid OBJ"):
        read_mesh(_write(tmp_path / "c.obj", ["v 0 zero 0", "f 1 2 3"]))


@pytest.mark.shared
def test_the_ycb_pear_collision_mesh_reads_and_loads(ycb_dir, tmp_path):
    """Its 503 faces are all quads (open3d read none of them)."""
    from gxprob.sim.scene import Scene

    path = ycb_dir / "YcbPear" / "collision_vhacd.obj"
    vertices, triangles = read_mesh(path)
    assert triangles.shape == (1006, 3) and vertices.shape == (505, 3)
    # the README's extents 0.066 x 0.104 x 0.066 m
    np.testing.assert_allclose(np.ptp(vertices, axis=0), (0.066, 0.104, 0.066), atol=0.003)
    with Scene(seed=0, cache=tmp_path) as scene:
        body = scene.add_mesh(path, name="pear")
        lo, hi = scene.aabb(body)
        np.testing.assert_allclose(hi - lo, (0.066, 0.104, 0.066), atol=0.012)  # hulls + margin
        # density x volume: a pear-sized (about 0.2 litre) body, not an empty one
        assert scene.objects["pear"].mass == pytest.approx(500.0 * 1.98e-4, rel=0.2)
