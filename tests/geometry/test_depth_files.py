"""Depth PNGs with the intrinsics files of RealSense, Azure Kinect, open3d and ROS (issue 19):
the same cloud as PointCloud.from_depth on the array, and distortion removed exactly."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from PIL import Image

import gxprob as gx
from gxprob.errors import FileFormatError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.camera import Intrinsics
from gxprob.geometry.depth_io import read_intrinsics
from gxprob.geometry.raycast import box_mesh, plane_mesh, render_depth
from gxprob.geometry.synthetic import orbit_pose

# an Azure Kinect NFOV-unbinned sized camera (640 x 576), off-centre principal point
INTR = Intrinsics(640, 576, 504.2, 503.7, 331.6, 325.9)


@pytest.fixture(scope="module")
def depth_mm():
    """A box on a table seen from 0.7 m, in millimetres (uint16), 0 where nothing was hit."""
    pose = orbit_pose((0.0, 0.0, 0.06), 0.7, 0.5, 0.3)
    render = render_depth([box_mesh((0.08, 0.05, 0.12)), plane_mesh((1.0, 1.0))], INTR, pose)
    return np.round(render.depth * 1000.0).astype(np.uint16)


def _png(tmp_path, image, name="depth.png"):
    path = tmp_path / name
    Image.fromarray(image).save(path)
    return path


def _files(tmp_path, dist=(0.0,) * 8):
    """The four layouts, each describing INTR with OpenCV-order distortion ``dist``."""
    k1, k2, p1, p2, k3, k4, k5, k6 = dist
    i = INTR
    realsense = {"width": i.width, "height": i.height, "ppx": i.cx, "ppy": i.cy, "fx": i.fx,
                 "fy": i.fy, "model": "distortion.brown_conrady", "coeffs": [k1, k2, p1, p2, k3]}  # fmt: skip
    params = [(i.cx + 0.5 + 192) / 1024, (i.cy + 0.5 + 180) / 1024, i.fx / 1024, i.fy / 1024,
              k1, k2, k3, k4, k5, k6, 0.0, 0.0, p2, p1]  # fmt: skip
    kinect = {"CalibrationInformation": {"Cameras": [
        {"Intrinsics": {"ModelParameterCount": 14, "ModelParameters": params,
                        "ModelType": "CALIBRATION_LensDistortionModelBrownConrady"},
         "Location": "CALIBRATION_CameraLocationD0", "Purpose": "CALIBRATION_CameraPurposeDepth",
         "SensorWidth": 1024, "SensorHeight": 1024,
         "Rt": {"Rotation": [1, 0, 0, 0, 1, 0, 0, 0, 1], "Translation": [0, 0, 0]}}]}}  # fmt: skip
    o3d = {"width": i.width, "height": i.height,
           "intrinsic_matrix": [i.fx, 0, 0, 0, i.fy, 0, i.cx, i.cy, 1]}  # fmt: skip
    ros = {"image_width": i.width, "image_height": i.height, "camera_name": "depth",
           "camera_matrix": {"rows": 3, "cols": 3, "data": i.matrix.reshape(-1).tolist()},
           "distortion_model": "rational_polynomial",
           "distortion_coefficients": {"rows": 1, "cols": 8, "data": list(dist)}}  # fmt: skip
    out = {}
    for name, doc in (("realsense", realsense), ("kinect", kinect), ("open3d", o3d)):
        out[name] = tmp_path / f"{name}.json"
        out[name].write_text(json.dumps(doc))
    out["ros"] = tmp_path / "ost.yaml"
    out["ros"].write_text(yaml.safe_dump(ros))
    return out


def test_every_layout_gives_the_cloud_from_depth_gives_on_the_array(tmp_path, depth_mm):
    png = _png(tmp_path, depth_mm)
    want = gx.PointCloud.from_depth(depth_mm, INTR, depth_scale=1000.0)
    assert len(want) > 10_000
    for name, path in _files(tmp_path).items():
        cam = read_intrinsics(path, depth_mm.shape)
        assert cam.intrinsics.fx == pytest.approx(INTR.fx, abs=1e-9), name
        assert cam.intrinsics.cx == pytest.approx(INTR.cx, abs=1e-9), name
        got = gx.PointCloud.from_depth_file(png, path)
        np.testing.assert_allclose(got.points, want.points, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(got.viewpoint, 0.0)
    pose = se3.look_at([0.5, 0.2, 0.9], [0.0, 0.0, 0.0])
    moved = gx.PointCloud.from_depth_file(png, tmp_path / "ost.yaml", extrinsics=pose)
    want = gx.PointCloud.from_depth(depth_mm, INTR, pose, depth_scale=1000.0)
    np.testing.assert_allclose(moved.points, want.points, atol=1e-12)
    np.testing.assert_allclose(moved.viewpoint, pose[:3, 3])


def test_lens_distortion_is_removed_so_points_project_back_onto_their_pixels(tmp_path, depth_mm):
    dist = (0.12, -0.05, 3e-4, -2e-4, 0.01, 0.02, -0.01, 0.005)
    png = _png(tmp_path, depth_mm)
    files = _files(tmp_path, dist)
    clouds = {n: gx.PointCloud.from_depth_file(png, files[n]) for n in ("kinect", "ros")}
    np.testing.assert_allclose(clouds["kinect"].points, clouds["ros"].points, atol=1e-9)
    pts = clouds["kinect"].points
    x, y = pts[:, 0] / pts[:, 2], pts[:, 1] / pts[:, 2]
    k1, k2, p1, p2, k3, k4, k5, k6 = dist
    r2 = x * x + y * y
    radial = (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / (1 + k4 * r2 + k5 * r2**2 + k6 * r2**3)
    u = INTR.fx * (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)) + INTR.cx
    v = INTR.fy * (y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y) + INTR.cy
    vv, uu = np.nonzero(depth_mm > 0)  # from_depth's row-major pixel order
    np.testing.assert_allclose(u, uu, atol=1e-6)
    np.testing.assert_allclose(v, vv, atol=1e-6)
    pinhole = gx.PointCloud.from_depth(depth_mm, INTR, depth_scale=1000.0)
    assert np.abs(pts - pinhole.points).max() > 1e-3  # the correction is not negligible
    np.testing.assert_allclose(pts[:, 2], pinhole.points[:, 2])  # depth is z: unchanged


def test_depth_scales_and_bad_files_get_typed_errors(tmp_path, depth_mm):
    png = _png(tmp_path, depth_mm)
    files = _files(tmp_path)
    doc = json.loads(files["realsense"].read_text())
    l515 = tmp_path / "l515.json"
    l515.write_text(json.dumps({"depth": doc, "depth_scale": 0.00025}))  # nested, 0.25 mm units
    quarter = gx.PointCloud.from_depth_file(png, l515)
    mm = gx.PointCloud.from_depth_file(png, files["realsense"])
    np.testing.assert_allclose(quarter.points, 0.25 * mm.points, atol=1e-12)
    again = gx.PointCloud.from_depth_file(png, l515, depth_scale=1000.0)
    np.testing.assert_allclose(again.points, mm.points, atol=1e-12)
    eight_bit = _png(tmp_path, (depth_mm // 256).astype(np.uint8), "eight.png")
    with pytest.raises(FileFormatError, match="not a depth image"):
        gx.PointCloud.from_depth_file(eight_bit, files["open3d"])
    small = _png(tmp_path, depth_mm[:288, :320], "small.png")
    with pytest.raises(ValidationError, match="describes a 640 x 576 image"):
        gx.PointCloud.from_depth_file(small, files["open3d"])
    odd = _png(tmp_path, depth_mm[:300, :300], "odd.png")
    with pytest.raises(ValidationError, match="no Azure Kinect mode"):
        gx.PointCloud.from_depth_file(odd, files["kinect"])
    unknown = tmp_path / "unknown.json"
    unknown.write_text(json.dumps({"focal": 500}))
    with pytest.raises(FileFormatError, match="not an intrinsics layout"):
        gx.PointCloud.from_depth_file(png, unknown)
    with pytest.raises(FileFormatError, match="no such depth image"):
        gx.PointCloud.from_depth_file(tmp_path / "none.png", files["open3d"])
    fisheye = tmp_path / "fisheye.yaml"
    fisheye.write_text(yaml.safe_dump({**yaml.safe_load(files["ros"].read_text()),
                                       "distortion_model": "equidistant"}))  # fmt: skip
    with pytest.raises(ValidationError, match="equidistant"):
        gx.PointCloud.from_depth_file(png, fisheye)


def test_gxprob_observe_back_projects_a_depth_file(tmp_path, depth_mm, capsys):
    from gxprob.cli import main

    png = _png(tmp_path, depth_mm)
    files = _files(tmp_path)
    kb = str(tmp_path / "kb.sqlite")
    argv = ["observe", "scene", "--depth", str(png), "--intrinsics", str(files["kinect"])]
    assert main([*argv, "--segment", "--kb", kb]) == 0  # the table is in view: segment it
    assert "normals face the sensor at (0.000, 0.000, 0.000) m" in capsys.readouterr().out
    with gx.KnowledgeBase.open(kb) as base:
        rec = base.object("scene")
    assert rec.frame.extents[0] == pytest.approx(0.12, abs=0.01)  # the box's height
    assert main(["observe", "x", "--depth", str(png), "--kb", kb]) == 2
    assert "--depth takes --intrinsics" in capsys.readouterr().out
    assert main([*argv[:2], "--depth-scale", "1000", "--sim", "box:0.1x0.1x0.1", "--kb", kb]) == 2
