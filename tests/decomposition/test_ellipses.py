"""Grasp ellipses: eq. (8)-(9) by hand, the minimal ellipse against closed forms and brute force,
and fits on real two-Kinect views."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.decomposition.contact_pairs import ContactPairs, contact_pairs
from gxprob.decomposition.elevation import ElevationPrior, plane_elevation
from gxprob.decomposition.ellipses import fit_ellipses, fit_score
from gxprob.decomposition.enclosing import minimal_ellipse
from gxprob.decomposition.features import (
    FEATURE_NAMES,
    ROBUSTNESS_COLUMNS,
    ellipse_features,
)
from gxprob.decomposition.regions import ellipse_membership
from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.supervoxels import supervoxels
from gxprob.hand import DEFAULT_GRIPPER


def _pairs(c1, c2) -> ContactPairs:
    c1, c2 = np.atleast_2d(c1).astype(float), np.atleast_2d(c2).astype(float)
    m = len(c1)
    d = (c2 - c1) / np.linalg.norm(c2 - c1, axis=1, keepdims=True)
    return ContactPairs(
        index=np.stack([np.arange(m), np.arange(m) + m], axis=1),
        points=np.stack([c1, c2], axis=1),
        normals=np.stack([-d, d], axis=1),
        angle=np.full(m, math.pi),
        colli=np.full((m, 2), -1.0),
        score=np.ones(m),
    )


def _box_surface(half, step=0.002) -> np.ndarray:
    """Points on the surface of an axis-aligned box of half-extents ``half`` centred at 0."""
    hx, hy, hz = half
    out = []
    for axis in range(3):
        others = [k for k in range(3) if k != axis]
        ga = np.arange(-half[others[0]], half[others[0]] + 1e-9, step)
        gb = np.arange(-half[others[1]], half[others[1]] + 1e-9, step)
        a, b = np.meshgrid(ga, gb, indexing="ij")
        for sign in (-1.0, 1.0):
            p = np.zeros((a.size, 3))
            p[:, others[0]], p[:, others[1]] = a.ravel(), b.ravel()
            p[:, axis] = sign * (hx, hy, hz)[axis]
            out.append(p)
    return np.concatenate(out)


def test_plane_elevation_by_hand():
    w = [[0, 0, 1], [1, 0, 0], [0, 1, 1], [0, 0, -2], [1, 1, math.sqrt(2)]]
    np.testing.assert_allclose(plane_elevation(w), [0, math.pi / 2, math.pi / 4, 0, math.pi / 4])
    with pytest.raises(ValidationError):
        plane_elevation([0.0, 0.0, 0.0])


def test_elevation_prior_bins_and_histogram():
    prior = ElevationPrior(np.array([0.5, 0.3, 0.2]))  # bins of 30 deg
    phi = np.radians([0.0, 29.9, 30.1, 89.0, 90.0])
    np.testing.assert_allclose(prior(phi), [0.5, 0.5, 0.3, 0.2, 0.2])
    np.testing.assert_allclose(ElevationPrior.uniform(4)(phi), 0.25)
    learned = ElevationPrior.from_elevations([0.1, 0.1, 1.5], n_bins=3, pseudo_count=0.0)
    np.testing.assert_allclose(learned.probabilities, [2 / 3, 0.0, 1 / 3])
    smoothed = ElevationPrior.from_elevations([0.1, 0.1, 1.5], n_bins=3, pseudo_count=1.0)
    np.testing.assert_allclose(smoothed.probabilities, [3 / 6, 1 / 6, 2 / 6])
    with pytest.raises(ValidationError, match="sum to 1"):
        ElevationPrior(np.array([0.5, 0.6]))
    with pytest.raises(ValidationError, match="pi/2"):
        ElevationPrior.from_elevations([2.0])


def test_eq9_fit_by_hand():
    p = np.array([0.2, 0.5, 0.3])
    r = np.array([0.03, 0.05, 0.04])
    # size term 1 - (r - 0.03) / 0.02 = [1, 0, 0.5]; fit = 0.5 p + 0.5 size
    np.testing.assert_allclose(fit_score(p, r), [0.6, 0.25, 0.4])
    assert int(np.argmax(fit_score(p, r))) == 0  # eq. (8)
    np.testing.assert_allclose(fit_score(p, r, alpha=1.0), p)
    # invalid candidates are NaN and do not set min_r / max_r
    got = fit_score(np.array([0.2, 0.5, 0.3]), np.array([0.03, np.nan, 0.04]))
    np.testing.assert_allclose(got, [0.6, np.nan, 0.15])
    np.testing.assert_allclose(fit_score([0.1, 0.3], [0.02, 0.02]), [0.55, 0.65])  # equal r: 1
    np.testing.assert_allclose(fit_score([[0.2, 0.2], [0.0, 1.0]], [[1.0, 2.0], [1.0, 2.0]]),
                               [[0.6, 0.1], [0.5, 0.5]])  # fmt: skip


def test_minimal_ellipse_closed_forms():
    t = np.linspace(0.0, 2.0 * math.pi, 721)
    r = 0.03
    circle_u, circle_v = r * np.cos(t), r * np.sin(t)
    # a rectangle of half-sides p, q: the minimal centred ellipse passes through the corners
    p, q = 0.02, 0.05
    rect_u, rect_v = np.array([p, -p, p, -p]), np.array([q, q, -q, -q])
    # contacts farther out than sqrt(2) p bind a: a = 2p, b = q / sqrt(1 - 1/4)
    u = np.r_[circle_u, rect_u, rect_u]
    v = np.r_[circle_v, rect_v, rect_v]
    g = np.r_[np.zeros(len(t)), np.ones(4), np.full(4, 2)].astype(int)
    a, b = minimal_ellipse(u, v, g, [r, p, 2 * p])
    np.testing.assert_allclose(a, [r, math.sqrt(2) * p, 2 * p], rtol=1e-5)
    np.testing.assert_allclose(b, [r, math.sqrt(2) * q, q / math.sqrt(0.75)], rtol=1e-5)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_minimal_ellipse_matches_a_brute_force_search(seed):
    rng = np.random.default_rng(seed)
    u, v = rng.normal(0.0, 0.02, 30), rng.normal(0.0, 0.04, 30)
    half = 0.01
    a, b = minimal_ellipse(u, v, np.zeros(30, dtype=int), [half])
    # brute force: for each a on a fine grid, the least enclosing b; minimise a b
    x_max = max(half, np.abs(u).max())
    grid = x_max * (1.0 + np.geomspace(1e-6, 10.0, 40_000))
    bb = np.max(np.abs(v)[None] / np.sqrt(1.0 - (u[None] / grid[:, None]) ** 2), axis=1)
    best = np.argmin(grid * bb)
    assert a * b == pytest.approx(grid[best] * bb[best], rel=1e-4)
    assert np.all((u / a) ** 2 + (v / b) ** 2 <= 1.0 + 1e-9)  # encloses every point
    assert a >= half


def test_best_plane_of_a_box_section_is_the_thin_one():
    pts = _box_surface((0.025, 0.02, 0.1)) + np.array([0.0, 0.0, 0.1])
    pairs = _pairs([0.025, 0.0, 0.1], [-0.025, 0.0, 0.1])
    el = fit_ellipses(pts, pairs, thickness=0.0011, reach=DEFAULT_GRIPPER.finger_length)
    assert len(el) == 1
    # horizontal section: a 0.05 x 0.04 rectangle, b = sqrt(2) 0.02 through the corners
    assert el.elevation[0] == pytest.approx(0.0, abs=1e-9)
    assert el.b[0] == pytest.approx(math.sqrt(2) * 0.02, rel=0.03)
    assert el.a[0] == pytest.approx(math.sqrt(2) * 0.025, rel=0.03)
    np.testing.assert_allclose(el.centre[0], [0.0, 0.0, 0.1], atol=1e-12)
    np.testing.assert_allclose(el.axes[0, 0], [1.0, 0.0, 0.0], atol=1e-12)  # u = c1 - c2
    # a prior that only allows vertical planes turns the choice
    vertical = np.r_[np.zeros(8), 1.0]
    up = fit_ellipses(
        pts, pairs, thickness=0.0011, elevation_prior=vertical, reach=DEFAULT_GRIPPER.finger_length
    )
    assert up.elevation[0] == pytest.approx(math.pi / 2)
    assert up.b[0] > el.b[0]  # the section through the 0.2 m height is deeper (up to the reach)


def test_prior_as_callable_equals_prior_as_array(cylinder_pair_view):
    sv = supervoxels(cylinder_pair_view)
    cp = contact_pairs(sv, max_width=DEFAULT_GRIPPER.stroke)
    bins = np.array([0.05, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1, 0.2, 0.2])
    as_array = fit_ellipses(
        sv.voxel_points, cp, elevation_prior=bins, reach=DEFAULT_GRIPPER.finger_length
    )
    prior = ElevationPrior(bins)
    as_callable = fit_ellipses(
        sv.voxel_points,
        cp,
        elevation_prior=lambda phi: prior(phi),
        reach=DEFAULT_GRIPPER.finger_length,
    )
    np.testing.assert_array_equal(as_array.fit, as_callable.fit)
    with pytest.raises(ValidationError, match="same shape"):
        fit_ellipses(
            sv.voxel_points,
            cp,
            elevation_prior=lambda phi: np.ones(3),
            reach=DEFAULT_GRIPPER.finger_length,
        )
    with pytest.raises(ValidationError, match="sum to 1"):
        fit_ellipses(
            sv.voxel_points, cp, elevation_prior=[0.5, 0.1], reach=DEFAULT_GRIPPER.finger_length
        )


def test_cylinder_ellipses_are_horizontal_circles_of_its_radius(cylinder_pair_view):
    sv = supervoxels(cylinder_pair_view)
    cp = contact_pairs(sv, max_width=DEFAULT_GRIPPER.stroke)
    el = fit_ellipses(sv.voxel_points, cp, reach=DEFAULT_GRIPPER.finger_length)
    assert len(el) == len(cp) > 0
    r = 0.03
    # noisy Kinect-like depth (about 1-2 mm at 0.6 m): within 25 % of the radius
    np.testing.assert_allclose(el.b, r, rtol=0.25)
    np.testing.assert_allclose(el.a, r, rtol=0.25)
    assert np.all(el.elevation < math.radians(20.0))  # a horizontal cut is the thinnest
    assert np.all(el.a >= el.half_span - 1e-12)
    assert np.all(el.n_points >= 5)
    # the frame is orthonormal and right-handed
    np.testing.assert_allclose(el.axes @ el.axes.transpose(0, 2, 1), np.tile(np.eye(3), (len(el), 1, 1)), atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(np.linalg.det(el.axes), 1.0)
    u = (el.contacts[:, 0] - el.contacts[:, 1]) / np.linalg.norm(
        el.contacts[:, 0] - el.contacts[:, 1], axis=1, keepdims=True
    )
    np.testing.assert_allclose(el.axes[:, 0], u)


def test_approach_side_faces_the_viewpoint():
    pts = _box_surface((0.025, 0.02, 0.1)) + np.array([0.0, 0.0, 0.1])
    pairs = _pairs([0.025, 0.0, 0.1], [-0.025, 0.0, 0.1])
    for vp in ([0.0, 1.0, 0.1], [0.0, -1.0, 0.1]):
        el = fit_ellipses(
            PointCloud(pts, viewpoint=vp),
            pairs,
            thickness=0.0011,
            reach=DEFAULT_GRIPPER.finger_length,
        )
        assert el.axes[0, 1] @ (np.array(vp) - el.centre[0]) > 0.0


def test_a_tilted_approach_comes_from_above_whatever_the_viewpoint():
    pts = _box_surface((0.025, 0.05, 0.015)) + np.array([0.0, 0.0, 0.015])  # a flat box
    pairs = _pairs([0.025, 0.0, 0.015], [-0.025, 0.0, 0.015])
    vertical = np.r_[np.zeros(8), 1.0]  # only vertical planes: v is vertical
    for vp in (None, [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]):
        cloud = PointCloud(pts, viewpoint=vp)
        el = fit_ellipses(
            cloud,
            pairs,
            thickness=0.0011,
            elevation_prior=vertical,
            reach=DEFAULT_GRIPPER.finger_length,
        )
        np.testing.assert_allclose(el.axes[0, 1], [0.0, 0.0, 1.0], atol=1e-9)


def test_no_section_no_ellipse():
    far = np.random.default_rng(0).uniform(1.0, 2.0, (50, 3))  # nothing near the contacts
    el = fit_ellipses(
        far, _pairs([0.02, 0.0, 0.0], [-0.02, 0.0, 0.0]), reach=DEFAULT_GRIPPER.finger_length
    )
    assert el.is_empty and "cross-section" in el.reason
    empty = ContactPairs(np.zeros((0, 2), int), np.zeros((0, 2, 3)), np.zeros((0, 2, 3)),
                         np.zeros(0), np.zeros((0, 2)), np.zeros(0), "no antipodal pair: x")  # fmt: skip
    got = fit_ellipses(far, empty, reach=DEFAULT_GRIPPER.finger_length)
    assert got.is_empty and "no antipodal pair" in got.reason
    with pytest.raises(ValidationError, match="n_planes"):
        fit_ellipses(
            far,
            _pairs([0.02, 0, 0], [-0.02, 0, 0]),
            n_planes=0,
            reach=DEFAULT_GRIPPER.finger_length,
        )


def test_feature_layout():
    assert FEATURE_NAMES == ("a", "b", "elevation", "p_+x", "p_-x", "p_+y", "p_-y", "p_+z", "p_-z")
    pts = _box_surface((0.025, 0.02, 0.1)) + np.array([0.0, 0.0, 0.1])
    el = fit_ellipses(
        pts,
        _pairs([0.025, 0.0, 0.1], [-0.025, 0.0, 0.1]),
        thickness=0.0011,
        reach=DEFAULT_GRIPPER.finger_length,
    )
    p = np.array([[1.0, 0.8, 0.6, 0.4, 0.2, 0.0]])
    f = ellipse_features(el, p)
    assert f.shape == (1, 9)
    np.testing.assert_allclose(f[0, :3], [el.a[0], el.b[0], el.elevation[0]])
    np.testing.assert_allclose(f[:, ROBUSTNESS_COLUMNS], p)
    with pytest.raises(ShapeError):
        ellipse_features(el, p[:, :5])
    with pytest.raises(ValidationError):
        ellipse_features(el, p + 0.5)


def test_ellipse_membership_by_hand():
    pts = _box_surface((0.025, 0.02, 0.1)) + np.array([0.0, 0.0, 0.1])
    el = fit_ellipses(
        pts,
        _pairs([0.025, 0.0, 0.1], [-0.025, 0.0, 0.1]),
        thickness=0.0011,
        reach=DEFAULT_GRIPPER.finger_length,
    )
    a, b = el.a[0], el.b[0]
    c = el.centre[0]
    u, v, w = el.axes[0]
    probe = np.array([c + 0.99 * a * u, c + 1.01 * b * v, c + 0.5 * a * u + 0.009 * w,
                      c + 0.011 * w, c])  # fmt: skip
    m = ellipse_membership(probe, el, half_thickness=0.01).toarray()[:, 0]
    np.testing.assert_array_equal(m, [True, False, True, False, True])
