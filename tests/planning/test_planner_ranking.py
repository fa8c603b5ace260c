"""How the planner re-centres and ranks its candidates (ObjectModel.shifted, contact_centred,
log_lever, robust_log_f2), on the paper2014 pack's view of the cleaning spray cylinder with
hand-built side grasps."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gxprob as gx
from gxprob.geometry.se3 import exp_so3
from gxprob.models.prototypes import PrototypeDictionary
from gxprob.planning.collision import closing_contacts, closing_normal, closing_span
from gxprob.planning.planner import Planner
from gxprob.planning.selection import robust_log_f2

OBJECT = "cleaning spray cylinder"  # 6.8 cm across, upright, seen from (0.8, 0, 0.097)


@pytest.fixture(scope="module")
def planner():
    return _pack_planner(OBJECT, "pour")


def _pack_planner(name: str, task: str) -> Planner:
    """A planner on the paper2014 pack's view of ``name`` for ``task``, built-in dictionary."""
    kb = gx.KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014")
    rec = kb.object(name)
    p = Planner(
        kb.view(rec),
        rec.frame,
        PrototypeDictionary.builtin(),
        kb.task_constraint(task),
        gripper=kb.gripper,
    )
    kb.close()
    return p


def _side(height: float, azimuth: float = 0.0, centre=(0.0, 0.0)) -> np.ndarray:
    """A hand approaching the vertical line through ``centre`` horizontally from ``azimuth``
    (0: from +x, the camera's side), closing horizontally."""
    T = np.eye(4)
    T[:3, 2] = (-math.cos(azimuth), -math.sin(azimuth), 0.0)
    T[:3, 0] = (-math.sin(azimuth), math.cos(azimuth), 0.0)
    T[:3, 1] = np.cross(T[:3, 2], T[:3, 0])
    T[:3, 3] = (centre[0], centre[1], height)
    return T


def _with(planner: Planner, **changes) -> Planner:
    """A shallow copy of the planner with other selection settings (the planner itself stays as
    it is)."""
    p = copy.copy(planner)
    p.target = copy.copy(planner.target)
    cfg = planner.config
    p.config = p.target.config = dataclasses.replace(
        cfg, selection=dataclasses.replace(cfg.selection, **changes)
    )
    p.target.model = copy.copy(planner.model)
    p.target.model.config = p.config
    return p


def _robust(p: Planner, *args):
    """The ranking's jittered log f2 on ``p``'s target with ``p``'s selection settings."""
    return robust_log_f2(p.target, *args, p.config.selection)


def test_shifted_keeps_the_fraction_and_moves_along_the_closing_axis(planner) -> None:
    rng = np.random.default_rng(0)
    T = np.tile(np.eye(4), (50, 1, 1))
    T[:, :3, :3] = exp_so3(2.0 * rng.normal(size=(50, 3)))  # closing axes at any angle to m
    T[:, :3, 3] = planner.frame.centroid + rng.uniform(-0.05, 0.05, (50, 3))
    s = rng.uniform(-0.01, 0.01, 50)
    before = T.copy()
    out = planner.model.shifted(T, s)
    np.testing.assert_array_equal(T, before)  # the input is left alone
    np.testing.assert_array_equal(out[:, :3, :3], T[:, :3, :3])
    frac = planner.frame.fraction
    np.testing.assert_allclose(frac(out[:, :3, 3]), frac(T[:, :3, 3]), atol=1e-9)
    # the move is s x less its part along m: hand formula
    m, x, d = planner.frame.main_axis, T[:, :3, 0], out[:, :3, 3] - T[:, :3, 3]
    np.testing.assert_allclose(d, s[:, None] * (x - (x @ m)[:, None] * m), atol=1e-15)
    np.testing.assert_allclose(np.einsum("mi,mi->m", d, x), s * (1.0 - (x @ m) ** 2), atol=1e-15)
    # a closing axis across the main axis moves by the whole shift
    side = np.array([_side(0.1, a) for a in (0.0, 1.0)])
    side[:, :3, 0] -= (side[:, :3, 0] @ m)[:, None] * m  # exactly perpendicular to m
    side[:, :3, 0] /= np.linalg.norm(side[:, :3, 0], axis=1, keepdims=True)
    moved = planner.model.shifted(side, np.array([0.004, -0.007]))
    np.testing.assert_allclose(
        moved[:, :3, 3] - side[:, :3, 3],
        np.array([0.004, -0.007])[:, None] * side[:, :3, 0],
        atol=1e-15,
    )


def test_centred_closing_lines_cross_the_axis_line(planner) -> None:
    # with the model's axis the frame's own (no snap), a centred closing line meets the axis line
    # through section_centre exactly (its offset across the axis, along the closing axis, is 0),
    # the fraction stays, and closing axes within 60 degrees of the axis are left alone
    model = copy.copy(planner.model)
    model.axis = planner.frame.main_axis
    rng = np.random.default_rng(3)
    T = np.tile(np.eye(4), (200, 1, 1))
    T[:, :3, :3] = exp_so3(2.0 * rng.normal(size=(200, 3)))
    T[:, :3, 3] = planner.frame.centroid + rng.uniform(-0.03, 0.03, (200, 3))
    C = model.centred(T)
    m, x = model.axis, T[:, :3, 0]
    x_perp = x - (x @ m)[:, None] * m
    across = np.abs(x @ m) < 0.5
    assert 20 < across.sum() < 180  # both kinds of pose occur
    before = np.einsum("mi,mi->m", T[:, :3, 3] - model.section_centre, x_perp)
    after = np.einsum("mi,mi->m", C[:, :3, 3] - model.section_centre, x_perp)
    assert np.abs(before[across]).max() > 0.01  # the test can fail
    np.testing.assert_allclose(after[across], 0.0, atol=1e-12)
    np.testing.assert_array_equal(C[~across], T[~across])
    frac = planner.frame.fraction
    np.testing.assert_allclose(frac(C[:, :3, 3]), frac(T[:, :3, 3]), atol=1e-9)


def test_contact_centred_pads_stand_equally_far_from_the_surface(planner) -> None:
    cloud = planner.model.points
    T = np.array([_side(h) for h in (0.06, 0.08, 0.1, 0.12, 0.13)])
    # facing the camera the closing region spans |x| < 3.43 cm of the noisy completed cloud
    # (3.6-3.95 cm from other azimuths); off by 4 mm either way along the closing axis both walls
    # stay between the open pads (4 cm), so centring on them is exact up to float32
    off = T.copy()
    off[:, :3, 3] += np.where(np.arange(len(T)) % 2, 0.004, -0.004)[:, None] * T[:, :3, 0]
    lo, hi = closing_span(off, cloud, planner.gripper)
    assert np.all(np.abs(lo + hi) > 0.0075)  # the offset shows: the test can fail
    C = planner.model.contact_centred(off)
    lo, hi = closing_span(C, cloud, planner.gripper)
    assert np.all(np.abs(lo + hi) < 1e-3)  # equidistant within 1 mm (measured < 1e-7 m)
    assert np.all(hi - lo > 0.06)  # still across the whole object
    np.testing.assert_allclose(
        planner.frame.fraction(C[:, :3, 3]), planner.frame.fraction(off[:, :3, 3]), atol=1e-9
    )
    # a hand that closes on nothing stays where it is
    away = _side(1.0)[None]
    np.testing.assert_array_equal(planner.model.contact_centred(away), away)


def test_contact_centred_does_not_pull_the_hand_onto_one_wall(planner) -> None:
    # 8 mm off along the closing axis one wall leaves the open pads' region and only the other
    # is in it: centring on that one wall alone moved the hand 2.5 cm, onto it (a found bug).
    # Now the hand moves only when surface lies on both sides of its centre, by at most the
    # slack the open pads leave around the span they see.
    cloud = planner.model.points
    T = np.array([_side(h) for h in (0.06, 0.08, 0.1, 0.12)])
    off = T.copy()
    off[:, :3, 3] += 0.008 * T[:, :3, 0]
    lo, hi = closing_span(off, cloud, planner.gripper)
    C = planner.model.contact_centred(off)
    moved = np.linalg.norm(C[:, :3, 3] - off[:, :3, 3], axis=1)
    slack = np.clip(0.5 * planner.gripper.stroke - 0.5 * (hi - lo), 0.0, None)
    one_sided = (lo >= 0.0) | (hi <= 0.0)
    assert np.all(moved[one_sided] == 0.0)
    assert np.all(moved <= slack + 1e-9)  # never past the slack
    assert np.all(moved < 0.01)  # not the 2.5 cm of the bug


def test_log_lever_ignores_offsets_along_the_main_axis_for_a_tilted_closing_axis(planner) -> None:
    # x 45 degrees up from the section plane; the centroid lies on the closing line moved along
    # the main axis (which the task fixes): no lever. Moved 1 cm across both, a lever of 1 cm.
    c = planner.model.points.mean(axis=0)
    m = planner.frame.main_axis
    u = np.cross(m, [1.0, 0.0, 0.0]) if abs(m[0]) < 0.9 else np.cross(m, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    x = (u + m) / np.sqrt(2.0)
    n = np.cross(x, m)
    n /= np.linalg.norm(n)  # normal to the plane of x and m
    T = np.eye(4)[None].repeat(2, axis=0)
    for k in range(2):
        T[k, :3, 0], T[k, :3, 1] = x, n
        T[k, :3, 2] = np.cross(x, n)
    T[0, :3, 3] = c - 0.01 * m + 0.02 * x  # centroid = point + 0.01 m + along the line
    T[1, :3, 3] = c - 0.01 * m + 0.01 * n
    a2 = -2.0 * planner.model.log_lever(T) * planner.config.selection.lever_scale**2
    np.testing.assert_allclose(np.sqrt(a2), [0.0, 0.01], atol=1e-9)


def test_axis_miss_is_the_distance_between_the_two_lines(planner) -> None:
    # brute force: the closest pair of points of the closing line and the axis line on 1 mm
    # grids (the distance is flat at its minimum: the grid adds well under the 0.1 mm
    # tolerance); and a closing axis along the object's axis, by hand
    model = planner.model
    a, m = model.section_centre, model.axis
    rng = np.random.default_rng(3)
    T = np.tile(np.eye(4), (6, 1, 1))
    T[:, :3, :3] = exp_so3(rng.normal(size=(6, 3)))
    T[:, :3, 3] = a + rng.uniform(-0.03, 0.03, (6, 3))
    lam = np.linspace(-0.3, 0.3, 6001)
    brute = []
    for P in T:
        line = P[:3, 3] + lam[:, None] * P[:3, 0]  # (L, 3)
        axis = a + lam[:, None] * m
        brute.append(np.min(np.linalg.norm(line[::10, None] - axis[None, ::10], axis=-1)))
    np.testing.assert_allclose(model.axis_miss(T), brute, atol=1e-4)
    along = np.eye(4)[None].copy()
    along[0, :3, 0] = m
    along[0, :3, 1] = np.cross(m, [1.0, 0.0, 0.0]) / np.linalg.norm(np.cross(m, [1.0, 0.0, 0.0]))
    along[0, :3, 2] = np.cross(along[0, :3, 0], along[0, :3, 1])
    along[0, :3, 3] = a + 0.02 * along[0, :3, 1] + 0.05 * m
    np.testing.assert_allclose(model.axis_miss(along), [0.02], atol=1e-12)


def test_log_lever_by_hand_and_by_brute_force(planner) -> None:
    c = planner.model.points.mean(axis=0)
    m = planner.frame.main_axis
    rng = np.random.default_rng(1)
    rows, want, brute = [], [], []
    lam = np.linspace(-0.3, 0.3, 6001)[:, None]  # 0.1 mm grids along both lines
    for beta in (0.0, 0.01, 0.02, 0.03, -0.02):
        x = np.cross(m, rng.normal(size=3))
        x /= np.linalg.norm(x)  # a closing axis across the main axis
        b = np.cross(x, m)
        T = np.eye(4)
        T[:3, :3] = np.stack([x, m, b], axis=1)  # right-handed: det = |x cross m|^2 = 1
        alpha, gamma = rng.uniform(-0.05, 0.05, 2)  # along the closing axis and the main axis
        T[:3, 3] = c - alpha * x - beta * b - gamma * m
        rows.append(T)
        want.append(-(beta**2) / (2.0 * 0.03**2))  # lever_scale = 0.03
        # brute force: the distance from the centroid, moved anywhere along m (the task fixes
        # the height), to the closing-axis line
        line = T[:3, 3] + lam * x
        dist = min(np.linalg.norm(line - (c + g * m), axis=1).min() for g in lam[::10, 0])
        brute.append(-(dist**2) / (2.0 * 0.03**2))
    got = planner.model.log_lever(np.array(rows))
    np.testing.assert_allclose(got, want, atol=1e-12)  # -0, -1/18, -2/9, -1/2, -2/9
    np.testing.assert_allclose(got, brute, atol=1e-3)  # the grids' resolution
    assert np.all(_with(planner, lever_scale=0.0).model.log_lever(np.array(rows)) == 0.0)


def _slab(T: np.ndarray, z: float, lateral=(-0.03, 0.03)) -> np.ndarray:
    """A 16 x 6 cm sheet of points, 2 mm apart, across the hand ``T``'s approach at its local
    ``z``, spanning ``lateral`` along its y axis."""
    x, y = np.meshgrid(np.arange(-0.08, 0.0801, 0.002), np.arange(*lateral, 0.002))
    local = np.c_[x.ravel(), y.ravel(), np.full(x.size, z)]
    return local @ T[:3, :3].T + T[:3, 3]


def _add(planner: Planner, points: np.ndarray) -> Planner:
    p = copy.copy(planner)
    p.target = copy.copy(planner.target)
    p.target.model = copy.copy(planner.model)
    p.model.points = np.concatenate([planner.model.points, points])
    p.model.normals = np.concatenate([planner.model.normals, np.ones_like(points)])
    return p


def test_robust_log_f2_is_seeded_and_punishes_jittered_collisions(planner) -> None:
    T = np.array([_side(0.06), _side(0.12), _side(0.14)])
    # the prototype that favours the lower grasp most over the upper one (both feasible)
    n = len(planner.dictionary)
    _, f2_all = planner.target.evaluate(np.repeat(T[:2], n, axis=0), np.tile(np.arange(n), 2))
    lower, upper = f2_all[:n], f2_all[n:]
    ok = np.isfinite(lower) & np.isfinite(upper)
    gap = np.where(ok, np.where(ok, lower, 0.0) - np.where(ok, upper, 0.0), -np.inf)
    ids = np.full(3, int(np.argmax(gap)), dtype=np.int64)
    _, lf2 = planner.target.evaluate(T, ids)
    assert np.isfinite(lf2[:2]).all() and not np.isfinite(lf2[2])  # 0.14 m: not feasible
    r = _robust(planner, T, ids, lf2, np.random.default_rng(7))
    np.testing.assert_array_equal(r, _robust(planner, T, ids, lf2, np.random.default_rng(7)))
    assert np.all(r[:2] != _robust(planner, T, ids, lf2, np.random.default_rng(8))[:2])
    assert r[2] == -np.inf  # an infeasible pose stays so
    # a sheet 1.5 mm behind the 0.06 m hand's swept palm (its back face, grown by the clearance,
    # at local z = -0.104 - 0.05 - 0.002), below the height of the 0.12 m hand: the pose itself
    # is free, most jittered copies (2 mm, 0.05 rad) hit the sheet
    sheet = _slab(T[0], -0.1575, lateral=(0.01, 0.035))  # local +y is world down
    near = _add(planner, sheet)
    _, lf2_near = near.target.evaluate(T, ids)
    np.testing.assert_array_equal(lf2_near, lf2)  # both grasps stay feasible
    rn = _robust(near, T, ids, lf2, np.random.default_rng(7))
    assert abs(r[0] - r[1]) < 0.5 and rn[0] < rn[1]  # about level before, the sheet sinks r[0]
    np.testing.assert_allclose(rn[1], r[1], atol=1e-12)  # the 0.12 m hand's copies clear it
    # each copy keeps at least robust_infeasible = 1e-3 of its f2, and most lose it (> 1 nat)
    assert r[0] + math.log(1e-3) - 1e-9 <= rn[0] < r[0] - 1.0
    # moved 10 cm further back, clear of every copy: the ranking is the sheet-less one
    far = _add(planner, _slab(T[0], -0.2575, lateral=(0.01, 0.035)))
    np.testing.assert_allclose(_robust(far, T, ids, lf2, np.random.default_rng(7)), r, atol=1e-12)
    # with infeasible copies counted in full, feasibility no longer enters the ranking
    lenient = [_with(p, robust_infeasible=1.0) for p in (planner, near)]
    a, b = (_robust(p, T, ids, lf2, np.random.default_rng(7)) for p in lenient)
    np.testing.assert_allclose(b, a, atol=1e-12)
    assert a[0] > rn[0] + 1.0


def test_aligned_turns_the_closing_axis_onto_a_box_face() -> None:
    # the salt cuboid's pack view (a box 0.4 rad off the camera): side grasps at mid-height,
    # closing across its thinnest extent, each turned 0.25 rad off square about its approach.
    # Aligned, the closing axis lies along the faces' mean normal (closing_normal), the origin
    # stays, the turn is the smallest one (about x cross d), and beyond align_max nothing turns
    box = _pack_planner("salt cuboid", "shake")
    assert not box.model.round_section
    thin = box.frame.axes[:, 2]  # the box's thinnest axis, horizontal
    up = np.array([0.0, 0.0, 1.0])
    T = []
    for sign, turn in ((1.0, 0.25), (-1.0, -0.25), (1.0, 0.0)):
        x = sign * thin
        z = np.cross(up, x)  # approach horizontal, across the thin axis
        z /= np.linalg.norm(z)
        x = np.cross(np.cross(z, x), z)  # x in the horizontal plane, square to z
        x /= np.linalg.norm(x)
        R = np.c_[x, np.cross(z, x), z]
        R = R @ exp_so3(np.array([[0.0, 0.0, turn]]))[0]  # turned about the approach
        T.append(np.r_[np.c_[R, box.frame.centroid], [[0, 0, 0, 1]]])
    T = np.array(T)
    A = box.model.aligned(T)
    d = closing_normal(T, box.model.points, box.model.normals, box.gripper)
    np.testing.assert_allclose(A[:, :3, 0], d, atol=1e-9)
    np.testing.assert_allclose(A[:, :3, 3], T[:, :3, 3], atol=0.0)
    # squared on the face: within 3 degrees of the box's thin axis (measured < 1 degree)
    assert np.all(np.abs(A[:, :3, 0] @ thin) > math.cos(math.radians(3.0)))
    assert np.all(np.abs(T[:2, :3, 0] @ thin) < math.cos(0.24))  # the test can fail
    # the smallest turn: the relative rotation's axis is x cross d
    for i in range(2):
        rel = Rotation.from_matrix(A[i, :3, :3] @ T[i, :3, :3].T).as_rotvec()
        k = np.cross(T[i, :3, 0], d[i])
        np.testing.assert_allclose(rel / np.linalg.norm(rel), k / np.linalg.norm(k), atol=1e-9)
    still = _with(box, align_max=0.1).model.aligned(T)
    np.testing.assert_array_equal(still[:2], T[:2])  # 0.25 rad > 0.1: left alone
    np.testing.assert_array_equal(_with(box, align_max=0.0).model.aligned(T), T)


def test_aligned_leaves_a_round_section_alone(planner) -> None:
    # the spray cylinder: its centring points the closing axis at the axis line already
    assert planner.model.round_section
    T = np.array([_side(0.08), _side(0.1, azimuth=0.3)])
    np.testing.assert_array_equal(planner.model.aligned(T), T)


def test_advanced_moves_along_the_approach_and_keeps_the_fraction(planner) -> None:
    # a horizontal approach moves by the full distance; one tilted 0.3 rad down moves by the
    # distance less its part along the (vertical) main axis, so the fraction stays
    T = np.array([_side(0.1), _side(0.1)])
    c, s = math.cos(0.3), math.sin(0.3)
    T[1, :3, :3] = T[1, :3, :3] @ np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    A = planner.model.advanced(T, 0.008)
    m = planner.frame.main_axis
    move = 0.008 * T[:, :3, 2]
    move -= (move @ m)[:, None] * m  # by hand: the approach step less its main-axis part
    np.testing.assert_allclose(A[:, :3, 3] - T[:, :3, 3], move, atol=1e-15)
    np.testing.assert_array_equal(A[:, :3, :3], T[:, :3, :3])
    assert abs(T[1, :3, 2] @ m) > 0.25  # the tilt shows: the projection matters
    np.testing.assert_allclose(
        planner.frame.fraction(A[:, :3, 3]), planner.frame.fraction(T[:, :3, 3]), atol=1e-12
    )


def test_relaxed_closing_test_asks_for_surface_on_both_sides(planner) -> None:
    # the relaxed test (no normals asked) still refuses a hand whose centre lies beyond the
    # surface: moved 5 cm along its closing axis, the 3.4 cm cylinder lies on one side only
    T = np.array([_side(0.1), _side(0.1)])
    T[1, :3, 3] += 0.05 * T[1, :3, 0]
    model = planner.model
    count, _, _ = closing_contacts(T, model.points, model.normals, model.gripper)
    assert np.all(count >= model.config.feasibility.min_closing_points)  # both close on enough
    lo, hi = closing_span(T, model.points, model.gripper)
    assert lo[0] < 0.0 < hi[0] and hi[1] < 0.0  # by hand: the surface's side of the centre
    np.testing.assert_array_equal(model.antipodal(T, relaxed=True), [True, False])


def test_the_callers_candidates_join_the_selection(planner) -> None:
    from gxprob.errors import ValidationError

    top = planner.plan(k=1, proposals=128, seed=0)
    z0 = float(top.poses[0, 2, 3])
    # a feasible side grasp 4 cm above or below the planner's pick, and one inside the object
    heights = [z0 + d for d in (-0.04, 0.04)]
    sides = np.stack([_side(h) for h in heights] + [_side(z0, centre=(0.0, 0.0))])
    sides[2, :3, 3] = planner.frame.centroid  # the hand's centre at the object's: it collides
    lf1, lf2 = planner.target.evaluate(sides, np.zeros(3, dtype=np.int64))
    good = int(np.flatnonzero(np.isfinite(lf1 + lf2))[0])
    assert not np.isfinite(lf2[2])
    want = float(sides[good, 2, 3])

    def prior(poses: np.ndarray, ids: np.ndarray) -> np.ndarray:  # the evidence: only there
        return np.where(np.abs(poses[:, 2, 3] - want) < 0.01, 0.0, -30.0)

    p = copy.copy(planner)
    p.target = planner.target.with_prior(prior, (sides[[good, 2]], np.zeros(2, dtype=np.int64)))
    got = p.plan(k=1, proposals=128, seed=0)
    assert abs(float(got.poses[0, 2, 3]) - want) < 0.01  # the caller's grasp, re-centred
    assert got.f2[0] > 0.0  # and feasible: the colliding one never ranks
    with pytest.raises(ValidationError, match="prototype id"):
        planner.target.with_prior(prior, (sides[:2], np.array([0, 10**6])))
    assert planner.target.candidates is None  # with_prior returns a new target


def test_the_evidence_ranks_inside_the_trust_window_by_hand() -> None:
    from gxprob.planning.config import SelectionConfig
    from gxprob.planning.selection import trusted

    cfg = SelectionConfig(trust_window=3.0, trust_tiebreak=0.05)
    r = np.array([10.0, 9.0, 8.5, 5.0, -np.inf])
    lp = np.log([0.2, 0.5, 0.5, 0.9, 0.9])
    got = trusted(r, lp, cfg)
    # by hand: min(r - 10 + 3, 0) + 0.05 r + log P
    want = [0.5 + math.log(0.2), 0.45 + math.log(0.5), 0.425 + math.log(0.5)]
    want += [-2.0 + 0.25 + math.log(0.9), -np.inf]
    np.testing.assert_allclose(got, want)
    # inside the window success decides (the grasp that failed ranks below), then the model
    assert np.argsort(-got)[:3].tolist() == [1, 2, 0]
    # an equal P keeps the model's order, whatever the window
    same = trusted(r, np.full(5, math.log(0.5)), cfg)
    assert np.argsort(-same, kind="stable").tolist() == np.argsort(-r, kind="stable").tolist()
    # nothing finite: the sum as it is
    assert np.all(np.isneginf(trusted(np.full(2, -np.inf), np.zeros(2), cfg)))
