"""Depth images and camera intrinsics from the files sensor tools write, back-projected through
:meth:`PointCloud.from_depth`.

The depth image is a 16-bit single-channel PNG (millimetres, as RealSense, Azure Kinect, ROS
``16UC1`` and open3d recorders write them; a 32-bit float TIFF in metres is read too), read
with Pillow. The intrinsics file is JSON or YAML in one of these layouts, told apart by its
keys:

- **RealSense**: pyrealsense2's ``rs2_intrinsics`` fields ``width, height, fx, fy, ppx, ppy``
  (with ``model`` and ``coeffs``), at the top level or under a key such as ``"depth"``, and
  optionally ``depth_scale`` in RealSense's sense (metres per unit, 0.001 on a D400).
- **Azure Kinect**: the raw calibration JSON (``CalibrationInformation.Cameras[...]``, from
  ``k4arecorder``'s attachment or ``k4a_device_get_raw_calibration``): the depth camera
  (``CALIBRATION_CameraLocationD0``) for a depth-mode image size (640 x 576, 320 x 288,
  512 x 512, 1024 x 1024), the colour camera (``PV0``) for a colour-mode size (depth
  transformed to colour); its normalised ``ModelParameters`` (cx, cy, fx, fy, k1..k6, codx,
  cody, p2, p1) are turned into pixels for that mode as the Sensor SDK does
  (``transformation_get_mode_specific_camera_calibration``).
- **open3d**: ``PinholeCameraIntrinsic`` JSON (``width, height, intrinsic_matrix``: 9 values,
  column-major), as ``open3d.io.write_pinhole_camera_intrinsic`` and open3d's RealSense and
  Azure Kinect recorders write it.
- **ROS**: a ``camera_calibration`` YAML (``image_width, image_height, camera_matrix.data,
  distortion_coefficients.data``) or a ``sensor_msgs/CameraInfo`` echoed to YAML (``width,
  height, k``/``K``, ``d``/``D``).

Lens distortion (Brown-Conrady ``k1, k2, p1, p2, k3[, k4, k5, k6]``, OpenCV's order) is removed
by the fixed-point iteration of OpenCV's ``undistortPoints`` and librealsense's deprojection;
other models (fisheye, f-theta) are refused.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import FileFormatError, ValidationError
from gxprob.geometry.camera import Intrinsics
from gxprob.geometry.pointcloud import PointCloud

__all__ = ["CameraFile", "read_depth_cloud", "read_depth_image", "read_intrinsics"]

FloatArray = NDArray[np.float64]
logger = logging.getLogger(__name__)

MILLIMETRES = 1000.0
"""gxprob's depth_scale (metres = raw / depth_scale) of a 16-bit image in millimetres."""

# Azure Kinect modes: output size -> (calibration image binned size, crop offset), Sensor SDK
_K4A_DEPTH = {
    (320, 288): ((512, 512), (96, 90)),
    (640, 576): ((1024, 1024), (192, 180)),
    (512, 512): ((512, 512), (0, 0)),
    (1024, 1024): ((1024, 1024), (0, 0)),
}
_K4A_COLOR = {  # from a 4:3 raw calibration
    (1280, 720): ((1280, 960), (0, 120)),
    (1920, 1080): ((1920, 1440), (0, 180)),
    (2560, 1440): ((2560, 1920), (0, 240)),
    (2048, 1536): ((2048, 1536), (0, 0)),
    (3840, 2160): ((3840, 2880), (0, 360)),
    (4096, 3072): ((4096, 3072), (0, 0)),
}


@dataclass(frozen=True)
class CameraFile:
    """What an intrinsics file says.

    Attributes
    ----------
    intrinsics : Intrinsics
        Pinhole intrinsics (pixels, OpenCV's principal point convention).
    distortion : (8,) float64
        ``k1, k2, p1, p2, k3, k4, k5, k6`` (zeros: none).
    depth_scale : float or None
        gxprob's depth scale (metres = raw / depth_scale) when the file gives one.
    source : str
        The layout recognised ("realsense", "azure_kinect", "open3d", "ros").
    """

    intrinsics: Intrinsics
    distortion: FloatArray
    depth_scale: float | None
    source: str


def _load(path: Path) -> Any:
    if not path.is_file():
        raise FileFormatError(f"{path}: no such intrinsics file; check the path")
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        if path.suffix.lower() == ".json":
            return json.loads(text)
        import yaml

        return yaml.safe_load(text.replace("%YAML:1.0", "", 1))
    except Exception as exc:  # json's and yaml's parse errors
        raise FileFormatError(f"{path}: not valid JSON or YAML ({exc})") from exc


def _coeffs(values: Any, n_max: int = 8) -> FloatArray:
    d = np.zeros(8)
    v = np.asarray([] if values is None else values, dtype=np.float64).reshape(-1)[:n_max]
    d[: len(v)] = v
    return d


def _realsense(doc: dict[str, Any], shape: tuple[int, int] | None) -> CameraFile:
    cand = doc if "ppx" in doc else None
    if cand is None:
        nested = {k: v for k, v in doc.items() if isinstance(v, dict) and "ppx" in v}
        cand = nested.get("depth") or next(iter(nested.values()))
    model = str(cand.get("model", "none")).lower().replace("_", " ")
    if model not in ("none", "brown conrady", "inverse brown conrady", "distortion.none",
                     "distortion.brown conrady", "distortion.inverse brown conrady"):  # fmt: skip
        raise ValidationError(f"RealSense distortion model {cand.get('model')!r} is not supported")
    intr = Intrinsics(int(cand["width"]), int(cand["height"]), cand["fx"], cand["fy"],
                      cand["ppx"], cand["ppy"])  # fmt: skip
    unit = cand.get("depth_scale", doc.get("depth_scale"))  # RealSense: metres per unit
    scale = None if unit is None else 1.0 / float(unit)
    return CameraFile(intr, _coeffs(cand.get("coeffs"), 5), scale, "realsense")


def _k4a(doc: dict[str, Any], shape: tuple[int, int] | None) -> CameraFile:
    if shape is None:
        raise ValidationError("an Azure Kinect calibration needs the image size to pick its mode")
    h, w = shape
    cams = {c.get("Location"): c for c in doc["CalibrationInformation"]["Cameras"]}
    if (w, h) in _K4A_DEPTH:
        cam, (binned, crop) = cams.get("CALIBRATION_CameraLocationD0"), _K4A_DEPTH[(w, h)]
    elif (w, h) in _K4A_COLOR:
        cam, (binned, crop) = cams.get("CALIBRATION_CameraLocationPV0"), _K4A_COLOR[(w, h)]
    else:
        raise ValidationError(
            f"a {w} x {h} depth image is no Azure Kinect mode: depth modes are "
            f"{sorted(_K4A_DEPTH)}, colour modes {sorted(_K4A_COLOR)} (width, height)"
        )
    if cam is None:
        raise FileFormatError("the Azure Kinect calibration lacks the camera of this image size")
    p = [float(x) for x in cam["Intrinsics"]["ModelParameters"]]
    cx, cy, fx, fy = p[0] * binned[0], p[1] * binned[1], p[2] * binned[0], p[3] * binned[1]
    if len(p) > 11 and (p[10] != 0.0 or p[11] != 0.0):
        raise ValidationError("an Azure Kinect centre of distortion (codx, cody) is not supported")
    dist = np.zeros(8)
    if len(p) >= 14:  # k1..k6, codx, cody, p2, p1 -> OpenCV's k1 k2 p1 p2 k3 k4 k5 k6
        dist[:] = [p[4], p[5], p[13], p[12], p[6], p[7], p[8], p[9]]
    intr = Intrinsics(w, h, fx, fy, cx - crop[0] - 0.5, cy - crop[1] - 0.5)
    return CameraFile(intr, dist, MILLIMETRES, "azure_kinect")


def _open3d(doc: dict[str, Any], shape: tuple[int, int] | None) -> CameraFile:
    K = np.asarray(doc["intrinsic_matrix"], dtype=np.float64).reshape(3, 3).T  # column-major
    intr = Intrinsics(int(doc["width"]), int(doc["height"]), K[0, 0], K[1, 1], K[0, 2], K[1, 2])
    return CameraFile(intr, np.zeros(8), None, "open3d")


def _ros(doc: dict[str, Any], shape: tuple[int, int] | None) -> CameraFile:
    if "camera_matrix" in doc:
        K = doc["camera_matrix"]["data"]
        D = (doc.get("distortion_coefficients") or {}).get("data")
        w, h = doc["image_width"], doc["image_height"]
    else:
        K, D, w, h = (
            doc.get("k", doc.get("K")),
            doc.get("d", doc.get("D")),
            doc["width"],
            doc["height"],
        )
    model = str(doc.get("distortion_model", "plumb_bob"))
    if model not in ("plumb_bob", "rational_polynomial", ""):
        raise ValidationError(f"ROS distortion model {model!r} is not supported (plumb_bob, "
                              "rational_polynomial)")  # fmt: skip
    K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    intr = Intrinsics(int(w), int(h), K[0, 0], K[1, 1], K[0, 2], K[1, 2])
    return CameraFile(intr, _coeffs(D), None, "ros")


def read_intrinsics(
    path: str | os.PathLike[str], image_shape: tuple[int, int] | None = None
) -> CameraFile:
    """Read a RealSense, Azure Kinect, open3d or ROS intrinsics file (JSON or YAML).

    Parameters
    ----------
    path : path-like
        ``.json``, ``.yaml`` or ``.yml``.
    image_shape : (H, W), optional
        The depth image's shape: picks the Azure Kinect mode, and is checked against the file.

    Returns
    -------
    CameraFile

    Raises
    ------
    FileFormatError
        A missing or unparsable file, or a layout none of the four.
    ValidationError
        Values the layout does not allow (an unsupported distortion model, a size that is no
        Azure Kinect mode, a size that differs from the image's).
    """
    p = Path(path)
    doc = _load(p)
    if not isinstance(doc, dict):
        raise FileFormatError(f"{p}: expected a JSON or YAML mapping of intrinsics")
    if "CalibrationInformation" in doc:
        reader = _k4a
    elif "intrinsic_matrix" in doc:
        reader = _open3d
    elif "camera_matrix" in doc or any(k in doc for k in ("k", "K")):
        reader = _ros
    elif "ppx" in doc or any(isinstance(v, dict) and "ppx" in v for v in doc.values()):
        reader = _realsense
    else:
        raise FileFormatError(
            f"{p}: not an intrinsics layout gxprob knows (keys {sorted(doc)[:8]}); give a "
            "RealSense (fx, fy, ppx, ppy, width, height), Azure Kinect (CalibrationInformation), "
            "open3d (intrinsic_matrix) or ROS camera_info file"
        )
    try:
        cam = reader(doc, image_shape)
    except (KeyError, TypeError, IndexError, StopIteration) as exc:
        raise FileFormatError(
            f"{p}: a malformed {reader.__name__[1:]} intrinsics file ({exc!r})"
        ) from exc
    if image_shape is not None and cam.intrinsics.shape != tuple(image_shape):
        raise ValidationError(
            f"{p} describes a {cam.intrinsics.width} x {cam.intrinsics.height} image but the "
            f"depth image is {image_shape[1]} x {image_shape[0]}; pass the intrinsics of the "
            "stream the depth image came from (depth, or colour when aligned to it)"
        )
    return cam


def read_depth_image(path: str | os.PathLike[str]) -> NDArray[Any]:
    """A depth image (H, W): uint16 from a 16-bit PNG, float32 from a 32-bit float TIFF.

    Raises
    ------
    FileFormatError
        A missing or unreadable file, or an image that is not single-channel 16-bit or float.
    """
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(f"{p}: no such depth image; check the path")
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(p) as img:
            mode = img.mode
            arr = np.asarray(img)
    except (OSError, UnidentifiedImageError) as exc:
        raise FileFormatError(f"{p}: not a readable image ({exc})") from exc
    if mode in ("I;16", "I;16B", "I;16L", "I") and arr.ndim == 2:
        if mode == "I" and (arr.min() < 0 or arr.max() > 65535):
            raise FileFormatError(f"{p}: 32-bit integer depth outside 0..65535; not millimetres")
        return arr.astype(np.uint16)
    if mode == "F" and arr.ndim == 2:
        return arr.astype(np.float32)
    raise FileFormatError(
        f"{p}: a {mode} image is not a depth image: save depth as a 16-bit single-channel PNG "
        "(millimetres) or a 32-bit float TIFF (metres)"
    )


def _undistort(x: FloatArray, y: FloatArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Undistorted normalised coordinates of distorted ones (OpenCV's fixed-point iteration)."""
    k1, k2, p1, p2, k3, k4, k5, k6 = d
    xu, yu = x.copy(), y.copy()
    for _ in range(20):
        r2 = xu * xu + yu * yu
        icdist = (1 + ((k6 * r2 + k5) * r2 + k4) * r2) / (1 + ((k3 * r2 + k2) * r2 + k1) * r2)
        dx = 2 * p1 * xu * yu + p2 * (r2 + 2 * xu * xu)
        dy = p1 * (r2 + 2 * yu * yu) + 2 * p2 * xu * yu
        xu, yu = (x - dx) * icdist, (y - dy) * icdist
    return xu, yu


def read_depth_cloud(
    depth: str | os.PathLike[str],
    intrinsics: str | os.PathLike[str],
    *,
    depth_scale: float | None = None,
    extrinsics: ArrayLike | None = None,
    max_depth: float | None = None,
) -> PointCloud:
    """A cloud from a depth image file and an intrinsics file; see
    :meth:`PointCloud.from_depth_file`.

    Parameters
    ----------
    depth : path-like
        16-bit PNG (millimetres by default) or 32-bit float TIFF (metres).
    intrinsics : path-like
        RealSense, Azure Kinect, open3d or ROS intrinsics (JSON or YAML).
    depth_scale : float, optional
        Metres = raw / depth_scale. By default the file's (RealSense ``depth_scale`` 0.001 m per
        unit is 1000 here), else 1000 for a 16-bit image (millimetres) and 1 for a float one.
    extrinsics : (4, 4) array_like, optional
        Camera-to-world pose; the camera frame by default.
    max_depth : float, optional
        Drop readings farther than this (m).

    Returns
    -------
    PointCloud
        Points of the valid pixels, viewpoint at the camera origin, lens distortion removed.
    """
    image = read_depth_image(depth)
    cam = read_intrinsics(intrinsics, image.shape)
    scale = depth_scale if depth_scale is not None else cam.depth_scale
    if scale is None:
        scale = MILLIMETRES if image.dtype == np.uint16 else 1.0
        logger.info("%s: depth_scale %g assumed (%s)", depth, scale,
                    "millimetres" if scale == MILLIMETRES else "metres")  # fmt: skip
    cloud = PointCloud.from_depth(image, cam.intrinsics, None, scale, max_depth)
    if np.any(cam.distortion != 0.0):
        pts = cloud.points
        xu, yu = _undistort(pts[:, 0] / pts[:, 2], pts[:, 1] / pts[:, 2], cam.distortion)
        cloud = PointCloud(np.stack([xu, yu, np.ones_like(xu)], axis=1) * pts[:, 2:], None,
                           cloud.viewpoint)  # fmt: skip
    return cloud if extrinsics is None else cloud.transformed(extrinsics)
