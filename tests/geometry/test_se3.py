"""Property tests of gxprob.geometry.se3: the SE(3) algebra, xyzw quaternions, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gxprob.errors import PoseError
from gxprob.geometry import se3

ATOL = 1e-9  # float64 algebra on unit rotations and translations of at most 10 m

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
quaternions = (
    arrays(np.float64, 4, elements=st.floats(-1.0, 1.0))
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)
translations = arrays(np.float64, 3, elements=finite)
poses = st.builds(se3.matrix_from_pos_quat, translations, quaternions)
point_sets = arrays(np.float64, st.tuples(st.integers(1, 8), st.just(3)), elements=finite)

settings.register_profile("gxprob-se3", max_examples=60, deadline=None)
settings.load_profile("gxprob-se3")


@given(poses)
def test_compose_with_inverse_is_identity(T):
    np.testing.assert_allclose(se3.compose(T, se3.invert(T)), np.eye(4), atol=ATOL)
    np.testing.assert_allclose(se3.compose(se3.invert(T), T), np.eye(4), atol=ATOL)


@given(poses)
def test_invert_is_an_involution_and_matches_numpy(T):
    np.testing.assert_allclose(se3.invert(se3.invert(T)), T, atol=ATOL)
    np.testing.assert_allclose(se3.invert(T), np.linalg.inv(T), atol=1e-8)


@given(poses, poses, poses)
def test_compose_is_associative(a, b, c):
    left = se3.compose(se3.compose(a, b), c)
    right = se3.compose(a, se3.compose(b, c))
    np.testing.assert_allclose(left, right, atol=1e-8)


@given(poses, poses, point_sets)
def test_apply_agrees_with_compose(a, b, p):
    np.testing.assert_allclose(
        se3.apply(se3.compose(a, b), p), se3.apply(a, se3.apply(b, p)), atol=1e-8
    )


@given(poses, point_sets)
def test_apply_then_inverse_returns_the_points_and_keeps_distances(T, p):
    q = se3.apply(T, p)
    np.testing.assert_allclose(se3.apply(se3.invert(T), q), p, atol=1e-8)
    np.testing.assert_allclose(
        np.linalg.norm(q[:, None] - q[None], axis=-1),
        np.linalg.norm(p[:, None] - p[None], axis=-1),
        atol=1e-8,
    )


@given(poses, point_sets)
def test_apply_matches_homogeneous_product_and_rotate_ignores_translation(T, p):
    homogeneous = (T @ np.c_[p, np.ones(len(p))].T).T[:, :3]
    np.testing.assert_allclose(se3.apply(T, p), homogeneous, atol=1e-9)
    np.testing.assert_allclose(se3.rotate(T, p), p @ T[:3, :3].T, atol=1e-9)


@given(st.lists(poses, min_size=2, max_size=4), st.lists(poses, min_size=2, max_size=4))
def test_batched_compose_and_invert_match_one_at_a_time(As, Bs):
    n = min(len(As), len(Bs))
    A, B = np.stack(As[:n]), np.stack(Bs[:n])
    batch = se3.compose(A, B)
    for i in range(n):
        np.testing.assert_allclose(batch[i], A[i] @ B[i], atol=1e-9)
        np.testing.assert_allclose(se3.invert(A)[i], se3.invert(A[i]), atol=1e-12)


@given(translations, quaternions)
def test_pos_quat_round_trip_xyzw(t, q):
    T = se3.matrix_from_pos_quat(t, q)
    t2, q2 = se3.pos_quat_from_matrix(T)
    np.testing.assert_allclose(t2, t, atol=1e-12)
    assert q2[3] >= 0.0  # canonical hemisphere, w >= 0
    sign = 1.0 if q[3] >= 0.0 else -1.0  # q and -q are the same rotation
    if abs(q[3]) > 1e-6:
        np.testing.assert_allclose(q2, sign * q, atol=1e-7)
    np.testing.assert_allclose(se3.rotation_from_quat(q2), T[:3, :3], atol=1e-9)


@given(poses)
def test_rotation_quat_round_trip(T):
    R = T[:3, :3]
    np.testing.assert_allclose(se3.rotation_from_quat(se3.quat_from_rotation(R)), R, atol=1e-9)


def test_quaternion_order_is_xyzw():
    # 90 degrees about z: q = (0, 0, sin 45, cos 45) in xyzw; R maps x to y and y to -x.
    s = np.sqrt(0.5)
    R = se3.rotation_from_quat([0.0, 0.0, s, s])
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(se3.quat_from_rotation(R), [0.0, 0.0, s, s], atol=1e-12)


def test_rotation_about_axis_matches_hand_computed():
    R = se3.rotation_about_axis([1.0, 0.0, 0.0], np.pi / 2)  # y -> z, z -> -y
    np.testing.assert_allclose(R, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


def test_look_at_follows_the_opencv_convention():
    # Looking along +x with z up: image right is world -y, image down is world -z.
    T = se3.look_at([0.0, 0.0, 0.0], [2.0, 0.0, 0.0])
    np.testing.assert_allclose(T[:3, :3], [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], atol=1e-12)
    with pytest.raises(PoseError, match="parallel"):
        se3.look_at([0, 0, 0], [0, 0, 1])
    with pytest.raises(PoseError, match="different"):
        se3.look_at([1, 1, 1], [1, 1, 1])


@given(poses, st.integers(0, 3), st.integers(0, 3))
def test_validate_pose_rejects_nan_and_inf(T, i, j):
    for bad in (np.nan, np.inf):
        broken = T.copy()
        broken[i, j] = bad
        with pytest.raises(PoseError, match="NaN or inf"):
            se3.validate_pose(broken)


@given(poses, st.floats(1.01, 3.0))
def test_validate_pose_rejects_scaled_and_reflected_rotations(T, scale):
    scaled = T.copy()
    scaled[:3, :3] *= scale
    with pytest.raises(PoseError, match="not a rotation"):
        se3.validate_pose(scaled)
    mirrored = T.copy()
    mirrored[:3, 0] *= -1.0  # orthonormal but det = -1
    with pytest.raises(PoseError, match="not a rotation"):
        se3.validate_pose(mirrored)


@given(poses)
def test_validate_pose_rejects_a_bad_last_row(T):
    broken = T.copy()
    broken[3, 0] = 0.5
    with pytest.raises(PoseError, match="last row"):
        se3.validate_pose(broken)


@pytest.mark.parametrize("shape", [(3, 3), (4, 3), (4,), (2, 4, 3), ()])
def test_validate_pose_rejects_wrong_shapes(shape):
    with pytest.raises(PoseError, match="shape"):
        se3.validate_pose(np.zeros(shape))


def test_validate_pose_rejects_non_numeric_and_accepts_batches():
    with pytest.raises(PoseError, match="numeric"):
        se3.validate_pose([["a"] * 4] * 4)
    assert se3.validate_pose(se3.identity((2, 3))).shape == (2, 3, 4, 4)


@pytest.mark.parametrize("q", [[0.0, 0.0, 0.0, 2.0], [0.0, 0.0, 0.0, 0.0], [np.nan, 0, 0, 1]])
def test_quaternions_must_be_finite_unit_xyzw(q):
    with pytest.raises(PoseError):
        se3.rotation_from_quat(q)
    with pytest.raises(PoseError):
        se3.matrix_from_pos_quat([0.0, 0.0, 0.0], q)


# -- the batched primitives: inverse, exp, log and angle of SO(3) ---------------------------------
def _random_rotvecs(n: int, rng: np.random.Generator, angles: np.ndarray) -> np.ndarray:
    axes = rng.normal(size=(n, 3))
    return axes / np.linalg.norm(axes, axis=1, keepdims=True) * angles[:, None]


def _same_rotvec(w: np.ndarray, ref: np.ndarray, atol: float) -> None:
    """``w`` equals scipy's ``ref`` (either sense at a half turn, where both name one rotation)."""
    half = np.abs(np.linalg.norm(ref, axis=-1) - np.pi) < 1e-12
    err = np.linalg.norm(w - ref, axis=-1)
    err = np.where(half, np.minimum(err, np.linalg.norm(w + ref, axis=-1)), err)
    assert err.max() < atol, err.max()


@pytest.mark.parametrize("gap", [0.0, 1e-6, 1e-3, 0.5 * se3.NEAR_PI, 2.0 * se3.NEAR_PI])
def test_log_so3_matches_scipy_near_a_half_turn(gap):
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(11)
    w0 = _random_rotvecs(500, rng, np.full(500, np.pi - gap))
    R = Rotation.from_rotvec(w0).as_matrix()
    w, th = se3.log_so3(R)
    ref = Rotation.from_matrix(R).as_rotvec()
    _same_rotvec(w, ref, 2e-9)
    np.testing.assert_allclose(th, np.linalg.norm(ref, axis=1), atol=2e-9)
    np.testing.assert_allclose(se3.exp_so3(w), R, atol=2e-9)
    if gap < se3.NEAR_PI:  # the half-turn branch is exact to rounding
        _same_rotvec(w, ref, 1e-14)
        np.testing.assert_allclose(se3.exp_so3(w), R, atol=1e-14)


def test_log_so3_at_exactly_a_half_turn_is_not_the_zero_vector():
    for axis in np.eye(3):  # R = 2 n n^T - I, exactly
        R = 2.0 * np.outer(axis, axis) - np.eye(3)
        w, th = se3.log_so3(R)
        assert th == pytest.approx(np.pi, abs=1e-15)
        np.testing.assert_allclose(np.abs(w), np.pi * axis, atol=1e-15)


def test_log_so3_batched_random_and_near_zero_match_scipy():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(12)
    angles = np.concatenate([rng.uniform(0.0, np.pi, 400), [0.0, 1e-12, 1e-8, 1e-6, 1e-4]])
    w0 = _random_rotvecs(angles.shape[0], rng, angles)
    R = Rotation.from_rotvec(w0).as_matrix()
    w, th = se3.log_so3(R.reshape(15, 27, 3, 3))  # any leading shape
    assert w.shape == (15, 27, 3) and th.shape == (15, 27)
    ref = Rotation.from_matrix(R).as_rotvec()
    _same_rotvec(w.reshape(-1, 3), ref, 1e-9)
    one, th1 = se3.log_so3(R[3])  # one rotation
    assert one.shape == (3,) and th1.shape == ()
    np.testing.assert_array_equal(one, w.reshape(-1, 3)[3])


def test_log_so3_away_from_pi_is_the_ordinary_formula_to_the_bit():
    """The half-turn branch changes nothing elsewhere: the planner's kernels stay bit-identical."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(13)
    angles = rng.uniform(0.0, np.pi - se3.NEAR_PI, 2000)
    R = Rotation.from_rotvec(_random_rotvecs(2000, rng, angles)).as_matrix()
    th = np.arccos(np.clip(0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0), -1.0, 1.0))
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    s = np.sin(th)
    scale = np.where(th < 1e-6, 0.5, th / (2.0 * np.where(np.abs(s) < 1e-12, 1e-12, s)))
    w, got = se3.log_so3(R)
    np.testing.assert_array_equal(got, th)
    np.testing.assert_array_equal(w, v * scale[:, None])


def test_exp_so3_matches_scipy_and_inverts_log():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(14)
    w = _random_rotvecs(300, rng, rng.uniform(0.0, np.pi - 0.01, 300))
    np.testing.assert_allclose(se3.exp_so3(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(se3.log_so3(se3.exp_so3(w))[0], w, atol=1e-9)
    np.testing.assert_array_equal(
        se3.exp_so3(np.zeros((2, 3))), np.broadcast_to(np.eye(3), (2, 3, 3))
    )


def test_rotation_angle_of_traces_and_rot_z():
    theta = np.array([0.0, 0.3, -1.2, np.pi])
    Rz = se3.rot_z(theta)
    got = se3.rotation_angle(np.trace(Rz[:, :3, :3], axis1=1, axis2=2))
    np.testing.assert_allclose(got, np.abs(theta), atol=1e-7)
    assert se3.rotation_angle(np.float64(3.0 + 1e-12)) == 0.0  # clipped to the domain
    # the simulator's form of it, (trace - 1) / 2, is the same float
    t = np.random.default_rng(15).uniform(-1.0, 3.0, 1000)
    np.testing.assert_array_equal(
        se3.rotation_angle(t), np.arccos(np.clip((t - 1.0) / 2.0, -1.0, 1.0))
    )


@given(poses)
def test_inverse_is_invert_to_the_bit(T):
    batch = np.stack([T, T @ T])
    np.testing.assert_array_equal(se3.inverse(batch), se3.invert(batch))
    np.testing.assert_array_equal(se3.inverse(T), se3.invert(T, check=False))


def test_as_pose_batch_translates():
    p = np.arange(6.0).reshape(2, 3)
    T = se3.as_pose_batch(p)
    np.testing.assert_array_equal(T[:, :3, 3], p)
    np.testing.assert_array_equal(T[:, :3, :3], np.broadcast_to(np.eye(3), (2, 3, 3)))


def test_old_se3_kernel_names_warn_and_work():
    import importlib

    with pytest.warns(DeprecationWarning, match="moved"):
        old = importlib.import_module("gxprob.planning.se3_kernel")
    from gxprob.planning import pose_kernels

    assert old is pose_kernels
    for name in ("exp_so3", "log_so3", "inverse", "rotation_angle", "rot_z", "as_pose_batch"):
        with pytest.warns(DeprecationWarning, match=f"gxprob.geometry.se3.{name}"):
            assert getattr(old, name) is getattr(se3, name)
    assert pose_kernels.nms is old.nms
