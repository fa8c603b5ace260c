"""Pinhole camera model and a Kinect-like depth noise model, shared by the ray caster and PyBullet.

Conventions (OpenCV): the camera looks along its +z axis, +x points to the right of the image and +y
down it. Pixel ``(u, v)`` is column ``u``, row ``v``; its centre sits at integer coordinates, so a
symmetric frustum has its principal point at ``((width - 1) / 2, (height - 1) / 2)``. Depth
images hold the z coordinate in the camera frame (not the distance along the ray), in metres, and 0
where the sensor returned nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ShapeError, ValidationError

__all__ = ["DepthNoise", "Intrinsics", "bool_image", "incidence_from_depth"]

FloatArray = NDArray[np.float64]
#: a string, so that importing this module does not import numpy.random (15 ms at every start)
Seed: TypeAlias = "int | np.random.Generator | None"

# Kinect v1 depth field of view as the PrimeSense sensor reports it through OpenNI
# (XN_FIELD_OF_VIEW: 1.0210 rad x 0.7954 rad); with 640 x 480 pixels it gives fx ~ fy ~ 571 px,
# close to the 570.3 px focal length the openni_camera driver uses for the depth image.
_KINECT_FOV_X_DEG = 58.5
_KINECT_FOV_Y_DEG = 45.6
_KINECT_SIZE = (640, 480)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a camera of ``width`` x ``height`` pixels.

    Attributes
    ----------
    width, height : int
        Image size (pixels).
    fx, fy : float
        Focal lengths (pixels).
    cx, cy : float
        Principal point (pixels), column and row.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
                raise ValidationError(
                    f"Intrinsics.{name} must be a positive integer, got {value!r}"
                )
            object.__setattr__(self, name, int(value))
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            try:
                f = float(value)
            except (TypeError, ValueError) as exc:
                raise ValidationError(f"Intrinsics.{name} must be a number, got {value!r}") from exc
            if not math.isfinite(f) or (name in ("fx", "fy") and f <= 0.0):
                kind = "finite and positive" if name in ("fx", "fy") else "finite"
                raise ValidationError(
                    f"Intrinsics.{name} must be {kind}, got {value!r}; "
                    "focal lengths and the principal point are in pixels"
                )
            object.__setattr__(self, name, f)

    @classmethod
    def from_fov(
        cls, width: int, height: int, fov_y_deg: float, fov_x_deg: float | None = None
    ) -> Intrinsics:
        """Symmetric pinhole camera from its vertical field of view (and square pixels by default).

        Parameters
        ----------
        width, height : int
            Image size (pixels).
        fov_y_deg : float
            Vertical field of view (degrees), edge to edge of the image.
        fov_x_deg : float, optional
            Horizontal field of view; by default the one that square pixels (``fx = fy``) give.
        """
        for name, fov in (("fov_y_deg", fov_y_deg), ("fov_x_deg", fov_x_deg)):
            if fov is not None and not (0.0 < float(fov) < 180.0):
                raise ValidationError(f"{name} must lie in (0, 180) degrees, got {fov!r}")
        Intrinsics(width, height, 1.0, 1.0, 0.0, 0.0)  # validates width and height
        fy = 0.5 * height / math.tan(math.radians(fov_y_deg) / 2.0)
        fx = fy if fov_x_deg is None else 0.5 * width / math.tan(math.radians(fov_x_deg) / 2.0)
        return cls(width, height, fx, fy, (width - 1) / 2.0, (height - 1) / 2.0)

    @classmethod
    def kinect(cls) -> Intrinsics:
        """A Kinect v1 depth camera: 640 x 480 pixels, 58.5 x 45.6 degrees (fx ~ fy ~ 571 px)."""
        return cls.from_fov(*_KINECT_SIZE, _KINECT_FOV_Y_DEG, fov_x_deg=_KINECT_FOV_X_DEG)

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)``, as numpy indexes a depth image."""
        return (self.height, self.width)

    @property
    def matrix(self) -> FloatArray:
        """(3, 3) camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Horizontal and vertical field of view (degrees), edge to edge."""
        return (
            math.degrees(2.0 * math.atan(0.5 * self.width / self.fx)),
            math.degrees(2.0 * math.atan(0.5 * self.height / self.fy)),
        )

    def rays(self) -> FloatArray:
        """(H, W, 3) unit ray directions through the pixel centres, in the camera frame (read-only).

        Cached per intrinsics, so repeated renders do not rebuild them.
        """
        return _rays(self)


@lru_cache(maxsize=8)
def _rays(intr: Intrinsics) -> FloatArray:
    u = (np.arange(intr.width, dtype=np.float64) - intr.cx) / intr.fx
    v = (np.arange(intr.height, dtype=np.float64) - intr.cy) / intr.fy
    d = np.empty((intr.height, intr.width, 3))
    d[..., 0] = u[None, :]
    d[..., 1] = v[:, None]
    d[..., 2] = 1.0
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d.setflags(write=False)
    return d


def _check_depth(depth: ArrayLike) -> FloatArray:
    d = np.asarray(depth)
    if d.ndim != 2 or d.dtype == bool or not np.issubdtype(d.dtype, np.number):
        raise ShapeError(
            f"expected a numeric (H, W) depth image, actual shape = {d.shape}, dtype = {d.dtype}"
        )
    return d.astype(np.float64)


def incidence_from_depth(depth: ArrayLike, intrinsics: Intrinsics) -> FloatArray:
    """Cosine of the incidence angle per pixel, from the surface a depth image shows.

    The image is back-projected to camera-frame points; their central differences along rows and
    columns span the tangent plane, whose normal is compared with the pixel's ray. Used when the
    renderer gives depth without normals (PyBullet), before :meth:`DepthNoise.apply`.

    Parameters
    ----------
    depth : (H, W) array_like
        z depth (m), 0 / NaN / inf where invalid.
    intrinsics : Intrinsics

    Returns
    -------
    (H, W) float64
        ``|cos|`` in [0, 1] on valid pixels, NaN on invalid ones. A valid pixel whose neighbour
        is invalid (a silhouette) reads 0, grazing: a structured-light sensor loses depth edges.
    """
    d = _check_depth(depth)
    if d.shape != intrinsics.shape:
        raise ShapeError(f"depth shape {d.shape} does not match the intrinsics {intrinsics.shape}")
    z = np.where(np.isfinite(d) & (d > 0.0), d, np.nan)
    rays = intrinsics.rays()
    pts = rays / rays[..., 2:3] * z[..., None]  # (H, W, 3) camera-frame points
    du = np.gradient(pts, axis=1)
    dv = np.gradient(pts, axis=0)
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs(np.einsum("hwk,hwk->hw", n, rays)) / norm
    cos = np.where((norm > 0.0) & np.isfinite(cos), np.clip(cos, 0.0, 1.0), 0.0)
    return np.where(np.isfinite(z), cos, np.nan)


@dataclass(frozen=True)
class DepthNoise:
    """Kinect-like depth noise: axial Gaussian noise, disparity quantisation and dropout.

    The axial standard deviation follows Nguyen, Izadi and Lovell, "Modeling Kinect Sensor Noise for
    Improved 3D Reconstruction and Tracking" (3DIMPVT 2012), fitted on a Kinect v1::

        sigma(z, theta) = a + b (z - z0)^2 + c / sqrt(z) * theta^2 / (pi/2 - theta)^2

    with a = 0.0012 m, b = 0.0019 m^-1, z0 = 0.4 m, c = 0.0001 m^1.5. The paper adds the angular
    term for theta > 60 deg only; here it applies at every angle, which keeps sigma continuous (it
    adds less than 0.4 mm below 60 deg). Lateral noise (about 0.8 px in the same paper) is not
    modelled: moving pixels would detach depth from the segmentation labels of the renderer.

    Attributes
    ----------
    sigma_a, sigma_b, sigma_z0, sigma_c : float
        The constants above (Nguyen et al. 2012).
    quantise : bool
        Round the disparity to 1/``subpixel`` pixel like a Kinect v1 (off by default; the noise
        figures above already include the quantisation of the sensor they were measured on).
    disparity_focal, baseline, subpixel : float, float, int
        Disparity d = f b / z with f = 580 px, b = 0.075 m, measured in 1/8 pixel units: the
        Kinect v1 figures of Konolige and Mihelich, "Technical description of Kinect calibration"
        (ROS wiki, 2011) and Khoshelham and Oude Elberink, Sensors 12(2), 2012. Depth step at z:
        z^2 / (8 f b), 2.9 mm at 1 m.
    grazing_start_deg, grazing_full_deg : float
        Dropout probability rises linearly from 0 at ``grazing_start_deg`` to 1 at
        ``grazing_full_deg`` of incidence. 60 deg is where Nguyen et al. see the noise start to grow
        with the angle; 80 deg, beyond which they report no usable measurements, is a modelling
        choice for where the projected pattern is lost altogether.
    dropout : float
        Probability that any valid pixel returns nothing (0.5 %, a modelling choice for the sparse
        holes of structured light on ordinary surfaces; not a measured figure).
    min_range, max_range : float
        Readings outside [min_range, max_range] are lost (m): 0.4 m, the near end of Nguyen et al.'s
        model and of the PrimeSense sensor, and 4.0 m, the far end of the Kinect for Windows range.
    enabled : bool
        ``False`` turns the model into the identity (see :meth:`off`).
    """

    sigma_a: float = 0.0012
    sigma_b: float = 0.0019
    sigma_z0: float = 0.4
    sigma_c: float = 0.0001
    quantise: bool = False
    disparity_focal: float = 580.0
    baseline: float = 0.075
    subpixel: int = 8
    grazing_start_deg: float = 60.0
    grazing_full_deg: float = 80.0
    dropout: float = 0.005
    min_range: float = 0.4
    max_range: float = 4.0
    enabled: bool = True

    def __post_init__(self) -> None:
        nonneg = ("sigma_a", "sigma_b", "sigma_z0", "sigma_c", "min_range")
        positive = ("disparity_focal", "baseline", "subpixel", "max_range")
        for name in (*nonneg, *positive):
            value = getattr(self, name)
            bad = not isinstance(value, int | float) or math.isnan(value) or value < 0.0
            if bad or (name in positive and value == 0.0):
                kind = "positive" if name in positive else "non-negative"
                raise ValidationError(f"DepthNoise.{name} must be a {kind} number, got {value!r}")
        if not 0.0 <= self.grazing_start_deg < self.grazing_full_deg <= 90.0:
            raise ValidationError(
                "DepthNoise needs 0 <= grazing_start_deg < grazing_full_deg <= 90, got "
                f"{self.grazing_start_deg!r} and {self.grazing_full_deg!r}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValidationError(
                f"DepthNoise.dropout is a probability in [0, 1), got {self.dropout!r}"
            )
        if self.min_range >= self.max_range:
            raise ValidationError(
                f"DepthNoise.min_range ({self.min_range}) must be below max_range "
                f"({self.max_range})"
            )

    @classmethod
    def off(cls) -> DepthNoise:
        """The identity: :meth:`apply` returns the depth unchanged."""
        return cls(enabled=False)

    @classmethod
    def kinect_v1(cls) -> DepthNoise:
        """The default model with Kinect v1 disparity quantisation switched on."""
        return cls(quantise=True)

    def sigma(self, z: ArrayLike, cos_incidence: ArrayLike = 1.0) -> FloatArray:
        """Axial standard deviation (m) at depth ``z`` (m) and incidence cosine (Nguyen et al.)."""
        z = np.asarray(z, dtype=np.float64)
        theta = np.arccos(np.clip(np.abs(np.asarray(cos_incidence, dtype=np.float64)), 0.0, 1.0))
        theta = np.minimum(theta, math.radians(89.9))  # the angular term diverges at 90 deg
        with np.errstate(divide="ignore", invalid="ignore"):
            angular = self.sigma_c / np.sqrt(z) * theta**2 / (math.pi / 2.0 - theta) ** 2
        return self.sigma_a + self.sigma_b * (z - self.sigma_z0) ** 2 + angular

    def drop_probability(self, cos_incidence: ArrayLike) -> FloatArray:
        """Probability that a pixel seen at this incidence cosine returns nothing."""
        theta = np.degrees(
            np.arccos(np.clip(np.abs(np.asarray(cos_incidence, dtype=np.float64)), 0, 1))
        )
        span = self.grazing_full_deg - self.grazing_start_deg
        p_graze = np.clip((theta - self.grazing_start_deg) / span, 0.0, 1.0)
        return 1.0 - (1.0 - p_graze) * (1.0 - self.dropout)

    def apply(
        self,
        depth: ArrayLike,
        incidence: ArrayLike | None = None,
        seed: Seed = None,
        *,
        intrinsics: Intrinsics | None = None,
    ) -> FloatArray:
        """Corrupt a clean depth image like the sensor would.

        Parameters
        ----------
        depth : (H, W) array_like
            Clean z depth (m); 0, NaN or inf where nothing was hit.
        incidence : (H, W) or (H, W, 3) array_like, optional
            Either the cosine of the incidence angle per pixel (the sign is ignored; NaN counts as
            head-on), or unit surface normals in the camera frame, which need ``intrinsics`` for the
            pixel rays. By default every pixel is seen head-on (no grazing dropout).
        seed : int or numpy Generator, optional
        intrinsics : Intrinsics, optional
            Needed only when ``incidence`` holds normals.

        Returns
        -------
        (H, W) float64
            Noisy depth, 0 where the sensor returned nothing. With :meth:`off`, a copy of ``depth``.
        """
        d = _check_depth(depth)
        if not self.enabled:
            return d
        cos = self._cosine(d.shape, incidence, intrinsics)
        rng = np.random.default_rng(seed)
        noise = rng.standard_normal(d.shape)
        lost = rng.random(d.shape) < self.drop_probability(cos)
        valid = np.isfinite(d) & (d > 0.0)
        z = np.where(valid, d, 1.0)
        out = z + self.sigma(z, cos) * noise
        if self.quantise:
            fb = self.disparity_focal * self.baseline
            disparity = np.round(fb / np.maximum(out, 1e-6) * self.subpixel) / self.subpixel
            out = fb / np.maximum(disparity, 1.0 / self.subpixel)
        keep = valid & ~lost & (out >= self.min_range) & (out <= self.max_range)
        return np.where(keep, out, 0.0)

    @staticmethod
    def _cosine(
        shape: tuple[int, ...], incidence: ArrayLike | None, intrinsics: Intrinsics | None
    ) -> FloatArray:
        if incidence is None:
            return np.ones(shape)
        inc = np.asarray(incidence, dtype=np.float64)
        if inc.shape == shape:
            cos = inc
        elif inc.shape == (*shape, 3):
            if intrinsics is None or intrinsics.shape != shape:
                raise ValidationError(
                    "normals given as incidence need the camera's intrinsics (matching the depth "
                    "image) for the pixel rays; pass intrinsics=..., or pass cosines instead"
                )
            cos = np.einsum("hwk,hwk->hw", inc, intrinsics.rays())
        else:
            raise ShapeError(
                f"incidence must be (H, W) cosines or (H, W, 3) normals for a depth image of shape "
                f"{shape}, actual shape = {inc.shape}"
            )
        return np.where(np.isfinite(cos), np.abs(cos), 1.0)


def bool_image(mask: object, shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """``mask`` as a boolean image of ``shape`` (H, W); a :class:`ShapeError` for anything else
    (a ragged list, another shape, numbers)."""
    try:
        m = np.asarray(mask)
    except (ValueError, TypeError) as exc:
        raise ShapeError(
            f"mask must be a boolean {shape} image, got {type(mask).__name__}"
        ) from exc
    if m.shape != tuple(shape) or m.dtype != bool:
        raise ShapeError(f"mask must be a boolean {tuple(shape)} image, got {m.dtype} {m.shape}")
    return m
