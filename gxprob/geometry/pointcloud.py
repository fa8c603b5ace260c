"""PointCloud: points (N, 3), optional normals (N, 3) and the viewpoint they were seen from."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import CloudError, ShapeError
from gxprob.geometry import se3

__all__ = ["PointCloud"]

FloatArray = NDArray[np.float64]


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
            f"{name} has {bad} rows with NaN or inf; drop invalid depth pixels before building a cloud "
            "(PointCloud.from_depth does this)"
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
                    f"normals must match points: got {n.shape[0]} normals for {self._points.shape[0]} points"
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
                raise ShapeError(f"viewpoint must be a finite (3,) vector, got {np.shape(viewpoint)}")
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
        vp = None if self._viewpoint is None else se3.apply(T, self._viewpoint[None], check=False)[0]
        return PointCloud(pts, normals=normals, viewpoint=vp)

    def require(self, n_min: int, what: str) -> None:
        """Raise :class:`CloudError` unless the cloud holds at least ``n_min`` points."""
        if len(self) < n_min:
            raise CloudError(
                f"{what} needs at least {n_min} points, the cloud has {len(self)}; "
                "capture a closer or denser view, or check the segmentation"
            )
