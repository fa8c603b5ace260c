"""PointCloud: files, bytes, depth back-projection, normals, voxel grid, open3d conversion."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import open3d as o3d
import pytest

from gxprob.errors import CloudError, FileFormatError, ShapeError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.camera import Intrinsics
from gxprob.geometry.pointcloud import PointCloud


def sphere(n: int, radius: float = 0.1, seed: int = 0) -> np.ndarray:
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return radius * v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.fixture
def cloud() -> PointCloud:
    pts = sphere(500) + np.array([0.3, -0.2, 0.5])
    normals = (pts - [0.3, -0.2, 0.5]) / 0.1
    return PointCloud(pts, normals=normals, viewpoint=[1.0, 2.0, 3.0])


# -- files -----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("ext", "ascii", "atol", "has_normals", "has_viewpoint"),
    [
        (".ply", False, 1e-12, True, True),  # binary PLY stores float64
        (".ply", True, 1e-5, True, True),  # ASCII PLY keeps 6 significant digits
        (".pcd", False, 1e-6, True, True),  # PCD stores float32
        (".pcd", True, 1e-6, True, True),
        (".xyz", False, 1e-6, False, False),  # XYZ holds points only
        (".npz", False, 1e-6, True, True),  # float32 points and normals
    ],
)
def test_file_round_trip(tmp_path, cloud, ext, ascii, atol, has_normals, has_viewpoint):
    path = cloud.to_file(tmp_path / f"c{ext}", ascii=ascii)
    back = PointCloud.from_file(path)
    np.testing.assert_allclose(back.points, cloud.points, atol=atol)
    assert back.has_normals == has_normals
    if has_normals:
        np.testing.assert_allclose(back.normals, cloud.normals, atol=10 * atol)
    if has_viewpoint:
        np.testing.assert_allclose(back.viewpoint, cloud.viewpoint, atol=1e-12)
    else:
        assert back.viewpoint is None
    assert [p.name for p in tmp_path.iterdir()] == [f"c{ext}"]  # no temporary left behind


def test_reads_files_written_by_open3d_itself(tmp_path):
    pts = sphere(200)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    for ext in (".ply", ".pcd", ".xyz"):
        assert o3d.io.write_point_cloud(str(tmp_path / f"a{ext}"), pcd)
        back = PointCloud.from_file(tmp_path / f"a{ext}")
        np.testing.assert_allclose(back.points, pts, atol=1e-6)
        assert back.viewpoint is None and not back.has_normals  # default PCD VIEWPOINT: unknown
    given = PointCloud.from_file(tmp_path / "a.ply", viewpoint=[0, 0, 1])
    np.testing.assert_array_equal(given.viewpoint, [0.0, 0.0, 1.0])


def test_pcd_nan_rows_are_dropped(tmp_path):
    pts = np.r_[sphere(50), [[np.nan, np.nan, np.nan]]]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    assert o3d.io.write_point_cloud(str(tmp_path / "n.pcd"), pcd)
    assert len(PointCloud.from_file(tmp_path / "n.pcd")) == 50


@pytest.mark.parametrize("ext", [".ply", ".pcd"])
@pytest.mark.parametrize("ascii", [False, True])
def test_truncated_files_are_rejected(tmp_path, cloud, ext, ascii):
    path = cloud.to_file(tmp_path / f"c{ext}", ascii=ascii)
    data = path.read_bytes()
    # cut inside the data, past the header (open3d alone returns garbage or a short cloud)
    path.write_bytes(data[: len(data) - len(data) // 3])
    with pytest.raises(FileFormatError, match=r"truncated|declares"):
        PointCloud.from_file(path)


def test_truncated_xyz_is_rejected(tmp_path, cloud):
    path = cloud.to_file(tmp_path / "c.xyz")
    lines = path.read_bytes().splitlines()
    path.write_bytes(b"\n".join([*lines[:100], b"0.1 zz"]) + b"\n")
    with pytest.raises(FileFormatError, match="declares 101"):
        PointCloud.from_file(path)


@pytest.mark.parametrize("ext", [".ply", ".pcd", ".xyz", ".npz"])
def test_garbage_bytes_are_rejected(tmp_path, ext):
    path = tmp_path / f"g{ext}"
    path.write_bytes(np.random.default_rng(1).bytes(4096))
    with pytest.raises(FileFormatError):
        PointCloud.from_file(path)


def test_missing_empty_and_unknown_files(tmp_path, cloud):
    with pytest.raises(FileFormatError, match="no such file"):
        PointCloud.from_file(tmp_path / "missing.ply")
    (tmp_path / "empty.pcd").write_bytes(b"")
    with pytest.raises(FileFormatError, match="empty"):
        PointCloud.from_file(tmp_path / "empty.pcd")
    (tmp_path / "c.txt").write_text("0 0 0\n")
    with pytest.raises(FileFormatError, match="unknown point-cloud extension"):
        PointCloud.from_file(tmp_path / "c.txt")
    with pytest.raises(FileFormatError, match="unknown point-cloud extension"):
        cloud.to_file(tmp_path / "c.obj")
    with pytest.raises(FileFormatError, match="does not exist"):
        cloud.to_file(tmp_path / "nowhere" / "c.ply")
    with pytest.raises(CloudError, match="empty"):
        PointCloud(np.zeros((0, 3))).to_file(tmp_path / "e.ply")


def test_a_ply_with_no_points_or_a_wrong_extension_is_rejected(tmp_path, cloud):
    header = b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
    (tmp_path / "zero.ply").write_bytes(header + b"property float z\nend_header\n")
    with pytest.raises(FileFormatError, match=r"no points|declares 0"):
        PointCloud.from_file(tmp_path / "zero.ply")
    pcd_bytes = cloud.to_file(tmp_path / "c.pcd").read_bytes()
    (tmp_path / "pcd.ply").write_bytes(pcd_bytes)  # a PCD named .ply
    with pytest.raises(FileFormatError, match="not a PLY"):
        PointCloud.from_file(tmp_path / "pcd.ply")


# -- bytes -----------------------------------------------------------------------------------------
def test_bytes_round_trip_is_compact(cloud):
    blob = cloud.to_bytes()
    back = PointCloud.from_bytes(blob)
    np.testing.assert_allclose(back.points, cloud.points, atol=1e-6)  # float32 storage
    np.testing.assert_allclose(back.normals, cloud.normals, atol=1e-6)
    np.testing.assert_array_equal(back.viewpoint, cloud.viewpoint)  # float64 storage
    assert len(blob) < 500 * 6 * 4 + 1200  # float32 payload plus the zip overhead
    bare = PointCloud.from_bytes(PointCloud(cloud.points).to_bytes())
    assert bare.normals is None and bare.viewpoint is None


def test_corrupt_bytes_are_rejected(cloud):
    blob = bytearray(cloud.to_bytes())
    blob[len(blob) // 2 : len(blob) // 2 + 16] = b"\xff" * 16  # breaks the CRC of a member
    for bad in (bytes(blob), cloud.to_bytes()[:200], b"not an npz", b""):
        with pytest.raises(FileFormatError):
            PointCloud.from_bytes(bad)
    with pytest.raises(FileFormatError, match="expected bytes"):
        PointCloud.from_bytes("a string")  # type: ignore[arg-type]


def test_foreign_npz_and_pickles_are_rejected():
    buf = io.BytesIO()
    np.savez(buf, points=np.array([{"a": 1}], dtype=object))
    with pytest.raises(FileFormatError):
        PointCloud.from_bytes(buf.getvalue())
    buf = io.BytesIO()
    np.savez(buf, xyz=np.zeros((3, 3)))
    with pytest.raises(FileFormatError, match="expected arrays 'points'"):
        PointCloud.from_bytes(buf.getvalue())
    buf = io.BytesIO()
    np.savez(buf, points=np.full((3, 3), np.nan))
    with pytest.raises(FileFormatError, match="invalid cloud"):
        PointCloud.from_bytes(buf.getvalue())
    assert zipfile.is_zipfile(io.BytesIO(buf.getvalue()))


# -- depth images ----------------------------------------------------------------------------------
def test_from_depth_back_projects_a_hand_computed_pixel():
    K = Intrinsics(width=4, height=3, fx=2.0, fy=4.0, cx=1.5, cy=1.0)
    depth = np.zeros((3, 4))
    depth[0, 3] = 2.0  # pixel u = 3, v = 0
    # camera frame: x = (3 - 1.5) * 2 / 2 = 1.5, y = (0 - 1) * 2 / 4 = -0.5, z = 2
    pose = se3.look_at([1.0, 2.0, 3.0], [1.0, 2.0, 0.0], up=[0.0, 1.0, 0.0])  # looking down -z
    cloud = PointCloud.from_depth(depth, K, pose)
    # camera axes in the world: x = (-1, 0, 0)... computed from look_at: z_c = -z_w, x_c = z_c x up
    R = pose[:3, :3]
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(R[:, 0], [1, 0, 0], atol=1e-12)  # (0,0,-1) x (0,1,0) = (1,0,0)
    np.testing.assert_allclose(R[:, 1], [0, -1, 0], atol=1e-12)
    expected = np.array([1.0, 2.0, 3.0]) + 1.5 * R[:, 0] - 0.5 * R[:, 1] + 2.0 * R[:, 2]
    np.testing.assert_allclose(cloud.points, [expected], atol=1e-12)
    np.testing.assert_allclose(expected, [2.5, 2.5, 1.0])
    np.testing.assert_array_equal(cloud.viewpoint, [1.0, 2.0, 3.0])


def test_from_depth_drops_invalid_pixels_and_scales_integers():
    K = Intrinsics(3, 2, 1.0, 1.0, 1.0, 0.5)
    depth = np.array([[0.0, np.nan, np.inf], [1.0, -2.0, 5.0]])
    cloud = PointCloud.from_depth(depth, K)
    np.testing.assert_allclose(cloud.points[:, 2], [1.0, 5.0])  # row-major order
    assert len(PointCloud.from_depth(depth, K, max_depth=2.0)) == 1
    mm = np.array([[0, 1000, 0], [250, 0, 0]], dtype=np.uint16)
    np.testing.assert_allclose(
        PointCloud.from_depth(mm, K, depth_scale=1000).points[:, 2], [1, 0.25]
    )
    masked = PointCloud.from_depth(
        mm, K, depth_scale=1000.0, mask=np.array([[0, 0, 0], [1, 1, 1]]) > 0
    )
    np.testing.assert_allclose(masked.points, [[-0.25, 0.125, 0.25]])
    with pytest.raises(ValidationError, match="depth_scale"):
        PointCloud.from_depth(mm, K)


def test_from_depth_rejects_bad_input():
    K = Intrinsics(3, 2, 1.0, 1.0, 1.0, 0.5)
    with pytest.raises(ShapeError, match=r"\(2, 3\)"):
        PointCloud.from_depth(np.ones((3, 2)), K)
    with pytest.raises(ShapeError, match="mask"):
        PointCloud.from_depth(np.ones((2, 3)), K, mask=np.ones((2, 3)))
    with pytest.raises(CloudError, match="no valid pixel"):
        PointCloud.from_depth(np.zeros((2, 3)), K)
    with pytest.raises(ValidationError, match="Intrinsics"):
        PointCloud.from_depth(np.ones((2, 3)), np.eye(3))  # type: ignore[arg-type]
    with pytest.raises(ShapeError, match="extrinsics"):
        PointCloud.from_depth(np.ones((2, 3)), K, np.tile(np.eye(4), (2, 1, 1)))


# -- normals ---------------------------------------------------------------------------------------
def test_sphere_normals_point_outward():
    pts = sphere(3000, radius=0.1, seed=2)
    cloud = PointCloud(pts).estimate_normals(orient="outward")
    cos = np.einsum("ij,ij->i", cloud.normals, pts / 0.1)
    # PCA of 30 neighbours on a 10 cm sphere: the tangent-plane tilt is a few degrees at most
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 10.0
    assert np.median(cos) > np.cos(np.radians(3.0))


def test_normals_face_the_viewpoint():
    pts = sphere(3000, radius=0.1, seed=3)
    vp = np.array([0.0, 0.0, 1.0])
    cap = pts[pts[:, 2] > 0.03]  # the part a camera on +z sees
    cloud = PointCloud(cap, viewpoint=vp).estimate_normals(radius=0.03)
    assert np.all(np.einsum("ij,ij->i", cloud.normals, vp - cap) > 0.0)
    assert np.all(np.einsum("ij,ij->i", cloud.normals, cap / 0.1) > np.cos(np.radians(10)))
    # the same cloud seen from inside the sphere: normals flip inwards
    inside = PointCloud(cap).estimate_normals(viewpoint=[0.0, 0.0, 0.0])
    assert np.all(np.einsum("ij,ij->i", inside.normals, cap) < 0.0)
    np.testing.assert_array_equal(inside.viewpoint, [0.0, 0.0, 0.0])


def test_plane_normals_follow_the_side_of_the_viewpoint():
    g = np.linspace(0, 0.1, 20)
    pts = np.stack(np.meshgrid(g, g, [0.0]), axis=-1).reshape(-1, 3)
    up = PointCloud(pts, viewpoint=[0, 0, 1]).estimate_normals()
    down = PointCloud(pts, viewpoint=[0, 0, -1]).estimate_normals()
    np.testing.assert_allclose(up.normals, np.tile([0, 0, 1.0], (len(pts), 1)), atol=1e-9)
    np.testing.assert_allclose(down.normals, np.tile([0, 0, -1.0], (len(pts), 1)), atol=1e-9)


def test_estimate_normals_errors():
    with pytest.raises(CloudError, match="orient='outward'"):
        PointCloud(sphere(100)).estimate_normals()
    with pytest.raises(CloudError, match="at least 3"):
        PointCloud(sphere(2), viewpoint=[0, 0, 1]).estimate_normals()
    with pytest.raises(ValidationError, match="orient"):
        PointCloud(sphere(100)).estimate_normals(orient="inward")
    with pytest.raises(ValidationError, match="max_nn"):
        PointCloud(sphere(100)).estimate_normals(max_nn=2, orient="outward")
    with pytest.raises(ValidationError, match="radius"):
        PointCloud(sphere(100)).estimate_normals(radius=-1.0, orient="outward")


# -- voxel grid ------------------------------------------------------------------------------------
def test_voxel_size_sets_the_spacing():
    g = np.arange(0.0, 0.1, 0.001) + 0.0005  # 100 x 100 points, 1 mm apart, in [0, 0.1)
    pts = np.stack(np.meshgrid(g, g, [0.0]), axis=-1).reshape(-1, 3)
    cloud = PointCloud(pts, normals=np.tile([0, 0, 1.0], (len(pts), 1)), viewpoint=[0, 0, 1])
    counts = []
    for voxel in (0.002, 0.005, 0.01):
        down = cloud.voxel_down_sample(voxel)
        counts.append(len(down))
        # one point per occupied voxel: (0.1 / voxel)^2, plus at most one extra row and column
        n_side = round(0.1 / voxel)
        assert n_side**2 <= len(down) <= (n_side + 1) ** 2
        np.testing.assert_allclose(down.normals, np.tile([0, 0, 1.0], (len(down), 1)), atol=1e-12)
        np.testing.assert_array_equal(down.viewpoint, [0, 0, 1])
    assert counts == sorted(counts, reverse=True)


def test_voxel_normals_that_cancel_fall_back_to_a_point_normal():
    pts = np.array([[0.0001, 0.0, 0.0], [0.0002, 0.0, 0.0], [0.5, 0.5, 0.5]])
    normals = np.array([[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]])
    down = PointCloud(pts, normals=normals).voxel_down_sample(0.01)
    assert len(down) == 2
    np.testing.assert_allclose(np.linalg.norm(down.normals, axis=1), 1.0)
    with pytest.raises(ValidationError, match="voxel_size"):
        PointCloud(pts).voxel_down_sample(0.0)


def test_open3d_round_trip(cloud):
    pcd = cloud.to_open3d()
    assert isinstance(pcd, o3d.geometry.PointCloud) and pcd.has_normals()
    back = PointCloud.from_open3d(pcd, viewpoint=cloud.viewpoint)
    np.testing.assert_array_equal(back.points, cloud.points)
    np.testing.assert_allclose(back.normals, cloud.normals, atol=1e-15)
    with pytest.raises(ValidationError, match="open3d"):
        PointCloud.from_open3d(cloud.points)
