"""The planner's picture of an object from one partial view, and the feasibility of a hand pose.

:class:`ObjectModel` holds what the view says about the object beyond its visible surface: the axis
(snapped to the support when nearly aligned, :func:`~gxprob.planning.section.support_axis`), the
centre of its section (:func:`~gxprob.planning.section.axis_point`), the completed cloud the hand
must clear (the view and its half turn about that centre, slice by slice where the axis bends,
without the points the camera saw through: :mod:`.completion`, :mod:`.section`), and the support
plane. Its tests are the factor ``1[x feasible]`` of the planner's target: the open hand clears the
completed cloud and the plane along its approach (:func:`~gxprob.planning.collision.collision_free`)
and its pads close on antipodal contacts (:func:`~gxprob.planning.collision.closing_contacts`).
It also moves candidate poses so that they are centred on the object, and measures the lever of
the object's weight about their closing axis (both used by the planner's final ranking).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.se3 import rotation_about_axis
from gxprob.hand import GripperSpec
from gxprob.planning.antipodal import WallIndex
from gxprob.planning.collision import (
    closing_contacts,
    closing_normal,
    closing_span,
    collision_free,
    symmetric_completion,
)
from gxprob.planning.completion import occluded
from gxprob.planning.config import PlannerConfig
from gxprob.planning.hand_cloud import HandCloud
from gxprob.planning.section import axis_point, slice_centres, support_axis

__all__ = ["ObjectModel"]

FloatArray = NDArray[np.float64]


class ObjectModel:
    """What the planner knows of the object from one view (world frame, m).

    Parameters
    ----------
    cloud : PointCloud
        The view, with normals and (for the completion) a viewpoint.
    frame : ObjectFrame
        Its object frame.
    kernels : ((K, 3) array, (K, 3) array)
        Points and normals of the view's surface density (the section centre is found on them).
    gripper : GripperSpec
    config : PlannerConfig
    plane_z : float, optional
        Height of the support plane; by default the bottom of the completed object.

    Attributes
    ----------
    axis : (3,) array
        The object's axis for the completion and the centring.
    section_centre : (3,) array
        A point on that axis (the centre of the section).
    round_section : bool
        Whether the section is round (the flank normals meet).
    points, normals : (P, 3) arrays
        The completed cloud the hand must clear, and its outward normals.
    plane_z : float
        The support plane's height.
    """

    def __init__(
        self,
        cloud: PointCloud,
        frame: ObjectFrame,
        kernels: tuple[FloatArray, FloatArray],
        gripper: GripperSpec,
        config: PlannerConfig,
        plane_z: float | None = None,
    ) -> None:
        self.config = config
        cfg = config.feasibility
        self.frame, self.gripper = frame, gripper
        # the hand must clear the visible surface and its guessed far side: a half turn about
        # the centre of the object's section, estimated from the view (.section.axis_point)
        # the object rests on the support: its axis is vertical or horizontal when nearly so
        self.axis = support_axis(frame.main_axis, snap=cfg.axis_snap)
        self.section_centre, self.round_section = axis_point(
            kernels[0], kernels[1], frame, cloud.viewpoint, axis=self.axis
        )
        centres = self.section_centre
        if cfg.sliced and not self.round_section:  # a bent or stepped axis, slice by slice
            centres = slice_centres(cloud.points, cloud.viewpoint, self.axis, self.section_centre)
        hidden, normals = symmetric_completion(cloud.points, centres, self.axis, cloud.normals)
        if cfg.visibility and cloud.viewpoint is not None:  # drop guesses the camera saw through
            seen = np.ones(hidden.shape[0], dtype=bool)
            guess = slice(cloud.points.shape[0], None)
            seen[guess] = occluded(hidden[guess], cloud.points, cloud.viewpoint)
            hidden, normals = hidden[seen], normals[seen]
        completed = PointCloud(hidden, normals).voxel_down_sample(cfg.collision_voxel)
        # isolated points (flying pixels at depth edges) are noise, not surface
        P = completed.points
        near = cKDTree(P).query_ball_point(P, 2.5 * cfg.collision_voxel, return_length=True)
        keep = near >= 4
        self.points, self.normals = P[keep], completed.normals[keep]
        # the support: given, or the bottom of the completed object (a low, rounded object such
        # as a banana hides its underside, and its lowest visible point sits a centimetre up)
        lowest_seen = float(cloud.points[:, 2].min())
        low = min(lowest_seen, float(P[keep, 2].min())) if keep.any() else lowest_seen
        if cfg.support_relief is not None:  # a guess mirrored below the support is not the support
            low = max(low, lowest_seen - cfg.support_relief)
        self.plane_z = low if plane_z is None else float(plane_z)
        self._walls: dict[float, WallIndex] = {}
        self._hand: tuple[FloatArray, HandCloud] | None = None

    def wall_index(self, radius: float = 0.003) -> WallIndex:
        """The antipodal sampler's neighbour queries on :attr:`points` within ``radius`` (m),
        built on first use and kept (the escalated and relaxed searches march the same cloud;
        rebuilt when :attr:`points` is replaced)."""
        index = self._walls.get(float(radius))
        if index is None or index.points is not self.points:
            index = self._walls[float(radius)] = WallIndex(self.points, radius)
        return index

    @property
    def _hand_cloud(self) -> HandCloud:
        """:attr:`points` with what the collision tests derive from them alone (their order
        along the principal axis, the nested subsets), kept for every test of this cloud
        (rebuilt when :attr:`points` is replaced)."""
        if self._hand is None or self._hand[0] is not self.points:
            self._hand = (self.points, HandCloud(self.points))
        return self._hand[1]

    def feasible(self, poses: FloatArray, *, relaxed: bool = False) -> NDArray[np.bool_]:
        """``(M,)`` True where the open hand clears the completed cloud at the grasp and at the
        pre-grasp and closes on antipodal contacts (the factors of the target beyond f1 f2);
        ``relaxed``: on the surface only (:meth:`antipodal`)."""
        ok = self.clear(poses)  # each test runs on the poses that passed the ones before
        if np.any(ok):
            ok[ok] = self.antipodal(poses[ok], relaxed=relaxed)
        return ok

    def clear(self, poses: FloatArray) -> NDArray[np.bool_]:
        """``(M,)`` True where the open hand clears the completed cloud and the plane all along
        its straight approach from the pre-grasp (``pregrasp`` back) to the grasp."""
        return collision_free(
            poses,
            self._hand_cloud,
            self.plane_z,
            self.gripper,
            margin=-self.config.feasibility.hand_clearance,
            finger_clearance=self.config.feasibility.finger_clearance,
            min_hits=self.config.feasibility.min_hits,
            sweep=self.config.feasibility.pregrasp,
        )

    def antipodal(self, poses: FloatArray, *, relaxed: bool = False) -> NDArray[np.bool_]:
        """``(M,)`` True where the closing pads meet the completed surface within the friction
        cone on both sides (:func:`~gxprob.planning.collision.closing_contacts`). Relaxed (the
        completion's far side is a poor guess), the normals are not asked, but the surface in the
        closing region must still lie on both sides of the grasp centre
        (:func:`~gxprob.planning.collision.closing_span`): a hand whose centre is beyond the
        surface closes one pad on it and the other on air, and pushes the object away."""
        count, left, right = closing_contacts(poses, self._hand_cloud, self.normals, self.gripper)
        closes = count >= self.config.feasibility.min_closing_points
        if relaxed:
            if not np.any(closes):
                return closes
            lo, hi = closing_span(poses[closes], self._hand_cloud, self.gripper)
            closes[closes] = (lo < 0.0) & (hi > 0.0)
            return closes
        cos = math.cos(math.atan(self.config.feasibility.friction))
        return closes & (left >= cos) & (right >= cos)

    def centred(self, poses: FloatArray) -> FloatArray:
        """Poses shifted along their closing axis (:meth:`shifted`) so that it crosses the
        object's axis line (``section_centre``); closing axes within 60 degrees of the main axis
        are left alone."""
        a = self.section_centre
        m = self.axis
        x = poses[:, :3, 0]
        x_perp = x - (x @ m)[:, None] * m
        denom = np.einsum("mi,mi->m", x, x_perp)
        off = np.einsum("mi,mi->m", poses[:, :3, 3] - a, x_perp)
        shift = np.where(denom > 0.75, -off / np.maximum(denom, 1e-9), 0.0)
        return self.shifted(poses, shift)

    def aligned(self, poses: FloatArray) -> FloatArray:
        """Poses turned about their origin so that the closing axis lies along the mean normal of
        the completed surface the pads close on (:func:`~gxprob.planning.collision.closing_normal`):
        the pads then lie flat on a box's faces instead of meeting them on an edge, which holds
        a turn about any axis by the pads' width. A turn of more than ``config.align_max`` (rad),
        a round section (its centring already points the closing axis at the axis line) or
        nothing to close on leaves the pose as it is.

        Parameters
        ----------
        poses : (M, 4, 4) float array
            Grasp poses (world frame).

        Returns
        -------
        (M, 4, 4) float array
            The turned poses, origins unchanged.
        """
        out = poses.copy()
        max_angle = self.config.selection.align_max
        if self.round_section or max_angle <= 0.0 or poses.shape[0] == 0:
            return out
        x = poses[:, :3, 0]
        d = closing_normal(poses, self._hand_cloud, self.normals, self.gripper)
        ok = np.isfinite(d).all(axis=1)
        d = np.where(ok[:, None], d, x)
        d = np.where((np.einsum("mi,mi->m", d, x) < 0.0)[:, None], -d, d)  # keep x's sense
        k = np.cross(x, d)
        sin, cos = np.linalg.norm(k, axis=1), np.einsum("mi,mi->m", x, d)
        angle = np.arctan2(sin, cos)
        turn = ok & (sin > 1e-9) & (angle <= max_angle)
        if np.any(turn):
            R = rotation_about_axis(k[turn], angle[turn])
            out[turn, :3, :3] = R @ poses[turn, :3, :3]
        return out

    def axis_miss(self, poses: FloatArray) -> FloatArray:
        """``(M,)`` how far (m) each pose's closing line passes from the object's axis line,
        measured in the section (across ``axis``): the distance between the two lines."""
        m = self.axis
        x = poses[:, :3, 0]
        n = np.cross(x, m)
        norm = np.linalg.norm(n, axis=1)
        d = poses[:, :3, 3] - self.section_centre
        # parallel lines (a closing axis along the object's axis): the distance across it
        along = d - (d @ m)[:, None] * m
        return np.where(
            norm > 1e-6,
            np.abs(np.einsum("mi,mi->m", d, n)) / np.maximum(norm, 1e-12),
            np.linalg.norm(along, axis=1),
        )

    def shifted(self, poses: FloatArray, shift: FloatArray) -> FloatArray:
        """Poses moved by ``shift (M,)`` (m) along their closing axes, less the part of that move
        along the main axis: the task's fraction stays where the planner put it."""
        return self._moved(poses, shift[:, None] * poses[:, :3, 0])

    def advanced(self, poses: FloatArray, distance: float | FloatArray) -> FloatArray:
        """Poses moved ``distance`` (m) along their approach (+z, deeper), less the part of that
        move along the main axis: the task's fraction stays. An approach along the main axis
        does not move.

        Parameters
        ----------
        poses : (M, 4, 4) float array
            Grasp poses (world frame).
        distance : float or (M,) float array
            How far to move (m); negative backs the hand off.

        Returns
        -------
        (M, 4, 4) float array
            The moved poses, rotations unchanged.
        """
        d = np.asarray(distance, dtype=np.float64)
        return self._moved(poses, (d[:, None] if d.ndim else d) * poses[:, :3, 2])

    def _moved(self, poses: FloatArray, d: FloatArray) -> FloatArray:
        """Poses translated by ``d (M, 3)`` less its part along the main axis (the fraction
        stays); rotations unchanged."""
        m = self.frame.main_axis
        out = poses.copy()
        out[:, :3, 3] += d - (d @ m)[:, None] * m
        return out

    def contact_centred(self, poses: FloatArray) -> FloatArray:
        """Poses shifted along their closing axis (:meth:`shifted`) so that the pads stand equally far from the
        completed surface they close on (:func:`~gxprob.planning.collision.closing_span`): the
        fingers then touch together, as a centred hand does, instead of the first one pushing
        the object (a thin box standing on edge topples). Poses that close on nothing stay."""
        lo, hi = closing_span(poses, self._hand_cloud, self.gripper)
        # only a surface on both sides of the centre is centred on, by at most the slack the open
        # pads leave it (one wall alone in the region would pull the hand onto it)
        both = np.isfinite(lo) & (lo < 0.0) & (hi > 0.0)
        slack = np.clip(
            0.5 * self.gripper.stroke - 0.5 * (np.nan_to_num(hi) - np.nan_to_num(lo)), 0.0, None
        )
        shift = np.clip(np.where(both, 0.5 * (lo + hi), 0.0), -slack, slack)
        # shifted drops the move's part along the main axis: scale it back up within the section
        c = poses[:, :3, 0] @ self.frame.main_axis
        shift = np.where(c * c < 0.75, shift / np.maximum(1.0 - c * c, 1e-9), 0.0)
        return self.shifted(poses, shift)

    def log_lever(self, poses: FloatArray) -> FloatArray:
        """``-a^2 / (2 lever_scale^2)`` ``(M,)``, with ``a`` the lever of the object's weight
        about the closing axis, within the section: the distance from the centroid of the
        completed object to the closing-axis line, less its part along the main axis, which the
        task fixes (the distance to the plane of the closing line and the main axis). A parallel jaw resists a turn about its closing axis only by the friction of
        its pads, so the object slips when it hangs far off that line (the distance of the grasp
        to the centre of mass, a classical grasp quality; Roa and Suarez 2015). 0 for every pose
        when ``lever_scale`` is 0."""
        scale = self.config.selection.lever_scale
        if scale <= 0.0 or self.points.shape[0] == 0:
            return np.zeros(poses.shape[0])
        r = self.points.mean(axis=0) - poses[:, :3, 3]
        x = poses[:, :3, 0]
        # the distance from the centroid to the plane spanned by the closing line and the main
        # axis: an orthonormal pair x, e from x and m (x alone when they are parallel)
        m = self.frame.main_axis
        e = m[None, :] - (x @ m)[:, None] * x
        ne = np.linalg.norm(e, axis=1, keepdims=True)
        e = np.where(ne > 1e-6, e / np.maximum(ne, 1e-12), 0.0)
        r -= np.einsum("mi,mi->m", r, x)[:, None] * x
        r -= np.einsum("mi,mi->m", r, e)[:, None] * e
        return -0.5 * np.einsum("mi,mi->m", r, r) / scale**2
