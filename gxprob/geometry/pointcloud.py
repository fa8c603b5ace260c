"""PointCloud: points (N, 3), optional normals (N, 3) and the viewpoint they were seen from.

Besides the core container: reading and writing PLY / PCD / XYZ (through open3d) and NPZ files,
back-projection of depth images, normal estimation oriented towards the viewpoint, voxel
down-sampling, conversion to and from open3d, and a compact byte form for the knowledge base.
"""

from __future__ import annotations

import io
import logging
import os
import zipfile
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob import _lazy
from gxprob.errors import (
    CloudError,
    DegenerateGeometryError,
    FileFormatError,
    GxprobError,
    ShapeError,
    ValidationError,
)
from gxprob.geometry import se3
from gxprob.geometry.camera import Intrinsics

__all__ = ["PointCloud"]

FloatArray = NDArray[np.float64]
logger = logging.getLogger(__name__)


def _as_points(x: ArrayLike, name: str) -> FloatArray:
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
            v = np.asarray(viewpoint, dtype=np.float64).reshape(-1)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ShapeError(
                    f"viewpoint must be a finite (3,) vector, got {np.shape(viewpoint)}"
                )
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
        idx = np.asarray(index)
        normals = None if self._normals is None else self._normals[idx]
        return PointCloud(self._points[idx], normals=normals, viewpoint=self._viewpoint)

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
        d = np.asarray(depth)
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
            raise ShapeError(
                f"extrinsics must be one (4, 4) camera-to-world pose, actual shape = {T.shape}"
            )
        z_img = d.astype(np.float64) / float(depth_scale)
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(z_img) & (z_img > 0.0)
            if max_depth is not None:
                valid &= z_img <= max_depth
        if mask is not None:
            m = np.asarray(mask)
            if m.shape != d.shape or m.dtype != bool:
                raise ShapeError(f"mask must be a boolean {d.shape} image, got {m.dtype} {m.shape}")
            valid &= m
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
        if orient not in ("viewpoint", "outward"):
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
        pcd = self.to_open3d()
        if radius is None:
            param = o3d.geometry.KDTreeSearchParamKNN(knn=int(max_nn))
        else:
            param = o3d.geometry.KDTreeSearchParamHybrid(radius=float(radius), max_nn=int(max_nn))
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
        return _from_npz(data, "the stored cloud")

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
        p = Path(path)
        ext = _check_extension(p)
        if not p.is_file():
            raise FileFormatError(f"{p}: no such file; check the path")
        data = p.read_bytes()
        if not data:
            raise FileFormatError(f"{p}: the file is empty; write the cloud again")
        if ext == ".npz":
            cloud = _from_npz(data, str(p))
            return (
                cloud if viewpoint is None else PointCloud(cloud.points, cloud.normals, viewpoint)
            )
        expected, stored_vp = _HEADER_CHECKS[ext](data, p)
        o3d = _lazy.open3d()
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            pcd = o3d.io.read_point_cloud(str(p), format=ext[1:])
        pts = np.asarray(pcd.points)
        if len(pts) != expected or expected == 0:
            raise FileFormatError(
                f"{p}: read {len(pts)} points but the file declares {expected}; it is truncated, "
                f"malformed or holds no points: export it again as {ext}"
            )
        normals = np.asarray(pcd.normals) if pcd.has_normals() else None
        finite = np.isfinite(pts).all(axis=1)
        if normals is not None and (
            not np.isfinite(normals[finite]).all()
            or np.any(np.linalg.norm(normals[finite], axis=1) < 1e-9)
        ):
            logger.warning("%s: some normals are zero or not finite; normals dropped", p)
            normals = None
        if not finite.all():
            logger.info("%s: dropped %d points with NaN or inf", p, int((~finite).sum()))
            pts = pts[finite]
            normals = None if normals is None else normals[finite]
            if len(pts) == 0:
                raise FileFormatError(f"{p}: no finite point in the file")
        return cls(pts, normals=normals, viewpoint=stored_vp if viewpoint is None else viewpoint)

    def to_file(self, path: str | os.PathLike[str], *, ascii: bool = False) -> Path:
        """Write ``.ply`` / ``.pcd`` (points, normals, viewpoint), ``.xyz`` (points) or ``.npz``.

        PLY and PCD are binary unless ``ascii``: ASCII PLY keeps 6 significant digits, PCD stores
        float32 either way, NPZ float32 (like :meth:`to_bytes`). The file is written to a temporary
        name and moved into place, so a failed write leaves no partial file.

        Returns
        -------
        pathlib.Path
        """
        p = Path(path)
        ext = _check_extension(p)
        if not p.parent.is_dir():
            raise FileFormatError(f"{p}: the folder {p.parent} does not exist; create it first")
        if len(self) == 0:
            raise CloudError(
                f"refusing to write an empty cloud to {p}: there is nothing to read back"
            )
        tmp = p.with_name(f".{p.stem}.{os.getpid()}.tmp{ext}")
        try:
            if ext == ".npz":
                tmp.write_bytes(self.to_bytes())
            else:
                o3d = _lazy.open3d()
                with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
                    ok = o3d.io.write_point_cloud(
                        str(tmp), self.to_open3d(), write_ascii=bool(ascii)
                    )
                if not ok:
                    raise FileFormatError(
                        f"{p}: open3d could not write the file; check permissions"
                    )
                if ext == ".xyz" and self._normals is not None:
                    logger.info("%s: .xyz holds points only; normals not written", p)
                if self._viewpoint is not None and ext in (".ply", ".pcd"):
                    tmp.write_bytes(_with_viewpoint(tmp.read_bytes(), ext, self._viewpoint))
            os.replace(tmp, p)
        finally:
            tmp.unlink(missing_ok=True)
        return p


def _as_viewpoint(viewpoint: ArrayLike) -> FloatArray:
    v = np.asarray(viewpoint, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ShapeError(f"viewpoint must be a finite (3,) vector, got {np.shape(viewpoint)}")
    return v


def _positive_number(value: object, name: str) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} must be a positive number, got {value!r}") from exc
    if not (np.isfinite(x) and x > 0.0):
        raise ValidationError(f"{name} must be a positive number, got {value!r}")
    return x


# -- file helpers ---------------------------------------------------------------------------------
_EXTENSIONS = (".npz", ".pcd", ".ply", ".xyz")
_PLY_SIZES = {
    **dict.fromkeys(("char", "uchar", "int8", "uint8"), 1),
    **dict.fromkeys(("short", "ushort", "int16", "uint16"), 2),
    **dict.fromkeys(("int", "uint", "float", "int32", "uint32", "float32"), 4),
    **dict.fromkeys(("double", "float64"), 8),
}
_VP_COMMENT = b"comment gxprob viewpoint"


def _check_extension(p: Path) -> str:
    ext = p.suffix.lower()
    if ext not in _EXTENSIONS:
        raise FileFormatError(
            f"{p}: unknown point-cloud extension {ext or '(none)'!r}; use one of "
            f"{', '.join(_EXTENSIONS)} (convert other formats with open3d or PCL first)"
        )
    return ext


def _from_npz(data: bytes, source: str) -> PointCloud:
    if not isinstance(data, bytes | bytearray | memoryview):
        raise FileFormatError(f"{source}: expected bytes, got {type(data).__name__}")
    try:
        with np.load(io.BytesIO(bytes(data)), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise FileFormatError(
            f"{source} is not a valid point-cloud npz ({exc}); it is corrupt or not written by "
            "PointCloud.to_bytes / to_file"
        ) from exc
    if "points" not in arrays or set(arrays) - {"points", "normals", "viewpoint"}:
        raise FileFormatError(
            f"{source}: expected arrays 'points' (and optionally 'normals', 'viewpoint'), got "
            f"{sorted(arrays)}; it was not written by PointCloud.to_bytes / to_file"
        )
    try:
        return PointCloud(arrays["points"], arrays.get("normals"), arrays.get("viewpoint"))
    except GxprobError as exc:
        raise FileFormatError(f"{source} holds an invalid cloud: {exc}") from exc


def _header_lines(data: bytes, end_token: bytes, p: Path, kind: str) -> tuple[list[list[str]], int]:
    """Tokenised header lines up to and including the line starting with ``end_token``."""
    lines: list[list[str]] = []
    pos = 0
    while True:
        nl = data.find(b"\n", pos)
        if nl < 0 or len(lines) > 1000:
            raise FileFormatError(
                f"{p}: the {kind} header never ends; the file is truncated or not {kind}"
            )
        tokens = data[pos:nl].decode("latin-1").split()
        pos = nl + 1
        lines.append(tokens)
        if tokens and tokens[0].encode() == end_token:
            return lines, pos


def _check_ply(data: bytes, p: Path) -> tuple[int, FloatArray | None]:
    """Validate a PLY header against the file size; return the vertex count and the viewpoint."""
    if not data.startswith(b"ply"):
        raise FileFormatError(
            f"{p}: not a PLY file (it does not start with 'ply'); check the extension"
        )
    lines, body = _header_lines(data, b"end_header", p, "PLY")
    fmt, vp = "", None
    elements: list[
        tuple[str, int, list[str | None]]
    ] = []  # name, count, property types (None: list)
    try:
        for t in lines:
            if t[:1] == ["format"]:
                fmt = t[1]
            elif t[:1] == ["element"]:
                elements.append((t[1], int(t[2]), []))
            elif t[:1] == ["property"]:
                elements[-1][2].append(None if t[1] == "list" else t[1])
            elif " ".join(t).encode().startswith(_VP_COMMENT):
                vp = np.array([float(x) for x in t[3:6]])
        sizes = [
            [None if ty is None else _PLY_SIZES[ty] for ty in props] for _, _, props in elements
        ]
        i_vertex = [name for name, _, _ in elements].index("vertex")
    except (IndexError, ValueError, KeyError) as exc:
        raise FileFormatError(
            f"{p}: malformed PLY header ({exc!r}); export the file again"
        ) from exc
    n_vertex = elements[i_vertex][1]
    before = elements[: i_vertex + 1]
    if fmt.startswith("binary") and all(None not in s for s in sizes[: i_vertex + 1]):
        needed = sum(count * sum(s) for (_, count, _), s in zip(before, sizes, strict=False))
        if len(data) - body < needed:
            raise FileFormatError(
                f"{p}: truncated PLY: the header declares {n_vertex} vertices ({needed} bytes) but "
                f"only {len(data) - body} bytes follow; export the file again"
            )
    elif fmt == "ascii":
        n_rows = sum(count for _, count, _ in before)
        _check_ascii_rows(data[body:], n_rows, len(elements[i_vertex][2]), p, "PLY")
    elif not fmt.startswith("binary"):
        raise FileFormatError(f"{p}: unknown PLY format {fmt!r}")
    return n_vertex, vp


def _check_pcd(data: bytes, p: Path) -> tuple[int, FloatArray | None]:
    """Validate a PCD header; return the declared point count and the viewpoint (if not default)."""
    lines, body = _header_lines(data, b"DATA", p, "PCD")
    fields = {t[0]: t[1:] for t in lines if t and not t[0].startswith("#")}
    try:
        n = int(fields["POINTS"][0])
        vpf = [float(x) for x in fields.get("VIEWPOINT", ["0", "0", "0", "1", "0", "0", "0"])]
        counts = [int(c) for c in fields.get("COUNT", ["1"] * len(fields["FIELDS"]))]
        row_bytes = sum(int(z) * c for z, c in zip(fields["SIZE"], counts, strict=True))
        kind = fields["DATA"][0]
    except (KeyError, IndexError, ValueError) as exc:
        raise FileFormatError(f"{p}: malformed PCD header ({exc!r}); it is not a PCD file") from exc
    if kind == "ascii":
        _check_ascii_rows(data[body:], n, sum(counts), p, "PCD")
    elif kind == "binary" and len(data) - body < n * row_bytes:
        raise FileFormatError(
            f"{p}: truncated PCD: the header declares {n} points ({n * row_bytes} bytes) but only "
            f"{len(data) - body} bytes follow; export the file again"
        )
    vp = np.array(vpf[:3]) if vpf != [0, 0, 0, 1, 0, 0, 0] else None
    return n, vp


def _check_ascii_rows(body: bytes, n_rows: int, n_tokens: int, p: Path, kind: str) -> None:
    """The ``n_rows``-th data row of an ASCII file exists and holds ``n_tokens`` values."""
    rows = body.split(b"\n", n_rows)
    if n_rows and (len(rows) < n_rows or len(rows[n_rows - 1].split()) < n_tokens):
        raise FileFormatError(
            f"{p}: truncated ASCII {kind}: fewer than {n_rows} complete rows; export it again"
        )


def _check_xyz(data: bytes, p: Path) -> tuple[int, None]:
    """Count the non-blank lines of an XYZ file: open3d must read one point from each."""
    del p
    return sum(1 for line in data.splitlines() if line.strip()), None


_HEADER_CHECKS = {".ply": _check_ply, ".pcd": _check_pcd, ".xyz": _check_xyz}


def _with_viewpoint(data: bytes, ext: str, vp: FloatArray) -> bytes:
    """Record the viewpoint in a PLY comment or the PCD VIEWPOINT line written by open3d."""
    xyz = " ".join(repr(float(x)) for x in vp).encode()
    if ext == ".ply":
        end = data.index(b"end_header")
        return data[:end] + _VP_COMMENT + b" " + xyz + b"\n" + data[end:]
    start = data.index(b"VIEWPOINT")
    stop = data.index(b"\n", start)
    return data[:start] + b"VIEWPOINT " + xyz + b" 1 0 0 0" + data[stop:]
