"""The object frame: a robust oriented box of a (partial) cloud, and g(x, O) (Hjelm et al. 2014, IV-B).

:meth:`ObjectFrame.from_cloud` computes, with ``q = tol.extent_quantile``:

1. **Density equalisation.** The points are averaged per voxel (side ``_VOXEL_FRACTION`` of the
   extent, grid laid in the cloud's own PCA frame so that it moves with the cloud). Every later
   step then weighs surface by area rather than by pixel count: a face seen at a grazing angle,
   which a depth camera samples sparsely, counts as much as a frontal face of the same size.
2. **Outlier trimming.** Along provisional PCA axes the robust box ``[q, 1 - q]`` is inflated on
   all sides by ``_TRIM_MARGIN`` times its largest side; voxels outside are dropped. This runs
   twice (the second time on the axes of the trimmed cloud). Far outliers (flying pixels,
   segmentation leaks) go; sparse parts of the surface stay, because the margin is isotropic and
   scaled by the largest side.
3. **PCA** of the inliers (numpy SVD): centroid (their mean) and axes.
4. **Box refinement** (``refine=True``, the default). The axes are rotated to minimise the sum of
   the robust extents ``a + b + c`` (the smallest-perimeter robust box), by coordinate descent over
   plane rotations from the PCA axes; each rotation must shrink the perimeter by
   ``_TURN_PENALTY`` per radian, which keeps PCA wherever the perimeter is flat (round shapes).
   Why: on a partial view PCA tilts towards the diagonal of the visible faces. A box seen from
   30-50 degrees above gets a main axis 20-30 degrees off vertical and b / a off by 0.2; the
   refined box follows the faces (under a degree in our ray-cast Kinect views).
   ``refine=False`` gives the paper's plain PCA axes.
5. **Extents** a >= b >= c: along each axis the spread between the ``q`` and ``1 - q`` quantiles
   of the inliers' projections; the axes are sorted by extent, so the main axis is the longest.
6. **Orientation.** The main axis points along ``up`` when ``|main . up| > tol.upright_cos``
   (``upright=True``); otherwise towards the positive third moment (skewness) of the projections
   on it, a rule that moves with the cloud. The second axis follows the same skewness rule and the
   third is ``main x second`` (right-handed). For a symmetric object noise decides the skewness,
   so the signs of non-upright axes are then arbitrary; attributes do not depend on them, and
   neither do the fractions of upright objects.

Limitations: the main axis of a near-cubic object (or a can about as tall as it is wide) is
ambiguous and may change from view to view; a part of the surface that holds fewer than ``q`` of
the voxels at an end (a thin spout, a face seen so obliquely that few pixels return) does not count
towards the extents, so sub-sampling such a view to a quarter can move b / a or c / a by up to 0.05.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.constants import tol
from gxprob.errors import DegenerateGeometryError, ShapeError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.pointcloud import PointCloud

__all__ = ["ObjectFrame"]

FloatArray = NDArray[np.float64]

_TRIM_MARGIN = 0.5
"""Points beyond the robust box by more than this fraction of its largest side are outliers."""

_VOXEL_FRACTION = 0.02
"""Side of the voxels that even out the sampling density, as a fraction of the largest extent."""

_TURN_PENALTY = 0.02
"""Relative perimeter reduction per radian that a refinement rotation must achieve to be taken."""

_REFINE_POINTS = 1024
"""The box refinement searches on a random subsample of at most this many inliers."""

_REFINE_SCHEDULE: tuple[tuple[float, int], ...] = (
    (np.pi / 4, 19),
    (np.pi / 4, 19),
    (np.deg2rad(5.0), 11),
    (np.deg2rad(1.0), 11),
    (np.deg2rad(0.2), 9),
)
"""Coordinate-descent rounds of the box refinement: (half-span of the angles tried, how many).

A plane rotation of +-45 degrees covers every box orientation (extents are symmetric under 90
degrees), so the first rounds are exhaustive at 5 degree steps; the last resolves 0.05 degree.
"""

_PLANES = ((0, 1), (0, 2), (1, 2))
_KEYS = ("axes", "centroid", "extents", "lower", "upper", "upright")


def _robust_extent(x: FloatArray, q: float) -> tuple[FloatArray, FloatArray]:
    """Low and high ``q`` quantiles of ``x`` (N, ...) along axis 0, by linear interpolation."""
    lo, hi = np.quantile(x, [q, 1.0 - q], axis=0)
    return lo, hi


def _fast_spread(x: FloatArray, k_lo: int, k_hi: int) -> FloatArray:
    """Order-statistic spread ``x[:, k_hi] - x[:, k_lo]`` along the last axis (K, n) -> (K,)."""
    part = np.partition(x, (k_lo, k_hi), axis=1)
    return part[:, k_hi] - part[:, k_lo]


def _pca_axes(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Mean (3,) and principal axes (3, 3) as columns, by decreasing variance."""
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    return centroid, vt.T


def _uniform_points(points: FloatArray, q: float) -> FloatArray:
    """Means (V, 3) of the points in each occupied voxel (side ``_VOXEL_FRACTION`` x extent).

    The grid is laid in the PCA frame of the points (axes signed by skewness), anchored at their
    mean, so it moves with the cloud. Each voxel then weighs by surface area, not by pixel count:
    a face seen at a grazing angle counts as much as a frontal one of the same size, and a denser
    or sparser capture of the same surface gives nearly the same voxels. Clouds that would keep
    fewer than ``tol.min_frame_points`` voxels are returned unchanged.
    """
    centroid, axes = _pca_axes(points)
    coords = (points - centroid) @ axes
    coords = coords * np.array([_skew_sign(coords[:, k]) for k in range(3)])
    lo, hi = _robust_extent(coords, q)
    side = _VOXEL_FRACTION * float(np.max(hi - lo))
    if side <= tol.zero:
        return points
    cell = np.floor(coords / side).astype(np.int64)
    cell -= cell.min(axis=0)
    dims = cell.max(axis=0) + 1
    if float(np.prod(dims.astype(np.float64))) < 2.0**62:
        key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
        _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    else:  # points kilometres apart: the packed key would overflow int64
        _, inverse, counts = np.unique(cell, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    if len(counts) < tol.min_frame_points:
        return points
    sums = np.stack([np.bincount(inverse, weights=points[:, k]) for k in range(3)], axis=1)
    return sums / counts[:, None]


def _trim(points: FloatArray, q: float) -> FloatArray:
    """Boolean mask (N,) of the points inside the inflated robust box of the PCA axes."""
    centroid, axes = _pca_axes(points)
    coords = (points - centroid) @ axes
    lo, hi = _robust_extent(coords, q)
    margin = _TRIM_MARGIN * float(np.max(hi - lo))
    return np.all((coords >= lo - margin) & (coords <= hi + margin), axis=1)


def _refine_axes(coords: FloatArray, q: float) -> FloatArray:
    """Rotation (3, 3) minimising the sum of robust extents of ``coords @ R`` (coordinate descent).

    Each step rotates one coordinate plane by the best of a fan of angles, evaluated at once:
    ``coords`` (n, 3) -> two (n, K) projections -> K perimeters by partial sorts.
    """
    n = coords.shape[0]
    k_lo = int(np.floor(q * (n - 1)))
    k_hi = int(np.ceil((1.0 - q) * (n - 1)))
    R = np.eye(3)
    y = coords.copy()
    for half_span, count in _REFINE_SCHEDULE:
        angles = np.linspace(-half_span, half_span, count)
        c, s = np.cos(angles), np.sin(angles)
        for i, j in _PLANES:
            u = c[:, None] * y[None, :, i] + s[:, None] * y[None, :, j]
            v = c[:, None] * y[None, :, j] - s[:, None] * y[None, :, i]
            cost = _fast_spread(u, k_lo, k_hi) + _fast_spread(v, k_lo, k_hi)
            # A rotation must pay for itself: the penalty keeps PCA on round shapes (ellipsoids,
            # cylinders about their axis), where the perimeter is flat and quantile noise drifts.
            best = int(np.argmin(cost * (1.0 + _TURN_PENALTY * np.abs(angles))))
            G = np.eye(3)
            G[i, i], G[j, i], G[i, j], G[j, j] = c[best], s[best], -s[best], c[best]
            R = R @ G
            y = y @ G
    return R


def _check_not_degenerate(extents: FloatArray) -> None:
    """Raise DegenerateGeometryError when b or c of sorted ``extents`` (3,) is negligible."""
    a = float(extents[0])
    limit = tol.degenerate_ratio * a
    if a > tol.zero and extents[1] >= limit and extents[2] >= limit:
        return
    kind = "collinear" if a <= tol.zero or extents[1] < limit else "planar"
    raise DegenerateGeometryError(
        f"the cloud is {kind} (robust extents {np.round(extents, 6).tolist()} m, ratio limit "
        f"{tol.degenerate_ratio}): no object frame exists. Check the segmentation (a lone line or "
        "plane of points is not an object), or capture a view that shows the object's depth; the "
        "attributes need a 3-D cloud"
    )


def _skew_sign(d: FloatArray) -> float:
    """+1 when the third moment of ``d`` (N,) is non-negative, else -1."""
    return 1.0 if float(np.sum(d * d * d)) >= 0.0 else -1.0


def _as_vector(x: ArrayLike, name: str) -> FloatArray:
    try:
        v = np.asarray(x, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric (3,) vector, got {type(x).__name__}") from exc
    if v.shape != (3,):
        raise ShapeError(f"{name} must be a (3,) vector, actual shape = {np.shape(x)}")
    if not np.all(np.isfinite(v)):
        raise ValidationError(f"{name} must be finite, got {v.tolist()}")
    return v


@dataclass(frozen=True, eq=False)
class ObjectFrame:
    """The object frame O of a (partial) cloud: centroid, axes, extents and the main-axis ends.

    Attributes
    ----------
    centroid : (3,) float64
        Mean of the inlier points (m); the origin of the frame.
    axes : (3, 3) float64
        Columns [main, second, third]: a right-handed rotation (object-to-world).
    extents : (3,) float64
        Robust lengths a >= b >= c of the cloud along the axes (m).
    lower, upper : float
        Signed offsets (m) along the main axis from the centroid to the object's ends (the robust
        quantiles); ``upper - lower == extents[0]``. For an upright object ``lower`` is the bottom.
    upright : bool
        Whether the main axis lay within ``arccos(tol.upright_cos)`` of "up" (and points up).
    """

    centroid: FloatArray
    axes: FloatArray
    extents: FloatArray
    lower: float
    upper: float
    upright: bool

    def __post_init__(self) -> None:
        centroid = _as_vector(self.centroid, "centroid")
        extents = _as_vector(self.extents, "extents")
        try:
            axes = np.asarray(self.axes, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ShapeError("axes must be a numeric (3, 3) array") from exc
        if axes.shape != (3, 3) or not np.all(np.isfinite(axes)):
            raise ShapeError(f"axes must be a finite (3, 3) rotation, actual shape = {axes.shape}")
        err = float(np.abs(axes.T @ axes - np.eye(3)).max())
        if err > tol.rotation or abs(float(np.linalg.det(axes)) - 1.0) > tol.rotation:
            raise ValidationError(
                "axes must be a right-handed rotation (columns orthonormal, det +1; error "
                f"{err:.1e}); build frames with ObjectFrame.from_cloud"
            )
        if np.any(extents < 0.0) or np.any(np.diff(extents) > 0.0):
            raise ValidationError(f"extents must satisfy a >= b >= c >= 0, got {extents.tolist()}")
        lower, upper = float(self.lower), float(self.upper)
        if not (np.isfinite(lower) and np.isfinite(upper) and lower < upper):
            raise ValidationError(f"need finite lower < upper, got lower={lower}, upper={upper}")
        if abs((upper - lower) - extents[0]) > 1e-9 * max(1.0, extents[0]):
            raise ValidationError(
                f"upper - lower ({upper - lower}) must equal the main extent a ({extents[0]})"
            )
        for name, value in (("centroid", centroid), ("axes", axes), ("extents", extents)):
            value = value.copy()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "upright", bool(self.upright))

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def from_cloud(
        cls,
        cloud: PointCloud | ArrayLike,
        up: ArrayLike = (0.0, 0.0, 1.0),
        *,
        refine: bool = True,
        seed: int = 0,
    ) -> ObjectFrame:
        """Object frame of a segmented (partial) object cloud (see the module docstring).

        Parameters
        ----------
        cloud : PointCloud or (N, 3) array_like
            The object's points in the world frame (m).
        up : (3,) array_like
            Direction against gravity in the cloud's frame; need not be unit length.
        refine : bool
            Rotate the PCA axes to the smallest-perimeter robust box (default); False keeps PCA.
        seed : int
            Seed of the subsample the refinement searches on (above ``_REFINE_POINTS`` voxels).

        Returns
        -------
        ObjectFrame

        Raises
        ------
        CloudError
            Fewer than ``tol.min_frame_points`` points (or NaN / inf, from PointCloud).
        DegenerateGeometryError
            The cloud is collinear or planar: b or c below ``tol.degenerate_ratio`` times a.
        ValidationError, ShapeError
            ``up`` is not a finite non-zero (3,) vector.
        """
        if not isinstance(cloud, PointCloud):
            cloud = PointCloud(cloud)
        cloud.require(tol.min_frame_points, "an object frame")
        up_v = _as_vector(up, "up")
        norm = float(np.linalg.norm(up_v))
        if norm < tol.zero:
            raise ValidationError("up must be a non-zero vector, e.g. (0, 0, 1) for a z-up world")
        up_v = up_v / norm
        q = tol.extent_quantile
        points = _uniform_points(cloud.points, q)
        for _ in range(2):
            inside = _trim(points, q)
            if inside.sum() >= tol.min_frame_points:
                points = points[inside]
        centroid, axes = _pca_axes(points)
        coords = (points - centroid) @ axes
        if refine:
            sample = coords
            if len(coords) > _REFINE_POINTS:
                rng = np.random.default_rng(seed)
                sample = coords[rng.choice(len(coords), _REFINE_POINTS, replace=False)]
            R = _refine_axes(sample, q)
            axes = axes @ R
            coords = coords @ R
        lo, hi = _robust_extent(coords, q)
        order = np.argsort(-(hi - lo), kind="stable")
        axes, coords, lo, hi = axes[:, order], coords[:, order], lo[order], hi[order]
        extents = hi - lo
        _check_not_degenerate(extents)
        main, second = axes[:, 0], axes[:, 1]
        upright = abs(float(main @ up_v)) > tol.upright_cos
        s_main = (1.0 if main @ up_v > 0.0 else -1.0) if upright else _skew_sign(coords[:, 0])
        main, second = s_main * main, _skew_sign(coords[:, 1]) * second
        # negating the ends is exact, so upper - lower == extents[0] bit for bit
        lower, upper = (lo[0], hi[0]) if s_main > 0.0 else (-hi[0], -lo[0])
        return cls(
            centroid=centroid,
            axes=np.stack([main, second, np.cross(main, second)], axis=1),
            extents=extents,
            lower=float(lower),
            upper=float(upper),
            upright=upright,
        )

    # -- g(x, O) ----------------------------------------------------------------------------------
    @property
    def main_axis(self) -> FloatArray:
        """(3,) unit main axis (upwards for an upright object)."""
        return self.axes[:, 0]

    @property
    def length(self) -> float:
        """Length of the main axis a (m): the l_o of eq. (5)."""
        return float(self.extents[0])

    def fraction(self, positions: ArrayLike) -> FloatArray:
        """g(x, O) of eq. (4): projection on the main axis normalised to [0, 1] (0 at the bottom).

        Parameters
        ----------
        positions : (M, 3) or (3,) array_like
            Positions in the world frame (m), e.g. grasp centres.

        Returns
        -------
        (M,) float64 ndarray, or a 0-d array for one (3,) position. Clipped to [0, 1].
        """
        try:
            x = np.asarray(positions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ShapeError("positions must be a numeric (M, 3) array") from exc
        if x.shape[-1:] != (3,) or x.ndim > 2:
            raise ShapeError(f"positions must have shape (M, 3) or (3,), actual shape = {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValidationError("positions contain NaN or inf; give finite positions in metres")
        d = (x - self.centroid) @ self.main_axis
        return np.clip((d - self.lower) / (self.upper - self.lower), 0.0, 1.0)

    def position_at(self, fraction: ArrayLike) -> FloatArray:
        """Point on the main axis at ``fraction`` of its length (:meth:`fraction` inverted on it).

        Parameters
        ----------
        fraction : float or (M,) array_like
            Fractions in [0, 1]; 0 is the bottom end, 1 the top.

        Returns
        -------
        (3,) float64 for a scalar, (M, 3) for an array.

        Raises
        ------
        ValidationError
            A fraction outside [0, 1] or not finite.
        """
        f = np.asarray(fraction, dtype=np.float64)
        if f.ndim > 1:
            raise ShapeError(f"fraction must be a scalar or (M,) array, actual shape = {f.shape}")
        if not np.all(np.isfinite(f)) or np.any((f < 0.0) | (f > 1.0)):
            raise ValidationError(
                f"fractions must lie in [0, 1] (0 = bottom, 1 = top), got {np.round(f, 4).tolist()}"
            )
        offset = self.lower + f * (self.upper - self.lower)
        return self.centroid + offset[..., None] * self.main_axis

    # -- frames -----------------------------------------------------------------------------------
    @property
    def pose(self) -> FloatArray:
        """(4, 4) object-to-world pose: rotation ``axes``, translation ``centroid``."""
        return se3.matrix_from_rotation_translation(self.axes, self.centroid, check=False)

    def transformed(self, pose: ArrayLike) -> ObjectFrame:
        """The frame moved by a rigid transform ``pose`` (4, 4), as if its cloud (and up) had moved.

        Extents, ends and ``upright`` are unchanged: "up" is taken to move with the cloud.
        """
        T = se3.validate_pose(pose)
        if T.shape != (4, 4):
            raise ShapeError(f"transformed() takes one (4, 4) pose, actual shape = {T.shape}")
        R, t = T[:3, :3], T[:3, 3]
        return ObjectFrame(
            centroid=R @ self.centroid + t,
            axes=R @ self.axes,
            extents=self.extents,
            lower=self.lower,
            upper=self.upper,
            upright=self.upright,
        )

    # -- serialisation ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict; :meth:`from_dict` restores the frame bit for bit."""
        return {
            "axes": self.axes.tolist(),
            "centroid": self.centroid.tolist(),
            "extents": self.extents.tolist(),
            "lower": self.lower,
            "upper": self.upper,
            "upright": self.upright,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ObjectFrame:
        """Frame from :meth:`to_dict` output; missing or unknown keys raise ValidationError."""
        if not isinstance(data, dict):
            raise ValidationError(f"ObjectFrame.from_dict needs a dict, got {type(data).__name__}")
        missing, unknown = set(_KEYS) - set(data), set(data) - set(_KEYS)
        if missing or unknown:
            raise ValidationError(
                f"ObjectFrame dict: missing keys {sorted(missing)}, unknown keys "
                f"{sorted(unknown)}; expected exactly {list(_KEYS)}"
            )
        return cls(
            centroid=np.asarray(data["centroid"], dtype=np.float64),
            axes=np.asarray(data["axes"], dtype=np.float64),
            extents=np.asarray(data["extents"], dtype=np.float64),
            lower=float(data["lower"]),
            upper=float(data["upper"]),
            upright=bool(data["upright"]),
        )

    # -- comparison -------------------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ObjectFrame):
            return NotImplemented
        return (
            np.array_equal(self.centroid, other.centroid)
            and np.array_equal(self.axes, other.axes)
            and np.array_equal(self.extents, other.extents)
            and self.lower == other.lower
            and self.upper == other.upper
            and self.upright == other.upright
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"ObjectFrame(extents={np.round(self.extents, 4).tolist()}, "
            f"main={np.round(self.main_axis, 3).tolist()}, upright={self.upright})"
        )
