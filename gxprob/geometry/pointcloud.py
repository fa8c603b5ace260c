"""PointCloud: points (N, 3), optional normals (N, 3) and the viewpoint they were seen from.

Besides the core container: reading and writing PLY / PCD / XYZ and NPZ files (in ``cloud_io``),
back-projection of depth images, normal estimation oriented towards the viewpoint, voxel
down-sampling, conversion to and from open3d, and a compact byte form for the knowledge base.
"""

from __future__ import annotations

import io
import logging
import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob import _lazy
from gxprob.errors import (
    CloudError,
    DegenerateGeometryError,
    ShapeError,
    ValidationError,
)
from gxprob.geometry import se3
from gxprob.geometry.camera import Intrinsics, bool_image

__all__ = ["PointCloud"]

FloatArray = NDArray[np.float64]
logger = logging.getLogger(__name__)


def _as_points(x: ArrayLike, name: str) -> FloatArray:
    try:
        kind = x.dtype.kind if isinstance(x, np.ndarray) else np.asarray(x).dtype.kind
    except (TypeError, ValueError) as exc:  # ragged lists, unconvertible objects
        raise ShapeError(
            f"{name} must be a numeric (N, 3) array, got {type(x).__name__}: {exc}"
        ) from exc
    if kind not in "biuf":
        raise ShapeError(
            f"{name} must be a real numeric (N, 3) array, got dtype kind {kind!r} "
            "(complex, text or objects); convert it to float first"
        )
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric (N, 3) array, got {type(x).__name__}") from exc
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ShapeError(f"expected {name} of shape (N, 3), actual shape = {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int((~np.isfinite(arr)).any(axis=1).sum())
        raise CloudError(
            f"{name} has {bad} rows with NaN or inf; drop invalid depth pixels before building a "
            "cloud (PointCloud.from_depth does this)"
        )
    return arr


class PointCloud:
    """A point cloud in the world frame, with optional normals and the sensor viewpoint.

    Parameters
    ----------
    points : (N, 3) array_like
        Positions (m). Must be finite.
    normals : (N, 3) array_like, optional
        Unit surface normals, oriented towards the viewpoint when it is known.
    viewpoint : (3,) array_like, optional
        Position of the sensor that saw the cloud (m), used to orient normals.

    Raises
    ------
    ShapeError
        ``points`` or ``normals`` is not (N, 3), or their lengths differ.
    CloudError
        NaN or inf anywhere, or a zero-length normal.
    """

    __slots__ = ("_normals", "_points", "_viewpoint")

    def __init__(
        self,
        points: ArrayLike,
        normals: ArrayLike | None = None,
        viewpoint: ArrayLike | None = None,
    ) -> None:
        self._points = _as_points(points, "points")
        self._points.setflags(write=False)
        self._normals: FloatArray | None = None
        if normals is not None:
            n = _as_points(normals, "normals")
            if n.shape[0] != self._points.shape[0]:
                raise ShapeError(
                    f"normals must match points: got {n.shape[0]} normals for "
                    f"{self._points.shape[0]} points"
                )
            norm = np.linalg.norm(n, axis=1, keepdims=True)
            if np.any(norm < 1e-9):
                raise CloudError("normals contain zero-length vectors; re-estimate them")
            self._normals = n / norm
            self._normals.setflags(write=False)
        self._viewpoint: FloatArray | None = None
        if viewpoint is not None:
            v = _as_viewpoint(viewpoint)
            self._viewpoint = v
            self._viewpoint.setflags(write=False)

    # -- views ------------------------------------------------------------------------------------
    @property
    def points(self) -> FloatArray:
        """(N, 3) float64, read-only."""
        return self._points

    @property
    def normals(self) -> FloatArray | None:
        """(N, 3) float64 unit normals, read-only, or None."""
        return self._normals

    @property
    def viewpoint(self) -> FloatArray | None:
        """(3,) sensor position, or None when unknown."""
        return self._viewpoint

    @property
    def has_normals(self) -> bool:
        return self._normals is not None

    def __len__(self) -> int:
        return int(self._points.shape[0])

    def __repr__(self) -> str:
        vp = None if self._viewpoint is None else np.round(self._viewpoint, 3).tolist()
        return f"PointCloud(n={len(self)}, normals={self.has_normals}, viewpoint={vp})"

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def from_numpy(
        cls,
        points: ArrayLike,
        normals: ArrayLike | None = None,
        viewpoint: ArrayLike | None = None,
    ) -> PointCloud:
        """Same as the constructor; named for symmetry with the other ``from_*`` builders."""
        return cls(points, normals=normals, viewpoint=viewpoint)

    # -- operations -------------------------------------------------------------------------------
    def select(self, index: ArrayLike) -> PointCloud:
        """Sub-cloud of the rows in ``index`` (a boolean mask (N,) or integer indices)."""
        try:
            idx = np.asarray(index)
            pts, normals = self._points[idx], None if self._normals is None else self._normals[idx]
        except (IndexError, TypeError, ValueError, OverflowError) as exc:
            raise ValidationError(f"select() takes a mask (N,) or row indices: {exc}") from exc
        return PointCloud(pts, normals=normals, viewpoint=self._viewpoint)

    def transformed(self, pose: ArrayLike) -> PointCloud:
        """The cloud moved by a rigid transform ``pose`` (4, 4): points, normals and viewpoint."""
        T = se3.validate_pose(pose)
        if T.shape != (4, 4):
            raise ShapeError(f"transformed() takes one (4, 4) pose, actual shape = {T.shape}")
        pts = se3.apply(T, self._points, check=False)
        normals = None if self._normals is None else se3.rotate(T, self._normals, check=False)
        vp = (
            None if self._viewpoint is None else se3.apply(T, self._viewpoint[None], check=False)[0]
        )
        return PointCloud(pts, normals=normals, viewpoint=vp)

    def require(self, n_min: int, what: str) -> None:
        """Raise :class:`CloudError` unless the cloud holds at least ``n_min`` points."""
        if isinstance(n_min, bool) or not isinstance(n_min, int | np.integer):
            raise ValidationError(f"require() takes a number of points, got {n_min!r}")
        if len(self) < n_min:
            raise CloudError(
                f"{what} needs at least {n_min} points, the cloud has {len(self)}; "
                "capture a closer or denser view, or check the segmentation"
            )

    # -- depth images -----------------------------------------------------------------------------
    @classmethod
    def from_depth(
        cls,
        depth: ArrayLike,
        intrinsics: Intrinsics,
        extrinsics: ArrayLike | None = None,
        depth_scale: float | None = None,
        max_depth: float | None = None,
        *,
        mask: ArrayLike | None = None,
    ) -> PointCloud:
        """Back-project a depth image to a world-frame cloud seen from the camera origin.

        Parameters
        ----------
        depth : (H, W) array_like
            z depth in the camera frame (OpenCV: +z forward, +x right, +y down). Pixels that are 0,
            negative, NaN or inf carry no reading and are dropped.
        intrinsics : Intrinsics
            Must match the image size.
        extrinsics : (4, 4) array_like, optional
            Camera-to-world pose; the identity (a cloud in the camera frame) by default.
        depth_scale : float, optional
            Metres = raw / depth_scale. Required for integer images (1000 for the millimetre images
            of Kinect and RealSense drivers); 1 for float images in metres.
        max_depth : float, optional
            Drop readings farther than this (m, after scaling).
        mask : (H, W) bool array_like, optional
            Keep only these pixels, e.g. ``ids == k`` of a segmentation image.

        Returns
        -------
        PointCloud
            Points in row-major pixel order, ``viewpoint`` = camera origin, no normals.

        Raises
        ------
        ShapeError
            The image or the mask does not match the intrinsics.
        ValidationError
            An integer image without ``depth_scale``, or a non-positive scale / max depth.
        CloudError
            No valid pixel.
        """
        if not isinstance(intrinsics, Intrinsics):
            raise ValidationError(
                "intrinsics must be a gxprob.geometry.camera.Intrinsics, got "
                f"{type(intrinsics).__name__}"
            )
        try:
            d = np.asarray(depth)
        except ValueError as exc:  # ragged nested lists
            raise ShapeError(f"the depth image must be an (H, W) array: {exc}") from exc
        if d.shape != intrinsics.shape or d.dtype == bool or not np.issubdtype(d.dtype, np.number):
            raise ShapeError(
                f"expected a numeric depth image of shape {intrinsics.shape} (H, W) for these "
                f"intrinsics, actual shape = {d.shape}, dtype = {d.dtype}"
            )
        if depth_scale is None:
            if np.issubdtype(d.dtype, np.integer):
                raise ValidationError(
                    f"an integer depth image ({d.dtype}) needs depth_scale (metres = raw / "
                    "depth_scale): 1000 for millimetres, as Kinect and RealSense drivers write them"
                )
            depth_scale = 1.0
        depth_scale = _positive_number(depth_scale, "depth_scale")
        if max_depth is not None:
            max_depth = _positive_number(max_depth, "max_depth (m)")
        T = np.eye(4) if extrinsics is None else se3.validate_pose(extrinsics)
        if T.shape != (4, 4):
            raise ShapeError(f"extrinsics must be one (4, 4) pose, actual shape = {T.shape}")
        with np.errstate(invalid="ignore", over="ignore"):  # overflowing depths are not finite
            z_img = d.astype(np.float64) / float(depth_scale)
            valid = np.isfinite(z_img) & (z_img > 0.0)
            if max_depth is not None:
                valid &= z_img <= max_depth
        if mask is not None:
            valid &= bool_image(mask, d.shape)
        v, u = np.nonzero(valid)
        if v.size == 0:
            raise CloudError(
                "the depth image has no valid pixel (all 0, NaN, inf, beyond max_depth or masked "
                "out); check depth_scale, the camera pose and that the object is in view"
            )
        z = z_img[v, u]
        pts = np.stack(
            [(u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z],
            axis=1,
        )
        return cls(se3.apply(T, pts, check=False), viewpoint=T[:3, 3])

    # -- normals and down-sampling ----------------------------------------------------------------
    def estimate_normals(
        self,
        radius: float | None = None,
        max_nn: int = 30,
        *,
        orient: str = "viewpoint",
        viewpoint: ArrayLike | None = None,
    ) -> PointCloud:
        """Estimate unit normals by local PCA (open3d) and orient them.

        Voxelise large clouds first (:meth:`voxel_down_sample`, 3 mm): the cost grows with N.

        Parameters
        ----------
        radius : float, optional
            Neighbourhood radius (m) of open3d's hybrid KD-tree search (at most ``max_nn``
            neighbours within ``radius``). By default the ``max_nn`` nearest neighbours, which
            adapts to the point density.
        max_nn : int
            Largest number of neighbours (at least 3).
        orient : {"viewpoint", "outward"}
            ``"viewpoint"``: each normal points towards the sensor, as a surface seen by a camera
            does. ``"outward"``: away from the centroid, for complete clouds of convex-ish objects.
        viewpoint : (3,) array_like, optional
            Sensor position overriding ``self.viewpoint`` (and stored in the result).

        Returns
        -------
        PointCloud
            Same points, new normals.

        Raises
        ------
        CloudError
            Fewer than 3 points, or ``orient="viewpoint"`` with no viewpoint known.
        """
        if not isinstance(orient, str) or orient not in ("viewpoint", "outward"):
            raise ValidationError(f"orient must be 'viewpoint' or 'outward', got {orient!r}")
        if isinstance(max_nn, bool) or not isinstance(max_nn, int | np.integer) or max_nn < 3:
            raise ValidationError(f"max_nn must be an integer >= 3, got {max_nn!r}")
        if radius is not None:
            radius = _positive_number(radius, "radius (m)")
        vp = self._viewpoint if viewpoint is None else _as_viewpoint(viewpoint)
        if orient == "viewpoint" and vp is None:
            raise CloudError(
                "cannot orient normals towards an unknown viewpoint: pass viewpoint=<sensor "
                "position>, build the cloud with one (from_depth sets it), or use orient='outward'"
            )
        self.require(3, "normal estimation")
        o3d = _lazy.open3d()
        pcd, nn = self.to_open3d(), int(min(max_nn, len(self)))  # more neighbours than points: slow
        if radius is None:
            param = o3d.geometry.KDTreeSearchParamKNN(knn=nn)
        else:
            param = o3d.geometry.KDTreeSearchParamHybrid(radius=float(radius), max_nn=nn)
        pcd.estimate_normals(search_param=param)
        n = np.asarray(pcd.normals).copy()
        ref = (
            vp - self._points if orient == "viewpoint" else self._points - self._points.mean(axis=0)
        )
        n[np.einsum("ij,ij->i", n, ref) < 0.0] *= -1.0
        if np.any(np.linalg.norm(n, axis=1) < 0.5):
            raise DegenerateGeometryError(
                "normal estimation failed on coincident points; voxelise first"
            )
        return PointCloud(self._points, normals=n, viewpoint=vp)

    def voxel_down_sample(self, voxel_size: float) -> PointCloud:
        """One point per occupied voxel: the mean of its points (open3d), normals averaged.

        Averaged normals are renormalised; where they cancel out (opposite normals in one voxel) the
        normal of the original point nearest to the voxel mean is kept. The viewpoint is kept.

        Parameters
        ----------
        voxel_size : float
            Edge of the voxel grid (m).
        """
        voxel_size = _positive_number(voxel_size, "voxel_size (m)")
        if len(self) == 0:
            return self
        try:
            down = self.to_open3d().voxel_down_sample(voxel_size)
        except RuntimeError as exc:
            raise ValidationError(
                f"voxel_size {voxel_size} is too small for a cloud of this extent ({exc}); "
                "use a larger one"
            ) from exc
        pts = np.asarray(down.points)
        if self._normals is None:
            return PointCloud(pts, viewpoint=self._viewpoint)
        n = np.asarray(down.normals).copy()
        norm = np.linalg.norm(n, axis=1)
        bad = norm < 1e-6
        if np.any(bad):
            from scipy.spatial import cKDTree

            _, nearest = cKDTree(self._points).query(pts[bad])
            n[bad] = self._normals[nearest]
            norm[bad] = 1.0
        return PointCloud(pts, normals=n / norm[:, None], viewpoint=self._viewpoint)

    # -- open3d -----------------------------------------------------------------------------------
    def to_open3d(self) -> object:
        """An ``open3d.geometry.PointCloud`` with the points and (if any) the normals."""
        o3d = _lazy.open3d()
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self._points.copy()))
        if self._normals is not None:
            pcd.normals = o3d.utility.Vector3dVector(self._normals.copy())
        return pcd

    @classmethod
    def from_open3d(cls, pcd: object, viewpoint: ArrayLike | None = None) -> PointCloud:
        """Build from an ``open3d.geometry.PointCloud`` (points, and normals when it has them)."""
        o3d = _lazy.open3d()
        if not isinstance(pcd, o3d.geometry.PointCloud):
            raise ValidationError(
                f"expected an open3d.geometry.PointCloud, got {type(pcd).__name__}"
            )
        normals = np.asarray(pcd.normals) if pcd.has_normals() else None
        return cls(np.asarray(pcd.points), normals=normals, viewpoint=viewpoint)

    # -- bytes and files --------------------------------------------------------------------------
    def to_bytes(self) -> bytes:
        """Compact bytes for the knowledge base: npz of float32 points and normals, viewpoint."""
        arrays: dict[str, np.ndarray] = {"points": self._points.astype(np.float32)}
        if self._normals is not None:
            arrays["normals"] = self._normals.astype(np.float32)
        if self._viewpoint is not None:
            arrays["viewpoint"] = self._viewpoint.copy()
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> PointCloud:
        """Inverse of :meth:`to_bytes`; corrupt or foreign bytes raise :class:`FileFormatError`."""
        from gxprob.geometry.cloud_io import cloud_from_npz

        return cloud_from_npz(data, "the stored cloud")

    @classmethod
    def from_file(
        cls, path: str | os.PathLike[str], viewpoint: ArrayLike | None = None
    ) -> PointCloud:
        """Read a cloud from ``.ply``, ``.pcd``, ``.xyz`` (open3d) or ``.npz`` (:meth:`to_file`).

        Normals are read when the file has them. The viewpoint comes from ``viewpoint`` if given,
        else from the file when it records one (npz; PLY written by :meth:`to_file`; a PCD whose
        VIEWPOINT is not the default ``0 0 0 1 0 0 0``). Rows with NaN or inf (organised PCDs mark
        missing pixels so) are dropped.

        Raises
        ------
        FileFormatError
            Missing file, unknown extension, a truncated or malformed file, or no points in it.
        """
        from gxprob.geometry.cloud_io import read_cloud

        return read_cloud(path, viewpoint)

    @classmethod
    def from_rosbag(
        cls, path: str | os.PathLike[str], topic: str, *, index: int | None = None,
        time: float | None = None, target_frame: str | None = None,
        viewpoint: ArrayLike | str | None = "frame_origin",
    ) -> PointCloud:  # fmt: skip
        """One ``sensor_msgs/PointCloud2`` of a ROS 1 (.bag) or ROS 2 (folder, .mcap, .db3) bag: by
        ``index`` (default 0) or ``time`` (s from the bag's start, nearest), moved into
        ``target_frame`` by the bag's ``/tf_static``; ``viewpoint`` the origin of the cloud's frame
        by default. See :func:`gxprob.geometry.ros.read_rosbag_cloud`."""
        from gxprob.geometry.ros import read_rosbag_cloud

        return read_rosbag_cloud(path, topic, index=index, time=time, target_frame=target_frame,
                                 viewpoint=viewpoint)  # fmt: skip

    @classmethod
    def from_depth_file(
        cls, depth: str | os.PathLike[str], intrinsics: str | os.PathLike[str], *,
        depth_scale: float | None = None, extrinsics: ArrayLike | None = None,
        max_depth: float | None = None,
    ) -> PointCloud:  # fmt: skip
        """A 16-bit PNG depth image with a RealSense / Azure Kinect / open3d / ROS intrinsics file
        (JSON or YAML), through :meth:`from_depth`; see
        :func:`gxprob.geometry.depth_io.read_depth_cloud`."""
        from gxprob.geometry.depth_io import read_depth_cloud

        return read_depth_cloud(depth, intrinsics, depth_scale=depth_scale, extrinsics=extrinsics,
                                max_depth=max_depth)  # fmt: skip

    def to_file(self, path: str | os.PathLike[str], *, ascii: bool = False) -> Path:
        """Write ``.ply`` / ``.pcd`` (points, normals, viewpoint), ``.xyz`` (points) or ``.npz``.

        PLY and PCD are binary unless ``ascii``: ASCII PLY keeps 6 significant digits, PCD stores
        float32 either way, NPZ float32 (like :meth:`to_bytes`). The file is written to a temporary
        name and moved into place, so a failed write leaves no partial file.

        Returns
        -------
        pathlib.Path
        """
        from gxprob.geometry.cloud_io import write_cloud

        return write_cloud(self, path, ascii=ascii)


def _as_viewpoint(viewpoint: ArrayLike) -> FloatArray:
    try:
        v = np.asarray(viewpoint, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"viewpoint must be a finite (3,) vector, got {viewpoint!r}") from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ShapeError(f"viewpoint must be a finite (3,) vector, got {np.shape(viewpoint)}")
    return v


def _positive_number(value: object, name: str) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        x = float("nan")  # refused below
    if not (np.isfinite(x) and x > 0.0):
        raise ValidationError(f"{name} must be a positive number, got {value!r}")
    return x
