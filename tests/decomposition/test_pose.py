"""The gripper pose: eq. (17)-(21) by hand and the grasp-frame convention of DESIGN.md."""

from __future__ import annotations

import numpy as np
import pytest

from gxprob.decomposition.contact_pairs import contact_pairs
from gxprob.decomposition.ellipses import fit_ellipses
from gxprob.decomposition.pose import (
    GRAVITY,
    grasp_from_ellipse,
    grasp_poses,
    paper_axes,
)
from gxprob.errors import DegenerateGeometryError
from gxprob.geometry import se3
from gxprob.geometry.supervoxels import supervoxels
from gxprob.grasp import Grasp
from gxprob.hand import DEFAULT_GRIPPER


def test_eq17_to_eq21_by_hand_with_the_sign_flip():
    c1, c2 = np.array([0.03, 0.0, 0.1]), np.array([-0.03, 0.0, 0.1])
    n = np.array([0.0, -1.0, 0.0])  # the gripper is on the -y side
    ex, ey, ez = paper_axes(c1, c2, n)
    np.testing.assert_allclose(ex, [1, 0, 0])  # eq. (17), normalised
    np.testing.assert_allclose(ez, [0, 1, 0])  # eq. (18): approach along +y
    # eq. (19): e_x x e_z = (0, 0, 1), against gravity, so eq. (20)-(21) flip it
    np.testing.assert_allclose(ey, [0, 0, -1])
    T = grasp_poses(c1, c2, n)
    np.testing.assert_allclose(T[:3, 2], [0, 1, 0])  # +z approach
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1])  # +y along gravity
    np.testing.assert_allclose(T[:3, 0], [1, 0, 0])  # +x = y x z, the closing axis
    np.testing.assert_allclose(T[:3, 3], [0, 0, 0.1])  # between the contacts
    se3.validate_pose(T)


def test_eq17_to_eq21_by_hand_without_the_flip():
    c1, c2 = np.array([0.03, 0.0, 0.1]), np.array([-0.03, 0.0, 0.1])
    ex, ey, ez = paper_axes(c1, c2, [0.0, 1.0, 0.0])
    np.testing.assert_allclose(ex, [1, 0, 0])
    np.testing.assert_allclose(ez, [0, -1, 0])
    np.testing.assert_allclose(ey, [0, 0, -1])  # (1,0,0) x (0,-1,0) = (0,0,-1): with gravity
    T = grasp_poses(c1, c2, [0.0, 1.0, 0.0])
    np.testing.assert_allclose(T[:3, 0], [-1, 0, 0])  # -e_x: the same closing axis
    np.testing.assert_allclose(np.cross(T[:3, 2], T[:3, 0]), T[:3, 1])  # y = z x x


def test_random_poses_are_rigid_and_follow_the_convention():
    rng = np.random.default_rng(0)
    c1, c2 = rng.normal(size=(200, 3)), rng.normal(size=(200, 3))
    n = rng.normal(size=(200, 3))
    T = grasp_poses(c1, c2, n)
    se3.validate_pose(T)
    ex, ey, ez = paper_axes(c1, c2, n)
    np.testing.assert_allclose(T[:, :3, 1], ey)
    np.testing.assert_allclose(T[:, :3, 2], ez)
    assert np.all(T[:, :3, 1] @ GRAVITY >= 0.0)  # eq. (20)-(21)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", T[:, :3, 0], ex)), 1.0)
    n_perp = n - np.einsum("ij,ij->i", n, ex)[:, None] * ex
    n_perp /= np.linalg.norm(n_perp, axis=1, keepdims=True)
    np.testing.assert_allclose(T[:, :3, 2], -n_perp)  # eq. (18)
    np.testing.assert_allclose(T[:, :3, 3], (c1 + c2) / 2)
    np.testing.assert_allclose(np.cross(T[:, :3, 2], T[:, :3, 0]), T[:, :3, 1], atol=1e-12)


def test_degenerate_contacts_raise():
    with pytest.raises(DegenerateGeometryError, match="coincide"):
        paper_axes([0, 0, 0], [0, 0, 0], [0, 1, 0])
    with pytest.raises(DegenerateGeometryError, match="parallel"):
        paper_axes([0.03, 0, 0], [-0.03, 0, 0], [1, 0, 0])


def test_grasp_from_a_real_view(cylinder_pair_view):
    sv = supervoxels(cylinder_pair_view)
    el = fit_ellipses(
        sv.voxel_points,
        contact_pairs(sv, max_width=DEFAULT_GRIPPER.stroke),
        reach=DEFAULT_GRIPPER.finger_length,
    )
    g = grasp_from_ellipse(el, 0, score=0.7, gripper=DEFAULT_GRIPPER)
    assert isinstance(g, Grasp)
    assert 0.0 < g.width <= DEFAULT_GRIPPER.stroke
    assert g.width >= np.linalg.norm(el.contacts[0, 0] - el.contacts[0, 1])
    np.testing.assert_allclose(g.approach, -el.axes[0, 1], atol=1e-12)
    assert abs(g.closing_axis @ el.axes[0, 0]) == pytest.approx(1.0)
    assert g.pose[:3, 1] @ GRAVITY >= 0.0
    # the cylinder (radius 0.03) stands on the origin: the grasp centre is on its axis
    assert np.linalg.norm(g.position[:2]) < 0.01
    assert g.score == 0.7 and g.info["planner"] == "decomposition"
    with pytest.raises(Exception, match="out of range"):
        grasp_from_ellipse(el, len(el), gripper=DEFAULT_GRIPPER)


def test_the_elevation_of_a_grasp_is_that_of_its_ellipse_plane(box_pair_view):
    """Training measures p(phi | g) on trial grasps: their y axis is the ellipse plane's normal."""
    from gxprob.decomposition.elevation import plane_elevation

    sv = supervoxels(box_pair_view)
    el = fit_ellipses(
        sv.voxel_points,
        contact_pairs(sv, max_width=DEFAULT_GRIPPER.stroke),
        reach=DEFAULT_GRIPPER.finger_length,
    )
    poses = np.stack(
        [grasp_from_ellipse(el, i, gripper=DEFAULT_GRIPPER).pose for i in range(len(el))]
    )
    np.testing.assert_allclose(plane_elevation(poses[:, :3, 1]), el.elevation, atol=1e-9)
