"""The hand: :class:`GripperSpec`, the dimensions of a parallel-jaw gripper, and the reference hand
:data:`DEFAULT_GRIPPER`. Collision tests, the decomposition and the simulator's URDF all read this
one definition; only the facades (``KnowledgeBase``, ``Scene``, the CLI) fall back to the default."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ValidationError

__all__ = ["DEFAULT_GRIPPER", "GripperSpec", "closing_region", "hand_boxes"]


@dataclass(frozen=True)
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

    def __post_init__(self) -> None:
        for key, value in asdict(self).items():
            if key == "name":
                continue
            if not (isinstance(value, int | float) and value > 0.0):
                raise ValidationError(
                    f"GripperSpec.{key} must be a positive number, got {value!r}; "
                    "give lengths in metres and forces in newtons."
                )

    def to_dict(self) -> dict[str, float | str]:
        """Return the spec as a JSON-serialisable dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, float | str]) -> GripperSpec:
        """Build a spec from :meth:`to_dict` output (unknown keys are an error)."""
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValidationError(
                f"unknown GripperSpec fields {sorted(unknown)}; known: {sorted(known)}"
            )
        return cls(**data)  # type: ignore[arg-type]


DEFAULT_GRIPPER = GripperSpec()


def hand_boxes(
    gripper: GripperSpec, width: float | ArrayLike | None = None, sweep: float = 0.0
) -> NDArray[np.float64]:
    """The one geometric model of the hand: boxes ``[lo, hi]`` of the palm and the two open
    fingers in the grasp frame, read by the collision tests, the decomposition and the URDF.

    The fingertips lie half a pad ahead of the origin (``+z``), the fingers are
    ``finger_length`` long with their inner faces ``width / 2`` from the centre on ``+x`` (the
    right finger, box 1) and ``-x`` (the left finger, box 2), and the palm sits behind them.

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
    out[..., 0, 0, :] = [-0.5 * g.palm_width, -hy_p, z_root - g.palm_depth - sweep]
    out[..., 0, 1, :] = [0.5 * g.palm_width, hy_p, z_root]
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
