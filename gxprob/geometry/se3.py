"""Rigid transforms in SE(3): functions on plain arrays, batched over leading dimensions.

Poses are ``(..., 4, 4)`` homogeneous matrices or a position ``(..., 3)`` with a unit quaternion
``(..., 4)`` in **xyzw** order (as PyBullet and scipy use). Public functions validate their input and
raise :class:`~gxprob.errors.PoseError`; internal callers pass ``check=False`` on hot paths.

The batched primitives of the planner's and the simulator's hot paths take plain float64 arrays
and do not validate: :func:`inverse`, the exponential and logarithm of SO(3) (:func:`exp_so3`,
:func:`log_so3`, with a branch for angles near a half turn), the angle of a rotation from its
trace (:func:`rotation_angle`), rotations about z (:func:`rot_z`) and translations
(:func:`as_pose_batch`). This module is the one definition of each.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.constants import tol
from gxprob.errors import PoseError, ShapeError

__all__ = [
    "apply",
    "as_pose_batch",
    "compose",
    "exp_so3",
    "identity",
    "inverse",
    "invert",
    "log_so3",
    "look_at",
    "matrix_from_pos_quat",
    "matrix_from_rotation_translation",
    "pos_quat_from_matrix",
    "quat_from_rotation",
    "rot_z",
    "rotate",
    "rotation_about_axis",
    "rotation_angle",
    "rotation_from_quat",
    "validate_pose",
]

FloatArray = NDArray[np.float64]


def _as_float(x: ArrayLike, name: str) -> FloatArray:
    try:
        raw = np.asarray(x)
        if np.iscomplexobj(raw):
            raise PoseError(f"{name} must be real numbers, got complex values")
        arr = raw.astype(np.float64)
    except (TypeError, ValueError) as exc:
        raise PoseError(f"{name} must be a numeric array, got {type(x).__name__}: {exc}") from exc
    return arr


def validate_pose(T: ArrayLike, *, atol: float = tol.rotation) -> FloatArray:
    """Check that ``T`` is a (batch of) rigid transform(s) and return it as float64.

    Parameters
    ----------
    T : (..., 4, 4) array_like
        Homogeneous matrices.
    atol : float
        Tolerance on ``R^T R = I``, ``det R = 1`` and the last row ``[0, 0, 0, 1]``.

    Returns
    -------
    (..., 4, 4) float64 ndarray

    Raises
    ------
    PoseError
        Wrong shape, non-finite entries, or a block that is not a rotation.
    """
    arr = _as_float(T, "pose")
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4):
        raise PoseError(f"expected a pose of shape (..., 4, 4), actual shape = {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PoseError("pose contains NaN or inf; give a finite 4x4 homogeneous matrix")
    R = arr[..., :3, :3]
    if np.abs(R).max(initial=0.0) > 1.0 + atol:  # entries of a rotation lie in [-1, 1]
        raise PoseError(
            "the 3x3 block of the pose is not a rotation (an entry exceeds 1 in magnitude); give a "
            "rotation matrix, for example from scipy.spatial.transform.Rotation"
        )
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(initial=0.0)
    det = np.linalg.det(R)
    if err > atol or np.any(np.abs(det - 1.0) > atol):
        raise PoseError(
            "the 3x3 block of the pose is not a rotation (R^T R != I or det R != 1, "
            f"max error {max(err, float(np.abs(det - 1.0).max(initial=0.0))):.2e}); orthonormalise it, "
            "for example with scipy.spatial.transform.Rotation.from_matrix"
        )
    bottom = np.abs(arr[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(initial=0.0)
    if bottom > atol:
        raise PoseError(f"the last row of a pose must be [0, 0, 0, 1], got deviation {bottom:.2e}")
    return arr


def identity(batch: tuple[int, ...] | int = ()) -> FloatArray:
    """Identity pose(s) of shape ``batch + (4, 4)``."""
    shape = (batch,) if isinstance(batch, int) else tuple(batch)
    return np.broadcast_to(np.eye(4), (*shape, 4, 4)).copy()


def matrix_from_rotation_translation(
    R: ArrayLike, t: ArrayLike, *, check: bool = True
) -> FloatArray:
    """Assemble ``(..., 4, 4)`` poses from rotations ``(..., 3, 3)`` and translations ``(..., 3)``."""
    R = _as_float(R, "rotation")
    t = _as_float(t, "translation")
    if R.shape[-2:] != (3, 3) or t.shape[-1:] != (3,):
        raise ShapeError(
            f"expected R (..., 3, 3) and t (..., 3), actual shapes = {R.shape}, {t.shape}"
        )
    batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = identity(batch)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    return validate_pose(T) if check else T


def rotation_from_quat(q: ArrayLike) -> FloatArray:
    """Rotation matrices ``(..., 3, 3)`` from unit quaternions ``(..., 4)``, xyzw order.

    Raises
    ------
    PoseError
        A quaternion that is not finite or has norm far from 1 (more than 1e-3 off).
    """
    q = _as_float(q, "quaternion")
    if q.shape[-1:] != (4,):
        raise PoseError(
            f"expected quaternions of shape (..., 4) in xyzw order, actual shape = {q.shape}"
        )
    if not np.all(np.isfinite(q)):
        raise PoseError("quaternion contains NaN or inf")
    norm = np.linalg.norm(q, axis=-1)
    if np.any(np.abs(norm - 1.0) > 1e-3):
        raise PoseError(
            f"quaternions must have unit norm (got norms in [{norm.min():.4g}, {norm.max():.4g}]); "
            "normalise them, and give them in xyzw order"
        )
    flat = q.reshape(-1, 4)
    from scipy.spatial.transform import Rotation  # lazily: 0.3-0.4 s at start

    return Rotation.from_quat(flat).as_matrix().reshape(*q.shape[:-1], 3, 3)


def quat_from_rotation(R: ArrayLike) -> FloatArray:
    """Unit quaternions ``(..., 4)`` (xyzw, w >= 0) of rotation matrices ``(..., 3, 3)``."""
    R = _as_float(R, "rotation")
    flat = R.reshape(-1, 3, 3)
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(flat).as_quat()
    q = np.where(q[:, 3:4] < 0.0, -q, q)
    return q.reshape(*R.shape[:-2], 4)


def matrix_from_pos_quat(position: ArrayLike, quaternion: ArrayLike) -> FloatArray:
    """Poses ``(..., 4, 4)`` from positions ``(..., 3)`` and xyzw quaternions ``(..., 4)``."""
    pos = _as_float(position, "position")
    if pos.shape[-1:] != (3,):
        raise PoseError(f"expected positions of shape (..., 3), actual shape = {pos.shape}")
    if not np.all(np.isfinite(pos)):
        raise PoseError("position contains NaN or inf")
    return matrix_from_rotation_translation(rotation_from_quat(quaternion), pos, check=False)


def pos_quat_from_matrix(T: ArrayLike, *, check: bool = True) -> tuple[FloatArray, FloatArray]:
    """Split poses ``(..., 4, 4)`` into positions ``(..., 3)`` and xyzw quaternions ``(..., 4)``."""
    T = validate_pose(T) if check else np.asarray(T, dtype=np.float64)
    return T[..., :3, 3].copy(), quat_from_rotation(T[..., :3, :3])


def compose(a: ArrayLike, b: ArrayLike, *, check: bool = True) -> FloatArray:
    """Composition ``a @ b`` (apply ``b`` first, then ``a``), broadcast over leading dimensions."""
    if check:
        a, b = validate_pose(a), validate_pose(b)
    return np.matmul(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))


def invert(T: ArrayLike, *, check: bool = True) -> FloatArray:
    """Inverse of rigid transforms in closed form: ``[R^T, -R^T t]``, ``(..., 4, 4)`` (validated
    with ``check``; :func:`inverse` is the unchecked batched form)."""
    T = validate_pose(T) if check else np.asarray(T, dtype=np.float64)
    return inverse(T)


def apply(T: ArrayLike, points: ArrayLike, *, check: bool = True) -> FloatArray:
    """Transform points: ``R p + t``.

    Parameters
    ----------
    T : (4, 4) or (..., 4, 4) array_like
        Pose(s); a batch of poses broadcasts against a batch of point sets.
    points : (..., N, 3) or (N, 3) array_like

    Returns
    -------
    (..., N, 3) float64 ndarray
    """
    T = validate_pose(T) if check else np.asarray(T, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    if p.shape[-1:] != (3,):
        raise ShapeError(f"expected points of shape (..., 3), actual shape = {p.shape}")
    R = T[..., :3, :3]
    t = T[..., None, :3, 3]
    return np.matmul(p, np.swapaxes(R, -1, -2)) + t


def rotate(T: ArrayLike, vectors: ArrayLike, *, check: bool = True) -> FloatArray:
    """Rotate direction vectors ``(..., N, 3)`` by the rotation part of ``T`` (no translation)."""
    T = validate_pose(T) if check else np.asarray(T, dtype=np.float64)
    v = np.asarray(vectors, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise ShapeError(f"expected vectors of shape (..., 3), actual shape = {v.shape}")
    return np.matmul(v, np.swapaxes(T[..., :3, :3], -1, -2))


def rotation_about_axis(axis: ArrayLike, angle: ArrayLike) -> FloatArray:
    """Rotation matrices ``(..., 3, 3)`` of ``angle`` (rad) about unit ``axis`` ``(..., 3)`` (Rodrigues)."""
    axis = _as_float(axis, "axis")
    angle = _as_float(angle, "angle")
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm < tol.zero) or not np.all(np.isfinite(axis)):
        raise PoseError("rotation axis must be a finite non-zero vector")
    k = axis / norm
    rotvec = k * angle[..., None]
    shape = rotvec.shape[:-1]
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(*shape, 3, 3)


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> FloatArray:
    """Camera pose (camera-to-world) at ``eye`` looking at ``target``, OpenCV convention.

    The camera's +z points at the target, +x to the right of the image and +y down the image.

    Parameters
    ----------
    eye, target : (3,) array_like
        Camera position and the point it looks at (m).
    up : (3,) array_like
        World direction that appears upwards in the image.

    Returns
    -------
    (4, 4) float64 ndarray
    """
    eye, target, up = (_as_float(v, "vector") for v in (eye, target, up))
    z = target - eye
    if np.linalg.norm(z) < tol.zero:
        raise PoseError("look_at needs eye and target at different positions")
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise PoseError(
            "look_at: the viewing direction is parallel to 'up'; choose another up vector"
        )
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return matrix_from_rotation_translation(np.stack([x, y, z], axis=-1), eye, check=False)


# -- batched primitives (hot paths: plain float64 arrays, no validation) ---------------------------
def inverse(T: FloatArray) -> FloatArray:
    """Inverses ``[R^T, -R^T t]`` of rigid transforms ``T (..., 4, 4)``, ``(..., 4, 4)``."""
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rot_z(theta: FloatArray) -> FloatArray:
    """``(N, 4, 4)`` rotations by ``theta (N,)`` rad about z."""
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros((theta.shape[0], 4, 4))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1] = c, -s, s, c
    R[:, 2, 2] = R[:, 3, 3] = 1.0
    return R


def as_pose_batch(points: FloatArray) -> FloatArray:
    """``(N, 4, 4)`` translations to ``points (N, 3)``."""
    T = np.broadcast_to(np.eye(4), (points.shape[0], 4, 4)).copy()
    T[:, :3, 3] = points
    return T


def exp_so3(w: FloatArray) -> FloatArray:
    """Rotation matrices ``(..., 3, 3)`` of rotation vectors ``w (..., 3)`` (Rodrigues)."""
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    K = np.zeros((*w.shape[:-1], 3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    K = K - np.swapaxes(K, -1, -2)
    safe = np.where(th < 1e-8, 1.0, th)
    a = np.where(th < 1e-8, 1.0, np.sin(safe) / safe)
    b = np.where(th < 1e-8, 0.5, (1.0 - np.cos(safe)) / (safe * safe))
    return np.eye(3) + a * K + b * (K @ K)


def rotation_angle(trace: FloatArray) -> FloatArray:
    """Rotation angles (rad, in ``[0, pi]``) of rotations with the given traces ``(...)``:
    ``arccos((trace - 1) / 2)``, clipped to the domain."""
    return np.arccos(np.clip(0.5 * (trace - 1.0), -1.0, 1.0))


NEAR_PI = 1e-3
"""Angles within this much (rad) of a half turn take :func:`log_so3`'s near-pi branch (outside it
the ordinary formula errs by less than 1e-9 rad)."""


def log_so3(R: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rotation vectors ``(..., 3)`` and angles ``(...)`` (rad) of rotations ``R (..., 3, 3)``.

    The vector is ``th / (2 sin th)`` times the axial vector of ``R - R^T``, whose length
    ``2 sin th`` vanishes at a half turn: within :data:`NEAR_PI` of pi the axis is read from the
    symmetric part instead, ``(R + R^T) / 2 - cos th I = (1 - cos th) n n^T`` (its largest
    column), signed by the axial vector, and the angle is ``atan2(sin th, cos th)``, accurate
    there where ``arccos`` of the trace is not. Away from pi the result is bit-equal to the
    ordinary formula.
    """
    th = rotation_angle(R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2])
    v = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )
    s = np.sin(th)
    scale = np.where(th < 1e-6, 0.5, th / (2.0 * np.where(np.abs(s) < 1e-12, 1e-12, s)))
    w = v * scale[..., None]
    near = th > np.pi - NEAR_PI
    if np.any(near):  # a few rotations, if any: the half-turn branch on them only
        w, th = w.copy(), np.array(th, dtype=np.float64)
        w[near], th[near] = _log_near_pi(R[near], v[near])
    return w, th


def _log_near_pi(R: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rotation vectors ``(K, 3)`` and angles ``(K,)`` of rotations ``R (K, 3, 3)`` near a half
    turn, with ``v (K, 3)`` the axial vectors of ``R - R^T`` (``2 sin th n``)."""
    c = 0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0)
    B = 0.5 * (R + np.swapaxes(R, -1, -2)) - c[:, None, None] * np.eye(3)  # (1 - c) n n^T
    k = np.argmax(np.diagonal(B, axis1=1, axis2=2), axis=1)
    n = np.take_along_axis(B, k[:, None, None], axis=2)[..., 0]  # the largest column
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    sn = np.einsum("ki,ki->k", n, v)  # 2 sin th, signed by the sense of n
    n[sn < 0.0] *= -1.0
    th = np.arctan2(0.5 * np.abs(sn), np.clip(c, -1.0, 1.0))
    return n * th[:, None], th
