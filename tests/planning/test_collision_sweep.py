"""The swept hand of ``collision_free(..., sweep=)`` and ``closing_span``
(gxprob.planning.collision) against hand-computed cases and brute-force loops over intermediate
poses and points."""

from __future__ import annotations

import numpy as np
import pytest

from gxprob.errors import ShapeError
from gxprob.geometry.se3 import exp_so3
from gxprob.hand import DEFAULT_GRIPPER, hand_boxes
from gxprob.planning.collision import closing_normal, closing_span, collision_free

G = DEFAULT_GRIPPER
# the default hand in its grasp frame: palm z in [-0.104, -0.044], |x| < 0.1, |y| < 0.035; fingers
# z in [-0.044, 0.01], 0.04 < |x| < 0.052, |y| < 0.01; the closing region |x| < 0.04, |y| < 0.01,
# |z| < 0.01


def _poses(n: int, seed: int, spread: float = 0.05) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = exp_so3(rng.normal(size=(n, 3)) * 2.0)
    T[:, :3, 3] = rng.uniform(-spread, spread, (n, 3))
    return T


def _back(T: np.ndarray, s: float) -> np.ndarray:
    """The poses moved ``s`` back along their approach axis (-z): the pre-grasp."""
    out = T.copy()
    out[:, :3, 3] -= s * T[:, :3, 2]
    return out


def _world(T: np.ndarray, local: np.ndarray) -> np.ndarray:
    return local @ T[:3, :3].T + T[:3, 3]


def _grown_boxes(margin: float, finger_clearance: float) -> tuple[np.ndarray, np.ndarray]:
    """The boxes collision_free tests, as its docstring says: every box shrunk by ``margin`` (grown
    when negative) and the fingers' inner faces moved ``finger_clearance`` towards the centre."""
    b = hand_boxes(G)
    lo, hi = b[:, 0] + margin, b[:, 1] - margin
    lo[1, 0] = b[1, 0, 0] - finger_clearance  # right finger's inner face (x > 0)
    hi[2, 0] = b[2, 1, 0] + finger_clearance  # left finger's inner face (x < 0)
    return lo, hi


def _brute_hits(T, P, sweep, steps, margin, finger_clearance) -> int:
    """Points inside the hand at any of ``steps + 1`` poses evenly spaced on the straight path
    from ``sweep`` back to the grasp. The step (<= 0.012 m below) is shorter than every box's
    length along z (>= 0.054 m), so the union of the placements is the whole swept volume."""
    lo, hi = _grown_boxes(margin, finger_clearance)
    hit = np.zeros(P.shape[0], dtype=bool)
    for j in range(steps + 1):
        Tj = _back(T[None], sweep * j / steps)[0]
        local = (P - Tj[:3, 3]) @ Tj[:3, :3]
        for b in range(3):
            hit |= np.all((local > lo[b]) & (local < hi[b]), axis=1)
    return int(hit.sum())


def _hits(T, P, **kw) -> np.ndarray:
    """The number of colliding points per pose, read off collision_free: hits >= k iff the pose
    is not free with min_hits = k."""
    hits, k = np.zeros(T.shape[0], dtype=int), 1
    while True:
        more = ~collision_free(T, P, None, G, min_hits=k, **kw)
        if not more.any():
            return hits
        hits += more
        k += 1


def test_a_point_between_pregrasp_and_grasp_is_caught_only_by_the_sweep() -> None:
    T = _poses(1, seed=3)
    # pre-grasp 0.12 m back: its palm spans z in [-0.224, -0.164], the grasp's [-0.104, -0.044];
    # a point at z = -0.134 in the palm's footprint lies in neither, but on the path between them
    p = _world(T[0], np.array([[0.07, 0.0, -0.134]]))
    exact = dict(margin=0.0, finger_clearance=0.0, min_hits=1)
    assert collision_free(T, p, None, G, **exact)[0]
    assert collision_free(_back(T, 0.12), p, None, G, **exact)[0]
    assert not collision_free(T, p, None, G, sweep=0.12, **exact)[0]
    # a sweep that stops short of it (palm back face at -0.104 - 0.02 = -0.124) misses it
    assert collision_free(T, p, None, G, sweep=0.02, **exact)[0]
    # the sweep reaches backwards only: the object between the pads and anything ahead of the
    # fingertips stay free
    ahead = _world(T[0], np.array([[0.0, 0.0, -0.02], [0.0, 0.0, 0.03], [0.046, 0.0, 0.02]]))
    assert collision_free(T, ahead, None, G, sweep=0.12, **exact)[0]


@pytest.mark.parametrize(("margin", "finger_clearance"), [(0.0, 0.0), (-0.002, 0.002)])
@pytest.mark.parametrize("sweep", [0.05, 0.12])
def test_sweep_counts_the_points_of_every_intermediate_pose(margin, finger_clearance, sweep):
    rng = np.random.default_rng(0)
    P = rng.uniform(-0.15, 0.15, (400, 3))
    T = _poses(12, seed=1)
    kw = dict(margin=margin, finger_clearance=finger_clearance)
    got = _hits(T, P, sweep=sweep, **kw)
    want = [_brute_hits(T[i], P, sweep, 20, margin, finger_clearance) for i in range(len(T))]
    np.testing.assert_array_equal(got, want)  # exact: no point lies within float32 error of a face
    assert min(want) > 0  # every pose does hit points
    # the sweep adds points over the grasp alone (the path is swept, not only its end)
    assert np.all(got >= _hits(T, P, **kw)) and np.any(got > _hits(T, P, **kw))


def test_the_swept_hand_meets_the_plane_behind_the_grasp() -> None:
    # approach straight up (+z world), grasp at z = 0.2: the lowest box corner is the palm's back
    # face at 0.2 - 0.104 = 0.096 (sweep 0), then 0.096 - sweep; free while it stays above
    # plane_z + clearance = 0.003, i.e. for sweep < 0.093
    up = np.eye(4)[None].copy()
    up[0, 2, 3] = 0.2
    none = np.zeros((0, 3))
    assert collision_free(up, none, 0.0, G, sweep=0.09)[0]
    assert not collision_free(up, none, 0.0, G, sweep=0.096)[0]
    # approaching straight down, the path lies above the grasp: the fingertips (z_tip = 0.01
    # ahead) decide, whatever the sweep
    down = np.eye(4)[None].copy()
    down[0, :3, :3] = np.diag([1.0, -1.0, -1.0])
    down[0, 2, 3] = 0.0145  # fingertips at 0.0045 > 0.003
    assert collision_free(down, none, 0.0, G, sweep=0.5)[0]
    down[0, 2, 3] = 0.0125  # fingertips at 0.0025 < 0.003
    assert not collision_free(down, none, 0.0, G, sweep=0.5)[0]


def _brute_span(T: np.ndarray, P: np.ndarray, width: float) -> tuple[float, float]:
    local = (P - T[:3, 3]) @ T[:3, :3]
    z_tip = 0.5 * G.pad_depth
    lo = np.array([-0.5 * width, -0.5 * G.finger_width, z_tip - G.pad_depth])
    hi = np.array([0.5 * width, 0.5 * G.finger_width, z_tip])
    x = local[np.all((local > lo) & (local < hi), axis=1), 0]
    return (float(x.min()), float(x.max())) if x.size else (np.nan, np.nan)


@pytest.mark.parametrize("width", [None, 0.05])
def test_closing_span_against_a_loop_over_points(width) -> None:
    rng = np.random.default_rng(2)
    # a box's surface, 6 x 4 x 10 cm, 3000 points
    face = rng.integers(0, 3, 3000)
    P = rng.uniform(-1.0, 1.0, (3000, 3))
    P[np.arange(3000), face] = np.sign(P[np.arange(3000), face])
    P *= np.array([0.03, 0.02, 0.05])
    T = _poses(40, seed=5, spread=0.06)
    lo, hi = closing_span(T, P, G, width=width)
    w = G.stroke if width is None else width
    want = np.array([_brute_span(T[i], P, w) for i in range(len(T))])
    np.testing.assert_allclose(lo, want[:, 0], atol=1e-6, equal_nan=True)  # float32 coordinates
    np.testing.assert_allclose(hi, want[:, 1], atol=1e-6, equal_nan=True)
    empty = np.isnan(want[:, 0])
    assert 0 < empty.sum() < len(T)  # both cases occur
    assert np.all(lo[~empty] <= hi[~empty])


def test_closing_span_by_hand() -> None:
    # two walls at x = -0.03 and x = +0.025 (hand frame = world) inside the pads' slab
    y, z = np.meshgrid(np.linspace(-0.009, 0.009, 7), np.linspace(-0.009, 0.009, 7))
    wall = np.c_[np.zeros(y.size), y.ravel(), z.ravel()]
    P = np.concatenate([wall + np.array([-0.03, 0, 0]), wall + np.array([0.025, 0, 0])])
    T = np.tile(np.eye(4), (3, 1, 1))
    T[1, 0, 3] = 0.005  # moved 5 mm along the closing axis: both coordinates 5 mm lower
    T[2, 2, 3] = 0.05  # 5 cm back along the approach: the region lies beyond the walls
    lo, hi = closing_span(T, P, G)
    np.testing.assert_allclose(lo[:2], [-0.03, -0.035], atol=1e-7)
    np.testing.assert_allclose(hi[:2], [0.025, 0.02], atol=1e-7)
    assert np.isnan(lo[2]) and np.isnan(hi[2])
    # a 5.4 cm opening leaves the left wall outside the pads: only the right one
    lo, hi = closing_span(T[:1], P, G, width=0.054)
    np.testing.assert_allclose([lo[0], hi[0]], [0.025, 0.025], atol=1e-7)
    with pytest.raises(ShapeError, match="4, 4"):
        closing_span(np.eye(4), P, G)


def test_closing_span_of_no_points_is_nan() -> None:
    # the docstring: NaN where the closing region is empty; with no points at all it is empty
    lo, hi = closing_span(np.eye(4)[None], np.zeros((0, 3)), G)
    assert np.isnan(lo).all() and np.isnan(hi).all()


def _box_surface(n: int, half: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points on a box's surface (half extents ``half``) and their outward normals."""
    rng = np.random.default_rng(seed)
    face = rng.integers(0, 3, n)
    P = rng.uniform(-1.0, 1.0, (n, 3))
    sign = np.sign(P[np.arange(n), face])
    P[np.arange(n), face] = sign
    N = np.zeros((n, 3))
    N[np.arange(n), face] = sign
    return P * half, N


def test_closing_normal_against_a_loop_over_points() -> None:
    # 40 random hands about a 6 x 4 x 10 cm box: the mean of sign(n . x) n over the points in the
    # closing region whose normals face the closing axis, point by point
    P, N = _box_surface(3000, np.array([0.03, 0.02, 0.05]), seed=2)
    T = _poses(40, seed=5, spread=0.06)
    got = closing_normal(T, P, N, G)
    want = np.full((len(T), 3), np.nan)
    for i in range(len(T)):
        local = (P - T[i, :3, 3]) @ T[i, :3, :3]
        z_tip = 0.5 * G.pad_depth
        lo = np.array([-0.5 * G.stroke, -0.5 * G.finger_width, z_tip - G.pad_depth])
        hi = np.array([0.5 * G.stroke, 0.5 * G.finger_width, z_tip])
        inside = np.all((local > lo) & (local < hi), axis=1)
        c = N[inside] @ T[i, :3, 0]
        face = np.abs(c) >= 0.7
        if face.any():
            s = (np.sign(c[face])[:, None] * N[inside][face]).sum(axis=0)
            want[i] = s / np.linalg.norm(s)
    empty = np.isnan(want[:, 0])
    assert 0 < empty.sum() < len(T)  # both cases occur
    np.testing.assert_allclose(got, want, atol=1e-6, equal_nan=True)


def test_closing_normal_by_hand() -> None:
    # two walls at x = -0.03 and x = +0.025 with normals -x and +x, and a hand turned by 0.2
    # rad about its approach (z): the common normal is +x, seen from the hand as (cos, -sin, 0)
    y, z = np.meshgrid(np.linspace(-0.009, 0.009, 7), np.linspace(-0.009, 0.009, 7))
    wall = np.c_[np.zeros(y.size), y.ravel(), z.ravel()]
    P = np.concatenate([wall + np.array([-0.03, 0, 0]), wall + np.array([0.025, 0, 0])])
    N = np.concatenate([np.tile([-1.0, 0, 0], (y.size, 1)), np.tile([1.0, 0, 0], (y.size, 1))])
    T = np.tile(np.eye(4), (3, 1, 1))
    T[1, :3, :3] = exp_so3(np.array([[0.0, 0.0, 0.2]]))[0]
    T[2, :3, :3] = exp_so3(np.array([[0.0, 0.0, 0.9]]))[0]  # |n . x| = cos 0.9 < 0.7: ignored
    d = closing_normal(T, P, N, G)
    np.testing.assert_allclose(d[:2], [[1.0, 0, 0], [1.0, 0, 0]], atol=1e-12)
    assert np.isnan(d[2]).all()
    flipped = T[:1].copy()
    flipped[0, :3, :2] *= -1.0  # x the other way: the sign follows it
    np.testing.assert_allclose(closing_normal(flipped, P, N, G), [[-1.0, 0, 0]], atol=1e-12)
    with pytest.raises(ShapeError, match="one normal per point"):
        closing_normal(T, P, N[:3], G)
