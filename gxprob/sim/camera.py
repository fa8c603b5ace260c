"""The simulated depth camera: PyBullet renders, gxprob's pinhole and Kinect models do the rest.

A :class:`Camera` has pinhole :class:`~gxprob.geometry.camera.Intrinsics` and a camera-to-world pose
in the OpenCV convention (+z forward, +x right, +y down; :func:`gxprob.geometry.se3.look_at`). It
renders with PyBullet's TinyRenderer (or the EGL plugin when asked and available), converts the
OpenGL depth buffer to metric z depth, corrupts it with a
:class:`~gxprob.geometry.camera.DepthNoise` model and back-projects it with
:meth:`PointCloud.from_depth <gxprob.geometry.pointcloud.PointCloud.from_depth>` to a world-frame
cloud whose viewpoint is the camera centre. The segmentation image selects one object's pixels.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import CloudError, PoseError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.camera import DepthNoise, Intrinsics, incidence_from_depth
from gxprob.geometry.pointcloud import PointCloud

if TYPE_CHECKING:
    from gxprob.sim.scene import Scene

__all__ = ["Camera", "DepthFrame", "opengl_projection", "opengl_view"]

log = logging.getLogger(__name__)

_CV_TO_GL = np.diag(
    [1.0, -1.0, -1.0, 1.0]
)  # OpenCV camera axes -> OpenGL camera axes (y up, -z forward)


def opengl_view(pose: NDArray[np.float64]) -> list[float]:
    """PyBullet view matrix (16 floats, column-major) of a camera-to-world pose (4, 4), OpenCV axes."""
    view = se3.invert(pose @ _CV_TO_GL, check=False)
    return view.T.reshape(-1).tolist()


def opengl_projection(intrinsics: Intrinsics, near: float, far: float) -> list[float]:
    """PyBullet projection matrix (16 floats, column-major) of pinhole intrinsics.

    Pixel centres sit at integer coordinates (``u = fx x / z + cx``), and image row 0 is the top
    row, as PyBullet returns images.
    """
    K, W, H = intrinsics, intrinsics.width, intrinsics.height
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * K.fx / W
    P[0, 2] = 1.0 - 2.0 * (K.cx + 0.5) / W
    P[1, 1] = 2.0 * K.fy / H
    P[1, 2] = 2.0 * (K.cy + 0.5) / H - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P.T.reshape(-1).tolist()


@dataclass(frozen=True)
class DepthFrame:
    """One rendered view.

    Attributes
    ----------
    depth : (H, W) float64
        z depth in the camera frame (m), 0 where nothing was seen (or the noise dropped it).
    segmentation : (H, W) int32
        PyBullet body id seen at each pixel, -1 for the background.
    intrinsics : Intrinsics
    pose : (4, 4) float64
        Camera-to-world pose, OpenCV axes.
    """

    depth: NDArray[np.float64]
    segmentation: NDArray[np.int32]
    intrinsics: Intrinsics
    pose: NDArray[np.float64]

    def cloud(self, body: int | None = None, max_depth: float | None = None) -> PointCloud:
        """World-frame cloud of the frame (only ``body``'s pixels when given), viewpoint set."""
        mask = None if body is None else self.segmentation == body
        if mask is not None and not mask.any():
            raise CloudError(
                f"body {body} is not visible from this camera; move the camera or check the body id"
            )
        return PointCloud.from_depth(
            self.depth, self.intrinsics, self.pose, max_depth=max_depth, mask=mask
        )


class Camera:
    """A depth camera in a scene.

    The renderer is PyBullet's CPU TinyRenderer, or the EGL plugin when the scene was built with
    ``Scene(egl=True)`` (the plugin must be loaded before any body, so it is a scene option).

    Parameters
    ----------
    scene : Scene
    intrinsics : Intrinsics, optional
        By default a Kinect v1 (640 x 480, 58.5 x 45.6 degrees).
    pose : (4, 4) array_like, optional
        Camera-to-world pose (OpenCV axes); by default 0.76 m from the workspace centre, 45 cm
        above the support, looking down at it (inside the Kinect's 0.4 - 4 m range).
    noise : DepthNoise, optional
        Sensor model applied by :meth:`capture`; ``DepthNoise()`` (Kinect-like) by default,
        ``DepthNoise.off()`` for exact depth.
    near, far : float
        Clipping planes of the renderer (m).
    """

    def __init__(
        self,
        scene: Scene,
        intrinsics: Intrinsics | None = None,
        pose: ArrayLike | None = None,
        *,
        noise: DepthNoise | None = None,
        near: float = 0.05,
        far: float = 5.0,
    ) -> None:
        self.scene = scene
        self.intrinsics = Intrinsics.kinect() if intrinsics is None else intrinsics
        if not isinstance(self.intrinsics, Intrinsics):
            raise ValidationError(
                f"intrinsics must be an Intrinsics, got {type(intrinsics).__name__}"
            )
        self.noise = DepthNoise() if noise is None else noise
        if not isinstance(self.noise, DepthNoise):
            raise ValidationError(f"noise must be a DepthNoise, got {type(noise).__name__}")
        if not all(
            isinstance(v, float | int) and not isinstance(v, bool) for v in (near, far)
        ) or not (0.0 < near < far < float("inf")):
            raise ValidationError(f"need 0 < near < far (m), got near={near}, far={far}")
        self.near, self.far = float(near), float(far)
        self._pose = se3.identity()
        if pose is None:
            z = scene.support_height
            self.look_at((0.65, 0.0, z + 0.45), (0.0, 0.0, z + 0.06))
        else:
            self.pose = pose

    @classmethod
    def default(cls, scene: Scene) -> Camera:
        """The scene's default camera (see the class defaults)."""
        return cls(scene)

    # -- pose ---------------------------------------------------------------------------------------
    @property
    def pose(self) -> NDArray[np.float64]:
        """(4, 4) camera-to-world pose, OpenCV axes (a copy)."""
        return self._pose.copy()

    @pose.setter
    def pose(self, value: ArrayLike) -> None:
        T = se3.validate_pose(value)
        if T.shape != (4, 4):
            raise PoseError(f"a camera pose is one (4, 4) matrix, actual shape = {T.shape}")
        self._pose = T

    def look_at(self, eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> Camera:
        """Place the camera at ``eye`` (3,) looking at ``target`` (3,); returns the camera."""
        self.pose = se3.look_at(eye, target, up)
        return self

    @property
    def position(self) -> NDArray[np.float64]:
        """(3,) camera centre in the world (m)."""
        return self._pose[:3, 3].copy()

    # -- rendering ----------------------------------------------------------------------------------
    def render(self) -> DepthFrame:
        """Render exact depth and segmentation from the current pose (no noise)."""
        c = self.scene.client
        K = self.intrinsics
        renderer = c.p.ER_BULLET_HARDWARE_OPENGL if self.scene.egl else c.p.ER_TINY_RENDERER
        _, _, _, zbuf, seg = c.call(
            "getCameraImage",
            K.width,
            K.height,
            viewMatrix=opengl_view(self._pose),
            projectionMatrix=opengl_projection(K, self.near, self.far),
            renderer=renderer,
            shadow=0,
        )
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(K.height, K.width)
        seg = np.asarray(seg, dtype=np.int32).reshape(K.height, K.width)
        n, f = self.near, self.far
        depth = f * n / (f - (f - n) * zbuf)  # OpenGL depth buffer [0, 1] -> metric z
        depth[(zbuf >= 1.0) | (seg < 0)] = 0.0
        return DepthFrame(depth, seg, K, self._pose.copy())

    def frame(self, seed: int | None = None, noise: DepthNoise | None = None) -> DepthFrame:
        """Render and corrupt the depth with the sensor model (``noise`` or the camera's own)."""
        model = self.noise if noise is None else noise
        clean = self.render()
        if not model.enabled:
            return clean
        seed = self.scene.seed if seed is None else seed
        cos = incidence_from_depth(clean.depth, self.intrinsics)  # silhouettes read grazing
        noisy = model.apply(clean.depth, cos, seed)
        return DepthFrame(noisy, clean.segmentation, clean.intrinsics, clean.pose)

    def capture(
        self,
        body: int | str | None = None,
        *,
        seed: int | None = None,
        noise: DepthNoise | None = None,
        max_depth: float | None = None,
    ) -> PointCloud:
        """A partial, noisy world-frame cloud of the view, or of one object (by body id or name).

        Parameters
        ----------
        body : int or str, optional
            Keep only this object's pixels (segmentation mask); the whole view by default.
        seed : int, optional
            Seed of the depth noise; the scene's seed by default.
        noise : DepthNoise, optional
            Overrides the camera's sensor model for this capture.
        max_depth : float, optional
            Drop points farther than this (m).

        Returns
        -------
        PointCloud
            Points in the world frame, ``viewpoint`` = camera centre, no normals.

        Raises
        ------
        CloudError
            The object is not visible.
        """
        if isinstance(body, str):
            body = self.scene.body(body)
        elif body is not None:
            from gxprob.sim.scene import body_id

            body = body_id(body)
        return self.frame(seed, noise).cloud(body, max_depth)

    def capture_views(
        self,
        eyes: ArrayLike,
        target: ArrayLike,
        body: int | str | None = None,
        *,
        seed: int | None = None,
        noise: DepthNoise | None = None,
        normals: bool = True,
    ) -> PointCloud:
        """Capture from several camera positions looking at ``target`` and merge the clouds.

        Parameters
        ----------
        eyes : (V, 3) array_like
            Camera centres (m).
        target : (3,) array_like
            The point every view looks at.
        body, noise : as :meth:`capture`
        seed : int, optional
            View ``i`` uses ``seed + i`` (the scene's seed by default).
        normals : bool
            Estimate normals in each view and orient them towards that view's camera before merging
            (a merged cloud has no single viewpoint to orient them by later).

        Returns
        -------
        PointCloud
            The union of the views; ``viewpoint`` is the mean camera centre. The camera is left at
            its pose before the call.
        """
        E = np.asarray(eyes, dtype=np.float64)
        if E.ndim != 2 or E.shape[1] != 3 or len(E) == 0:
            raise ValidationError(
                f"eyes must be a (V, 3) array of camera positions, actual shape = {E.shape}"
            )
        if isinstance(body, str):
            body = self.scene.body(body)
        seed = self.scene.seed if seed is None else int(seed)
        saved = self._pose
        clouds = []
        try:
            for i, eye in enumerate(E):
                self.look_at(eye, target)
                try:
                    cloud = self.capture(body, seed=seed + i, noise=noise)
                except CloudError:
                    log.info("view %d at %s does not see the object; skipped", i, eye)
                    continue
                clouds.append(cloud.estimate_normals() if normals and len(cloud) >= 3 else cloud)
        finally:
            self._pose = saved
        if not clouds:
            raise CloudError("no view sees the object; move the cameras or check the body id")
        points = np.concatenate([c.points for c in clouds])
        merged_normals = None
        if all(c.has_normals for c in clouds):
            merged_normals = np.concatenate([c.normals for c in clouds])  # type: ignore[misc]
        return PointCloud(points, normals=merged_normals, viewpoint=E.mean(axis=0))
