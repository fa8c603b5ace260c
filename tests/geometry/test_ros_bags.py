"""PointCloud2 clouds from ROS 1 and ROS 2 bags written here with rosbags' own writers (issue 19).

The message is built by hand the way a depth camera's driver lays it out (PCL's XYZRGB: x, y, z,
4 bytes of padding, a packed float32 rgb, 32-byte points; two rows padded past width *
point_step; NaN points of an organised cloud), in the camera's optical frame, with the camera's
pose on /tf_static as a chain of two transforms, one of them stated child-to-parent the other way
round.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import gxprob as gx
from gxprob.errors import FileFormatError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.geometry.ros import pointcloud2_from_cdr, pointcloud2_to_arrays
from gxprob.geometry.synthetic import Primitive, orbit_pose, primitive_view

rosbags = pytest.importorskip("rosbags")
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

PC2 = "sensor_msgs/msg/PointCloud2"
TF = "tf2_msgs/msg/TFMessage"
STAMP_NS = 1_700_000_000 * 10**9


@pytest.fixture(scope="module")
def view():
    """A box seen by a 160 x 120 camera, world frame, and the camera-to-world pose."""
    prim = Primitive("box", (0.06, 0.09, 0.15), yaw=0.4)
    intr = Intrinsics.from_fov(160, 120, 45.0)
    world = primitive_view(prim, distance=0.6, azimuth=0.7, intrinsics=intr,
                           noise=DepthNoise.off(), seed=0)  # fmt: skip
    pose = orbit_pose((0.0, 0.0, prim.height / 2.0), 0.6, math.radians(20.0), 0.7)
    return world, pose


def _pose(rng):
    R = se3.exp_so3(rng.normal(size=3))
    return se3.matrix_from_rotation_translation(R, rng.normal(size=3) * 0.5)


def _message(store, version, cam_points, rgb):
    """A PointCloud2 in PCL's XYZRGB layout: 2 rows, 24 bytes of row padding, NaN points."""
    n = len(cam_points)
    width = (5 * n) // 8 + 2  # room for the NaN points: 1 in 5
    layout = np.dtype({"names": ["x", "y", "z", "rgb"], "formats": ["<f4"] * 4,
                       "offsets": [0, 4, 8, 16], "itemsize": 32})  # fmt: skip
    rec = np.zeros(2 * width, dtype=layout)
    rec["x"] = rec["y"] = rec["z"] = np.nan
    keep = np.arange(2 * width) % 5 != 3  # NaN holes spread over the rows
    idx = np.flatnonzero(keep)[:n]
    for i, c in enumerate("xyz"):
        rec[c][idx] = cam_points[:, i]
    packed = (rgb[:, 0].astype(np.uint32) << 16) | (rgb[:, 1].astype(np.uint32) << 8) | rgb[:, 2]
    rec["rgb"][idx] = packed.view(np.float32)
    row_step = width * 32 + 24
    data = np.zeros((2, row_step), dtype=np.uint8)
    data[:, : width * 32] = np.frombuffer(rec.tobytes(), np.uint8).reshape(2, width * 32)
    ty = store.types
    stamp = ty["builtin_interfaces/msg/Time"](sec=STAMP_NS // 10**9, nanosec=0)
    header = ty["std_msgs/msg/Header"](
        **({"seq": 0} if version == 1 else {}), stamp=stamp, frame_id="camera_optical"
    )
    PF = ty["sensor_msgs/msg/PointField"]
    fields = [
        PF(name=c, offset=o, datatype=7, count=1) for c, o in zip("xyz", (0, 4, 8), strict=True)
    ]
    fields.append(PF(name="rgb", offset=16, datatype=7, count=1))
    msg = ty[PC2](header=header, height=2, width=width, fields=fields, is_bigendian=False,
                  point_step=32, row_step=row_step, data=data.reshape(-1), is_dense=False)  # fmt: skip
    return msg, idx


def _tf_message(store, version, edges):
    ty = store.types
    out = []
    for parent, child, T in edges:
        p, q = se3.pos_quat_from_matrix(T)
        header = ty["std_msgs/msg/Header"](
            **({"seq": 0} if version == 1 else {}),
            stamp=ty["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
            frame_id=parent,
        )
        tr = ty["geometry_msgs/msg/Transform"](
            translation=ty["geometry_msgs/msg/Vector3"](x=p[0], y=p[1], z=p[2]),
            rotation=ty["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )
        out.append(ty["geometry_msgs/msg/TransformStamped"](
            header=header, child_frame_id=child, transform=tr))  # fmt: skip
    return ty[TF](transforms=out)


def _write_bag(path, version, view, seed=0):
    """A bag with the camera-frame cloud at t0 + 1 s and a second one (shifted) at t0 + 3 s."""
    world, pose = view
    rng = np.random.default_rng(seed)
    T_wb, T_bl = _pose(rng), _pose(rng)  # world <- base <- camera_link
    T_ol = se3.invert(pose) @ T_wb @ T_bl  # camera_optical <- camera_link, the other way round
    cam = se3.apply(se3.invert(pose), world.points).astype(np.float32)
    rgb = rng.integers(0, 256, size=(len(cam), 3)).astype(np.uint8)
    if version == 1:
        from rosbags.rosbag1 import Writer

        store, ser = get_typestore(Stores.ROS1_NOETIC), "serialize_ros1"
        # the Noetic store lacks tf2_msgs: register it from its .msg text, as a ROS 1 user would
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF))
        writer, kw = Writer(path), {}
    else:
        from rosbags.rosbag2 import Writer

        store, ser = get_typestore(Stores.ROS2_HUMBLE), "serialize_cdr"
        from rosbags.rosbag2 import StoragePlugin

        storage = StoragePlugin.MCAP if version == "mcap" else StoragePlugin.SQLITE3
        writer, kw = Writer(path, version=9, storage_plugin=storage), {}
    msg, _ = _message(store, version, cam, rgb)
    shifted, _ = _message(store, version, cam + np.float32(0.5), rgb)
    tf = _tf_message(store, version, [("world", "base", T_wb), ("base", "camera_link", T_bl),
                                      ("camera_optical", "camera_link", T_ol)])  # fmt: skip
    with writer:
        c_tf = writer.add_connection("/tf_static", TF, typestore=store, **kw)
        c_pc = writer.add_connection("/camera/points", PC2, typestore=store, **kw)
        c_img = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store, **kw)
        writer.write(c_tf, STAMP_NS, getattr(store, ser)(tf, TF))
        writer.write(c_pc, STAMP_NS + 10**9, getattr(store, ser)(msg, PC2))
        writer.write(c_pc, STAMP_NS + 3 * 10**9, getattr(store, ser)(shifted, PC2))
        hello = store.types["std_msgs/msg/String"](data="hello")
        writer.write(c_img, STAMP_NS, getattr(store, ser)(hello, "std_msgs/msg/String"))
    return cam, rgb


@pytest.mark.parametrize("version", [1, 2, "mcap"])
def test_a_bag_cloud_in_the_world_frame_measures_as_the_cloud_given_directly(
    tmp_path, view, version
):
    world, pose = view
    path = tmp_path / ("scene.bag" if version == 1 else "scene")
    cam, _ = _write_bag(path, version, view)
    if version == "mcap":  # the storage file alone, without the folder's metadata.yaml
        (path,) = path.glob("*.mcap")
    got = gx.PointCloud.from_rosbag(path, "/camera/points", target_frame="world")
    direct = gx.PointCloud(se3.apply(pose, cam.astype(np.float64)), viewpoint=pose[:3, 3])
    assert len(got) == len(direct) == len(world)
    np.testing.assert_allclose(got.points, direct.points, atol=1e-9)
    np.testing.assert_allclose(got.viewpoint, pose[:3, 3], atol=1e-9)  # the camera's origin
    with gx.KnowledgeBase.open(":memory:") as kb:
        a = kb.observe(got, "from the bag")
        b = kb.observe(direct, "given directly")
    assert a.frame.extents == pytest.approx(b.frame.extents, abs=1e-6)
    np.testing.assert_allclose(a.frame.centroid, b.frame.centroid, atol=1e-6)
    np.testing.assert_allclose(np.abs(a.frame.axes), np.abs(b.frame.axes), atol=1e-6)
    for name, value in b.attributes.items():
        np.testing.assert_allclose(a.attributes[name], value, atol=1e-6)
    assert a.frame.extents[0] == pytest.approx(0.15, abs=0.01)  # the box's height, not garbage


def test_messages_are_picked_by_index_or_nearest_time_and_frames_kept_without_a_target(
    tmp_path, view
):
    path = tmp_path / "scene"
    cam, _ = _write_bag(path, 2, view)
    first = gx.PointCloud.from_rosbag(path, "/camera/points")
    np.testing.assert_allclose(first.points, cam, atol=1e-7)  # the camera's own frame
    np.testing.assert_allclose(first.viewpoint, 0.0)
    last = gx.PointCloud.from_rosbag(path, "/camera/points", index=-1)
    np.testing.assert_allclose(last.points, cam + np.float32(0.5), atol=1e-6)
    near = gx.PointCloud.from_rosbag(path, "/camera/points", time=2.6)  # s after the bag starts
    np.testing.assert_allclose(near.points, last.points)
    near = gx.PointCloud.from_rosbag(path, "/camera/points", time=1.4)
    np.testing.assert_allclose(near.points, first.points)
    vp = gx.PointCloud.from_rosbag(path, "/camera/points", viewpoint=None)
    assert vp.viewpoint is None


def test_bad_requests_get_typed_errors_naming_what_the_bag_holds(tmp_path, view):
    path = tmp_path / "scene.bag"
    _write_bag(path, 1, view)
    with pytest.raises(FileFormatError, match="no such bag"):
        gx.PointCloud.from_rosbag(tmp_path / "missing.bag", "/camera/points")
    with pytest.raises(ValidationError, match=r"no topic '/points'.*/camera/points"):
        gx.PointCloud.from_rosbag(path, "/points")
    with pytest.raises(ValidationError, match="holds std_msgs/msg/String"):
        gx.PointCloud.from_rosbag(path, "/chatter")
    with pytest.raises(ValidationError, match=r"out of range.*holds 2 messages"):
        gx.PointCloud.from_rosbag(path, "/camera/points", index=2)
    with pytest.raises(ValidationError, match=r"no chain of static transforms.*'map'"):
        gx.PointCloud.from_rosbag(path, "/camera/points", target_frame="map")
    with pytest.raises(ValidationError, match="not both"):
        gx.PointCloud.from_rosbag(path, "/camera/points", index=0, time=1.0)
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 64)
    with pytest.raises(FileFormatError):
        gx.PointCloud.from_rosbag(broken, "/camera/points")


def test_pointcloud2_decoding_of_colours_normals_big_endian_and_cdr_bytes(view):
    store = get_typestore(Stores.ROS2_HUMBLE)
    cam = se3.apply(se3.invert(view[1]), view[0].points).astype(np.float32)[:50]
    rgb = np.random.default_rng(1).integers(0, 256, size=(50, 3)).astype(np.uint8)
    msg, _ = _message(store, 2, cam, rgb)
    arrays = pointcloud2_to_arrays(msg)
    np.testing.assert_array_equal(arrays.points, cam.astype(np.float64))
    np.testing.assert_array_equal(arrays.colors, rgb)
    assert arrays.frame_id == "camera_optical" and arrays.stamp == STAMP_NS / 1e9
    cloud = pointcloud2_from_cdr(bytes(store.serialize_cdr(msg, PC2)))
    np.testing.assert_array_equal(cloud.points, arrays.points)
    # big-endian float64 xyz + normals + separate r, g, b bytes, as a mapping (rclpy-like)
    normals = np.tile([0.0, 0.0, -1.0], (50, 1))
    dt = np.dtype({"names": ["x", "y", "z", "normal_x", "normal_y", "normal_z", "r", "g", "b"],
                   "formats": [">f8"] * 6 + ["u1"] * 3,
                   "offsets": [0, 8, 16, 24, 32, 40, 48, 49, 50], "itemsize": 56})  # fmt: skip
    rec = np.zeros(50, dt)
    for i, c in enumerate("xyz"):
        rec[c], rec[f"normal_{c}"] = cam[:, i], normals[:, i]
    rec["r"], rec["g"], rec["b"] = rgb.T
    fields = [{"name": n, "offset": dt.fields[n][1], "datatype": 8 if i < 6 else 2, "count": 1}
              for i, n in enumerate(dt.names)]  # fmt: skip
    as_dict = {"header": {"stamp": {"sec": 3, "nanosec": 5}, "frame_id": "/cam"}, "height": 1,
               "width": 50, "fields": fields, "is_bigendian": True, "point_step": 56,
               "row_step": 56 * 50, "data": rec.tobytes(), "is_dense": True}  # fmt: skip
    got = pointcloud2_to_arrays(as_dict)
    np.testing.assert_array_equal(got.points, cam.astype(np.float64))
    np.testing.assert_array_equal(got.normals, normals)
    np.testing.assert_array_equal(got.colors, rgb)
    assert got.frame_id == "cam" and got.stamp == pytest.approx(3.000000005)
    with pytest.raises(ValidationError, match="truncated"):
        pointcloud2_to_arrays({**as_dict, "data": rec.tobytes()[:-1]})
    with pytest.raises(ValidationError, match="x, y, z"):
        pointcloud2_to_arrays({**as_dict, "fields": fields[1:]})
    with pytest.raises(ValidationError, match="not a CDR"):
        pointcloud2_from_cdr(b"\x00\x01\x00\x00garbage")


def test_gxprob_observe_reads_the_bag_and_says_where_the_sensor_is(tmp_path, view, capsys):
    from gxprob.cli import main

    world, pose = view
    path = tmp_path / "scene"
    _write_bag(path, 2, view)
    kb = str(tmp_path / "kb.sqlite")
    argv = ["observe", "box", "--rosbag", str(path), "--topic", "/camera/points", "--kb", kb]
    assert main([*argv, "--frame", "world"]) == 0
    out = capsys.readouterr().out
    vp = ", ".join(f"{v:.3f}" for v in pose[:3, 3])
    assert f"normals face the sensor at ({vp}) m" in out and "in world" in out
    with gx.KnowledgeBase.open(kb) as base:
        got = base.object("box")
        want = base.observe(world, "direct")
    np.testing.assert_allclose(got.frame.extents, want.frame.extents, atol=1e-3)  # noise-free
    assert main([*argv[:-4], "--kb", kb]) == 2  # --rosbag without --topic
    assert "--rosbag takes --topic" in capsys.readouterr().out
    assert main([*argv, "--index", "5"]) == 2
    assert "out of range" in capsys.readouterr().out
    assert main(["observe", "box", "--index", "0", "--sim", "box:0.1x0.1x0.1", "--kb", kb]) == 2
