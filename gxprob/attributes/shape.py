"""The built-in shape attributes A_k (Hjelm et al. 2014, sec. III-A, IV-A): elongation, roundness, size.

Importing this module registers them (the registry imports it on first use). Each is a function
``(cloud, frame, gripper) -> (dim,)`` of a *single, partial* view; :func:`measure` evaluates a
selection of them on one cloud, computing the object frame (and normals, if roundness needs them)
once.

The ``noise`` figures below are the per-view standard deviations measured on ray-cast Kinect views
(``gxprob.geometry.raycast`` with the default ``DepthNoise``, 0.7 m, 20 viewpoints from 0 to 45
degrees of elevation) of a 6.5 x 14 cm cylinder, a 7.3 x 3.5 x 13.5 cm and a 6.5 x 6.5 x 14 cm
cuboid and a 14.7 x 5.4 x 19.3 cm box, excluding views that show a single face of a box (those
measure a different shape: the hidden depth is not there to measure). ``tests/attributes/
test_shape.py`` re-measures them and fails if the figures drift.

The ``population_mean`` / ``population_std`` figures (household objects in general) are the mean
and std over ten views each (0.7 m, elevations 15 and 40 degrees) of the ten YCB objects with a
visual mesh in ``../shared/datasets/ycb`` (banana, cracker box, foam brick, gelatin box, master chef
can, mustard bottle, potted meat can, power drill, scissors, tomato soup can): elongation
(0.66, 0.38) +- (0.19, 0.22), roundness 0.48 +- 0.20, size 2.08 +- 0.69, rounded.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from gxprob.attributes.registry import Attribute, defaults, register, registered
from gxprob.constants import tol
from gxprob.errors import CloudError, ValidationError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.hand import GripperSpec

__all__ = ["ELONGATION", "ROUNDNESS", "SIZE", "elongation", "measure", "roundness", "size"]

FloatArray = NDArray[np.float64]
logger = logging.getLogger(__name__)

LATERAL_COS = 0.5
"""A point is on the lateral surface about an axis when ``|normal . axis|`` is below this."""

LATERAL_MIN_FRACTION = 0.05
"""A cross-section is scored only when at least this fraction of the view is lateral to its axis:
a sliver of edge points (a box's top edge seen at a grazing angle) does not make a cross-section."""

ROUNDNESS_POINTS = 4096
"""The circle fit uses at most this many lateral points, evenly spaced in the cloud's order."""

AXIS_EIGEN_RATIO = 4.0
"""The lateral normals re-estimate the cross-section axis (their null direction) only when their
second-smallest scatter eigenvalue exceeds the smallest by this factor (a curved or two-faced
surface); a single flat face leaves the frame's axis in place."""

AXIS_MAX_TILT_COS = float(np.cos(np.deg2rad(30.0)))
"""...and only when the re-estimated axis lies within 30 degrees of the frame's axis."""


# -- elongation -----------------------------------------------------------------------------------
def elongation(cloud: PointCloud, frame: ObjectFrame, gripper: GripperSpec) -> FloatArray:
    """Eq. (2): ``(b / a, c / a)`` from the frame's robust extents, (2,) in [0, 1]^2."""
    a, b, c = frame.extents
    return np.array([b / a, c / a])


# -- roundness ------------------------------------------------------------------------------------
def _roundness_about(
    points: FloatArray, normals: FloatArray, along: FloatArray, axis: FloatArray
) -> float | None:
    """Circle-fit score in [0, 1] of the cross-section about ``axis`` (3,), or None if unmeasurable.

    ``along`` (N,) holds ``normals @ axis``. The lateral points (normals within 30 degrees of
    perpendicular to the axis) are projected, with their normals, on the cross-section plane. On a
    circular cross-section every normal line passes through the centre; the centre ``c`` is fitted
    by linear least squares on the tangential residuals ``d_i = t_i . (q_i - c)`` (``t_i`` the
    in-plane tangent, the normal turned by 90 degrees: independent of the normals' signs). The score
    is ``1 - sqrt(sum d_i^2 / sum |q_i|^2)`` with ``q_i`` centred: 1 for a circle, 0 for a flat face
    (no common centre at all), 1 - sqrt(0.4) = 0.37 for the two equal faces of a box corner. It
    lies in [0, 1] because ``c = 0`` gives at most ``sum |q_i|^2``.
    """
    index = np.flatnonzero(np.abs(along) < LATERAL_COS)
    if len(index) < max(tol.min_frame_points, LATERAL_MIN_FRACTION * len(points)):
        return None
    if len(index) > ROUNDNESS_POINTS:  # an even, deterministic thinning: the fit is statistical
        index = index[np.linspace(0, len(index) - 1, ROUNDNESS_POINTS).astype(np.int64)]
    P, N = points[index], normals[index]
    w, v = np.linalg.eigh(N.T @ N)
    a2 = v[:, 0] if v[:, 0] @ axis >= 0.0 else -v[:, 0]
    if w[1] < AXIS_EIGEN_RATIO * w[0] or a2 @ axis < AXIS_MAX_TILT_COS:
        a2 = axis
    helper = np.eye(3)[int(np.argmin(np.abs(a2)))]
    t = np.cross(a2, helper)
    t /= np.linalg.norm(t)
    basis = np.stack([t, np.cross(a2, t)], axis=1)  # (3, 2)
    q = (P - P.mean(axis=0)) @ basis
    m = N @ basis
    norm = np.linalg.norm(m, axis=1)
    keep = norm > 0.5  # normals nearly along the re-estimated axis carry no in-plane direction
    if int(keep.sum()) < tol.min_frame_points:
        return None
    q, m = q[keep], m[keep] / norm[keep, None]
    total = float(np.sum(q * q))
    if total <= tol.zero:
        return None
    u = np.stack([-m[:, 1], m[:, 0]], axis=1)  # tangents
    G = u.T @ u
    h = u.T @ np.sum(u * q, axis=1)
    centre = np.linalg.lstsq(G, h, rcond=None)[0]
    d = np.sum(u * (q - centre), axis=1)
    return float(1.0 - np.sqrt(min(1.0, float(d @ d) / total)))


def _with_normals(cloud: PointCloud) -> PointCloud:
    if cloud.has_normals:
        return cloud
    orient = "viewpoint" if cloud.viewpoint is not None else "outward"
    return cloud.estimate_normals(orient=orient)  # the fit ignores normal signs


def roundness(cloud: PointCloud, frame: ObjectFrame, gripper: GripperSpec) -> FloatArray:
    """Cross-section roundness (1,) in [0, 1], from the points and normals of one partial view.

    The circle-fit score of :func:`_roundness_about` about each of the frame's three axes; the
    attribute is the largest, so an upright can, a lying bottle and a flat tin all read as round
    about their own axis. Normals are estimated (open3d, 30 neighbours) when the cloud has none.

    Raises
    ------
    CloudError
        No axis has enough lateral points (``LATERAL_MIN_FRACTION`` of the view, and at least
        ``tol.min_frame_points``).
    """
    cloud = _with_normals(cloud)
    along = cloud.normals @ frame.axes  # (N, 3)
    scores = [
        s
        for k in range(3)
        if (s := _roundness_about(cloud.points, cloud.normals, along[:, k], frame.axes[:, k]))
        is not None
    ]
    if not scores:
        raise CloudError(
            "roundness needs points whose normals are roughly perpendicular to an object axis "
            f"({LATERAL_MIN_FRACTION:.0%} of the view, at least {tol.min_frame_points}); this view "
            "has too few. Capture a view that shows the object's side, or check the normals"
        )
    return np.array([max(scores)])


# -- size -----------------------------------------------------------------------------------------
def size(cloud: PointCloud, frame: ObjectFrame, gripper: GripperSpec) -> FloatArray:
    """``l_o / l_g`` (1,): main-axis length over the gripper's palm height (Fig. 3, right)."""
    return np.array([frame.length / gripper.palm_height])


# -- registration ---------------------------------------------------------------------------------
ELONGATION = register(
    Attribute(
        name="elongation",
        dim=2,
        fn=elongation,
        low=(0.0, 0.0),
        high=(1.0, 1.0),
        noise=(0.03, 0.10),
        scale=(0.10, 0.15),
        epsilon=0.10,
        population_mean=(0.65, 0.40),
        population_std=(0.20, 0.20),
        doc=(
            "Elongatedness, eq. (2) of Hjelm et al. 2014: (b/a, c/a), the two minor robust "
            "extents of the object frame over the main one, in [0, 1]^2 ((1, 1) a cube, small "
            "values a stick). From one view, c is the depth the camera sees: about half a "
            "cylinder's diameter when its top is hidden, the full diameter when it shows. "
            "noise (0.03, 0.10): per-view std; b/a varies by 0.005-0.02 once two faces of a box "
            "show, c/a by up to 0.25 between a view that shows a cylinder's top and one that does "
            "not (std 0.08-0.11 over our views, 0.01 for boxes). scale (0.1, 0.15): the spread of "
            "one class (bottles, cans, boxes of one kind); c/a spreads more, since it also depends "
            "on whether the view shows the top. epsilon 0.1: a positive and "
            "a negative example closer than this are within the distance of two single views of "
            "one object (sqrt(2) x |noise| = 0.15) and cannot be told apart by elongation."
        ),
    )
)

ROUNDNESS = register(
    Attribute(
        name="roundness",
        dim=1,
        fn=roundness,
        low=(0.0,),
        high=(1.0,),
        noise=(0.10,),
        scale=(0.15,),
        epsilon=0.10,
        population_mean=(0.50,),
        population_std=(0.20,),
        doc=(
            "Cross-section roundness in [0, 1]: how well the normal lines of the lateral surface "
            "meet in one centre (a circle) about the best of the frame's three axes. 1 a cylinder "
            "or sphere, about 0.37 the two equal faces of a box corner, 0 a single flat face. With "
            "Kinect noise at 0.7 m and estimated normals, a 6.5 cm cylinder reads 0.72-0.85 and "
            "cuboids 0.02-0.41 (lower at 1 m and beyond, where the normals are noisier). "
            "noise 0.1: per-view std; 0.02-0.03 for a cylinder, 0.1-0.12 for a box, whose score "
            "depends on how squarely a corner faces the camera. scale 0.15: spread of a class "
            "(round bottles, mugs, boxes). epsilon 0.1: one view's noise; a positive and a "
            "negative example closer than this are not told apart by roundness."
        ),
    )
)

SIZE = register(
    Attribute(
        name="size",
        dim=1,
        fn=size,
        low=(0.0,),
        high=(20.0,),
        noise=(0.04,),
        scale=(0.5,),
        epsilon=0.10,
        population_mean=(2.1,),
        population_std=(0.7,),
        doc=(
            "Size relative to the gripper, l_o / l_g: the robust main-axis length a over the palm "
            "height GripperSpec.palm_height (Fig. 3, right column), in [0, 20]; about 1 means "
            "the palm covers the object's whole length. noise 0.04: per-view std of a (about "
            "2-3 mm, over 7 cm of palm). scale 0.5: a class spans a few centimetres of length. "
            "epsilon 0.1: 7 mm with the default palm, two views' disagreement on a."
        ),
    )
)


# -- measuring ------------------------------------------------------------------------------------
def measure(
    cloud: PointCloud,
    frame: ObjectFrame | None = None,
    *,
    gripper: GripperSpec,
    names: list[str] | tuple[str, ...] | None = None,
) -> dict[str, FloatArray]:
    """Evaluate registered attributes on one view.

    Parameters
    ----------
    cloud : PointCloud
        The segmented object (world frame); normals are estimated once if roundness needs them.
    frame : ObjectFrame, optional
        Its frame; computed with :meth:`ObjectFrame.from_cloud` (z up) when None.
    gripper : GripperSpec
        Gripper whose palm height scales ``size``.
    names : sequence of str, optional
        Attributes to evaluate, in order; the default ones (:func:`~gxprob.attributes.defaults`,
        no optional attribute) when None.

    Returns
    -------
    dict[str, (dim,) float64 ndarray]
        Each value clipped to its attribute's range.

    Raises
    ------
    ValidationError
        An unknown attribute name, or arguments of the wrong type.
    CloudError, DegenerateGeometryError
        The cloud cannot give a frame or an attribute (see the attribute).
    """
    if not isinstance(cloud, PointCloud):
        raise ValidationError(
            f"measure() takes a PointCloud, got {type(cloud).__name__}; wrap arrays with "
            "PointCloud(points)"
        )
    if not isinstance(gripper, GripperSpec):
        raise ValidationError(f"gripper must be a GripperSpec, got {type(gripper).__name__}")
    if frame is None:
        frame = ObjectFrame.from_cloud(cloud)
    elif not isinstance(frame, ObjectFrame):
        raise ValidationError(f"frame must be an ObjectFrame or None, got {type(frame).__name__}")
    attributes = registered(defaults() if names is None else names)
    if any(attr.fn is roundness for attr in attributes):
        cloud = _with_normals(cloud)
    values = {attr.name: attr(cloud, frame, gripper) for attr in attributes}
    logger.debug("measured %s on %d points", sorted(values), len(cloud))
    return values
