"""The hand: :class:`GripperSpec`, the dimensions of a parallel-jaw gripper, and the reference hand
:data:`DEFAULT_GRIPPER`. Collision tests, the decomposition and the simulator's URDF all read this
one definition; only the facades (``KnowledgeBase``, ``Scene``, the CLI) fall back to the default."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ValidationError

__all__ = ["DEFAULT_GRIPPER", "GripperSpec", "closing_region", "hand_boxes"]

_OPTIONAL = {"palm_box": 6, "grasp_in_palm": 7}
"""The optional tuple fields (None for a hand described by its numbers) and their lengths."""


@dataclass(frozen=True, repr=False)
class GripperSpec:
    """Dimensions of a parallel-jaw gripper.

    The defaults are gxprob's reference hand: the stroke and force of a Schunk WSG 50 (110 mm,
    80 N) on a Franka-Hand-sized palm and fingers. The stroke has to take the widest of the paper's
    four objects (the salt cylinder, 7.9 cm across, which the paper's robot grasped; the Franka
    Hand's 8 cm stroke leaves no clearance for it), and the palm height fixes ``l_g``, by which the
    paper2014 pack's objects are sized (Fig. 3, right column). See ``docs/architecture.md``.

    The grasp frame (see ``docs/architecture.md``) has its origin midway between the finger pads,
    +z the approach direction (palm towards fingertips), +x the closing axis and +y = z x x.

    Attributes
    ----------
    stroke : float
        Largest opening between the finger pads (m).
    palm_height : float
        Extent of the palm along the grasp frame's y axis (m): the height ``l_g`` a side grasp covers
        on an upright object's main axis, used by the task constraints (Hjelm et al. 2014, eq. 5).
    palm_width : float
        Extent of the palm along the closing axis x (m).
    palm_depth : float
        Extent of the palm along the approach axis z (m).
    finger_length : float
        Length of a finger from the palm to its tip along z (m).
    finger_width : float
        Width of a finger pad along y (m).
    finger_thickness : float
        Thickness of a finger along x (m).
    pad_depth : float
        Length of the contact pad along z, measured back from the fingertip (m).
    max_force : float
        Closing force limit per finger (N).
    mass : float
        Mass of the hand with its fingers (kg).
    name : str
        A name for reports.
    palm_box : tuple of 6 float, optional
        The palm's box ``(x_lo, y_lo, z_lo, x_hi, y_hi, z_hi)`` in the grasp frame (m), for a palm
        that is not centred behind the fingers (a hand read by :meth:`from_urdf`); its extents
        must equal ``palm_width``, ``palm_height`` and ``palm_depth``. None: the palm is centred
        on the z axis with its front face at the fingers' root.
    palm_link : str, optional
        The robot description's link whose frame :attr:`grasp_in_palm` refers to.
    grasp_in_palm : tuple of 7 float, optional
        The grasp frame's pose in ``palm_link``'s frame: position (m) and xyzw quaternion; see
        :meth:`palm_pose`.
    """

    stroke: float = 0.11
    palm_height: float = 0.07
    palm_width: float = 0.20
    palm_depth: float = 0.06
    finger_length: float = 0.054
    finger_width: float = 0.02
    finger_thickness: float = 0.012
    pad_depth: float = 0.02
    max_force: float = 80.0
    mass: float = 0.73
    name: str = field(default="gxprob-hand")
    palm_box: tuple[float, ...] | None = None
    palm_link: str | None = None
    grasp_in_palm: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for key, value in asdict(self).items():
            if key in ("name", "palm_link") or key in _OPTIONAL:
                continue
            if not (isinstance(value, int | float) and value > 0.0):
                raise ValidationError(
                    f"GripperSpec.{key} must be a positive number, got {value!r}; "
                    "give lengths in metres and forces in newtons."
                )
        for key, n in _OPTIONAL.items():
            value = getattr(self, key)
            if value is None:
                continue
            try:
                values = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                values = ()
            if len(values) != n or not all(math.isfinite(v) for v in values):
                raise ValidationError(
                    f"GripperSpec.{key} must be {n} finite numbers, got {value!r}"
                )
            object.__setattr__(self, key, values)  # a tuple: hashable, equal after JSON
        self._check_palm_box()
        if not isinstance(self.name, str) or not isinstance(self.palm_link, str | None):
            raise ValidationError(
                f"GripperSpec.name and palm_link must be strings, got {self.name!r}, "
                f"{self.palm_link!r}"
            )
        if self.grasp_in_palm is not None:
            norm = math.sqrt(sum(v * v for v in self.grasp_in_palm[3:]))
            if abs(norm - 1.0) > 1e-6:
                raise ValidationError(
                    f"GripperSpec.grasp_in_palm's quaternion must have unit norm, got {norm:.6g}; "
                    "give position (m) then an xyzw quaternion"
                )

    def _check_palm_box(self) -> None:
        if self.palm_box is None:
            return
        lo, hi = np.reshape(self.palm_box, (2, 3))
        dims = (self.palm_width, self.palm_height, self.palm_depth)
        if np.any(hi <= lo) or not np.allclose(hi - lo, dims, rtol=0.0, atol=1e-9):
            raise ValidationError(
                f"GripperSpec.palm_box {self.palm_box} must be (x_lo, y_lo, z_lo, x_hi, y_hi, "
                f"z_hi) with extents equal to (palm_width, palm_height, palm_depth) = {dims}"
            )

    def __repr__(self) -> str:
        """The dataclass repr without the optional fields left at None."""
        shown = [f for f in fields(self) if getattr(self, f.name) is not None]
        return f"GripperSpec({', '.join(f'{f.name}={getattr(self, f.name)!r}' for f in shown)})"

    def to_dict(self) -> dict[str, Any]:
        """Return the spec as a JSON-serialisable dict (the optional fields only when set)."""
        out = asdict(self)
        for key in ("palm_box", "palm_link", "grasp_in_palm"):
            if out[key] is None:
                del out[key]
            elif key in _OPTIONAL:
                out[key] = list(out[key])
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GripperSpec:
        """Build a spec from :meth:`to_dict` output (unknown keys are an error)."""
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValidationError(
                f"unknown GripperSpec fields {sorted(unknown)}; known: {sorted(known)}"
            )
        return cls(**data)

    @classmethod
    def from_urdf(
        cls, path: str | Path, palm_link: str | None = None, **options: Any
    ) -> GripperSpec:
        """The spec of the parallel-jaw hand in a URDF or SDF file (a hand alone, or the hand at
        the end of an arm, named by ``palm_link``).

        The stroke comes from the finger joints' limits, the finger and palm boxes from the
        links' collision geometry in the grasp frame (approach z, closing x); the options
        (``finger_joints``, ``approach``, ``tcp_link``, ``pad_depth``, ``max_force``, ``mass``,
        ``name``, ``geometry``, ``package_dirs``) are those of :func:`gxprob.urdf.hand_fields`.

        Examples
        --------
        >>> import pybullet_data  # doctest: +SKIP
        >>> panda = GripperSpec.from_urdf(  # doctest: +SKIP
        ...     f"{pybullet_data.getDataPath()}/franka_panda/panda.urdf", palm_link="panda_hand"
        ... )
        """
        import inspect

        from gxprob.urdf import hand_fields

        known = [
            k for k in inspect.signature(hand_fields).parameters if k not in ("path", "palm_link")
        ]
        unknown = sorted(set(options) - set(known))
        if unknown:
            raise ValidationError(
                f"GripperSpec.from_urdf got unknown options {unknown}; known: {known}"
            )
        return cls(**hand_fields(path, palm_link, **options))

    def palm_pose(self, grasp_pose: ArrayLike) -> NDArray[np.float64]:
        """Poses ``(..., 4, 4)`` of :attr:`palm_link` for grasp poses ``(..., 4, 4)``: what a
        robot commands for its hand link (``grasp_pose @ inv(grasp_in_palm)``)."""
        if self.grasp_in_palm is None:
            raise ValidationError(
                f"the gripper {self.name!r} has no palm link (GripperSpec.grasp_in_palm is None): "
                "build it with GripperSpec.from_urdf, or use the grasp pose itself"
            )
        from gxprob.geometry import se3

        G = se3.matrix_from_pos_quat(self.grasp_in_palm[:3], self.grasp_in_palm[3:])
        return np.asarray(grasp_pose, dtype=np.float64) @ se3.invert(G, check=False)


DEFAULT_GRIPPER = GripperSpec()


def hand_boxes(
    gripper: GripperSpec, width: float | ArrayLike | None = None, sweep: float = 0.0
) -> NDArray[np.float64]:
    """The one geometric model of the hand: boxes ``[lo, hi]`` of the palm and the two open
    fingers in the grasp frame, read by the collision tests, the decomposition and the URDF.

    The fingertips lie half a pad ahead of the origin (``+z``), the fingers are
    ``finger_length`` long with their inner faces ``width / 2`` from the centre on ``+x`` (the
    right finger, box 1) and ``-x`` (the left finger, box 2), and the palm sits behind them
    (or at ``GripperSpec.palm_box`` when set).

    Parameters
    ----------
    gripper : GripperSpec
        The hand.
    width : float or (M,) array_like, optional
        Opening between the pads (m); the full stroke when omitted.
    sweep : float
        Length (m) by which every box reaches back along ``-z``: the volume the hand sweeps on
        its way in from a pre-grasp ``sweep`` behind the grasp.

    Returns
    -------
    (3, 2, 3) float64, or (M, 3, 2, 3) for an array of widths
        ``boxes[..., b, 0]`` is the lower and ``boxes[..., b, 1]`` the upper corner of box ``b``
        (palm, right finger, left finger).
    """
    g = gripper
    w = np.asarray(g.stroke if width is None else width, dtype=np.float64)
    z_tip = 0.5 * g.pad_depth
    z_root = z_tip - g.finger_length
    hy_p, hy_f = 0.5 * g.palm_height, 0.5 * g.finger_width
    out = np.empty((*w.shape, 3, 2, 3), dtype=np.float64)
    if g.palm_box is None:
        out[..., 0, 0, :] = [-0.5 * g.palm_width, -hy_p, z_root - g.palm_depth - sweep]
        out[..., 0, 1, :] = [0.5 * g.palm_width, hy_p, z_root]
    else:  # a palm read from a robot description, where it is
        x_lo, y_lo, z_lo, x_hi, y_hi, z_hi = g.palm_box
        out[..., 0, 0, :] = [x_lo, y_lo, z_lo - sweep]
        out[..., 0, 1, :] = [x_hi, y_hi, z_hi]
    half = 0.5 * w
    for b, lo_x, hi_x in (
        (1, half, half + g.finger_thickness),
        (2, -half - g.finger_thickness, -half),
    ):
        out[..., b, 0, 0], out[..., b, 1, 0] = lo_x, hi_x
        out[..., b, 0, 1:] = [-hy_f, z_root - sweep]
        out[..., b, 1, 1:] = [hy_f, z_tip]
    return out


def closing_region(
    gripper: GripperSpec, width: float | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``lo, hi (3,)``: the box the finger pads sweep as they close from ``width`` (m; the full
    stroke when omitted), in the grasp frame: between the pads' inner faces along x, as wide as a
    pad along y and as deep as one along z (the pads of :func:`hand_boxes`)."""
    g = gripper
    w = g.stroke if width is None else float(width)
    z_tip = 0.5 * g.pad_depth
    lo = np.array([-0.5 * w, -0.5 * g.finger_width, z_tip - g.pad_depth])
    hi = np.array([0.5 * w, 0.5 * g.finger_width, z_tip])
    return lo, hi
