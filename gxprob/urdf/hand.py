"""The fields of a :class:`~gxprob.hand.GripperSpec` read from a robot description: a
parallel-jaw hand in a URDF or an SDF file, alone or at the end of an arm.

The hand is the palm link (named, or the parent of the finger joints), the links fixed to it, and
two fingers: the subtrees (through fixed joints) of two prismatic joints below the palm whose axes
are collinear. Each part's geometry is its links' ``<collision>`` elements (boxes, cylinders,
spheres and meshes; a mesh by its vertices), or, when a part has no collision geometry at all, its
``<visual>`` elements (``geometry="auto"``, logged). The grasp frame of :mod:`gxprob.hand` is then
placed on the hand:

- **x, the closing axis**: the finger joints' axis in the palm frame (signed so that its largest
  component is positive); the finger on +x is the right finger (box 1 of ``hand_boxes``).
- **z, the approach axis**: from the palm's centre towards the fingers' (orthogonal to x, and
  snapped to the palm frame's nearest axis within 10 degrees), or the ``approach`` given.
- **origin**: midway between the fingers' inner faces, in the middle of the fingers along y, and
  half a pad behind the fingertips along z (or at ``tcp_link``'s origin).

Each part becomes its exact axis-aligned box in that frame: the stroke is the distance between the
fingers' inner faces with the joints at their opening limits, the finger boxes give
``finger_thickness``, ``finger_width`` and ``finger_length``, and the palm's box is kept whole in
``GripperSpec.palm_box``. This module returns the fields; :meth:`GripperSpec.from_urdf` builds
the spec (so that :mod:`gxprob.hand` stays free of the parser and the parser of the hand).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ValidationError
from gxprob.urdf.parse import Geom, Joint, Model, extent, load_description

__all__ = ["hand_fields"]

log = logging.getLogger(__name__)


# -- the hand's parts ---------------------------------------------------------------------------
def _below(model: Model, link: str, fixed_only: bool) -> list[str]:
    """``link`` and the links below it (through fixed joints only, or through any joint)."""
    out, todo = [], [link]
    while todo:
        name = todo.pop()
        out.append(name)
        todo += [
            j.child
            for j in model.joints
            if j.parent == name and (not fixed_only or j.kind == "fixed") and j.child not in out
        ]
    return out


def _link_poses(model: Model, palm: str, q: dict[str, float]) -> dict[str, NDArray[np.float64]]:
    """(4, 4) frames of the links below ``palm`` in its frame, prismatic joints at ``q`` (m) and
    every other joint at zero."""
    poses, todo = {palm: np.eye(4)}, [palm]
    while todo:
        name = todo.pop()
        for j in (j for j in model.joints if j.parent == name and j.child not in poses):
            move = np.eye(4)
            move[:3, 3] = j.axis * q.get(j.name, 0.0)
            poses[j.child] = poses[name] @ j.origin @ move
            todo.append(j.child)
    return poses


def _finger_joints(
    model: Model, palm: str | None, names: tuple[str, str] | None
) -> tuple[str, Joint, Joint]:
    """The palm link and its two finger joints (prismatic, collinear axes)."""
    by_name = {j.name: j for j in model.joints}
    if names is not None:
        missing = [n for n in names if n not in by_name or by_name[n].kind != "prismatic"]
        if missing or len(names) != 2:
            raise ValidationError(
                f"finger_joints must name two prismatic joints of {model.name!r}; not prismatic "
                f"or absent: {missing}. Its prismatic joints: {_prismatic_names(model)}"
            )
        palm = palm or by_name[names[0]].parent
        pairs = [(by_name[names[0]], by_name[names[1]])]
    else:
        if palm is not None and palm not in model.links:
            raise ValidationError(
                f"the palm link {palm!r} is not in {model.name!r}; its links: "
                f"{sorted(model.links)}. Name the hand's base link (e.g. palm_link='panda_hand')"
            )
        below = set(_below(model, palm, False)) if palm else set(model.links)
        prismatic = [j for j in model.joints if j.kind == "prismatic" and j.parent in below]
        if len(prismatic) < 2:
            raise ValidationError(
                f"{model.name!r} has {len(prismatic)} prismatic joint(s) below "
                f"{palm or 'its root'}: gxprob models a parallel-jaw hand with two prismatic "
                "fingers; give a hand whose fingers slide on prismatic joints"
            )
        pairs = []
        for k, a in enumerate(prismatic):
            for b in prismatic[k + 1 :]:
                if palm is None and a.parent != b.parent:
                    continue  # without a palm, the fingers share their parent link
                poses = _link_poses(model, palm or a.parent, {})
                if abs(_axis(poses, a) @ _axis(poses, b)) > 0.99:
                    pairs.append((a, b))
        if len(pairs) != 1:
            raise ValidationError(
                f"{model.name!r} has {len(pairs)} pairs of collinear prismatic joints below "
                f"{palm or 'its root'}; name the fingers' with finger_joints=(A, B) (its "
                f"prismatic joints: {_prismatic_names(model)})"
            )
        palm = palm or pairs[0][0].parent
    if palm not in model.links:
        raise ValidationError(f"the palm link {palm!r} is not in {model.name!r}")
    a, b = pairs[0]
    poses = _link_poses(model, palm, {})
    if (
        a.child not in poses
        or b.child not in poses
        or abs(_axis(poses, a) @ _axis(poses, b)) < 0.99
    ):
        raise ValidationError(
            f"the finger joints {a.name!r} and {b.name!r} must lie below {palm!r} with "
            "collinear axes (the fingers of a parallel-jaw hand slide along one line)"
        )
    return palm, a, b


def _axis(poses: dict[str, NDArray[np.float64]], j: Joint) -> NDArray[np.float64]:
    return poses[j.child][:3, :3] @ j.axis


def _prismatic_names(model: Model) -> list[str]:
    return [j.name for j in model.joints if j.kind == "prismatic"]


def _limits(model: Model, j: Joint) -> tuple[float, float]:
    if j.limits is not None and j.limits[1] > j.limits[0]:
        return j.limits
    if j.mimic is not None:
        src = next((m for m in model.joints if m.name == j.mimic[0]), None)
        if src is not None and src.limits is not None and src.limits[1] > src.limits[0]:
            ends = [j.mimic[1] * v + j.mimic[2] for v in src.limits]
            return min(ends), max(ends)
    raise ValidationError(
        f"the finger joint {j.name!r} has no travel (<limit lower= upper=>): the stroke comes "
        "from the finger joints' limits; give them in the robot description"
    )


def _geoms(model: Model, links: list[str], geometry: str, what: str) -> list[tuple[str, Geom]]:
    collision = [(n, g) for n in links for g in model.links[n].collision]
    if geometry == "collision" or (geometry == "auto" and collision):
        chosen = collision
    else:
        chosen = [(n, g) for n in links for g in model.links[n].visual]
        if geometry == "auto" and chosen:
            log.info(
                "the %s (links %s) has no collision geometry: using its visual one", what, links
            )
    if not chosen:
        raise ValidationError(
            f"the {what} (links {links}) has no {geometry} geometry in {model.name!r}; give the "
            "links a <collision> (a <box> will do), or pass geometry='visual'"
        )
    return chosen


@dataclass
class _Parts:
    """The hand's three parts (palm, finger a, finger b) as their links' geometry, and the mesh
    vertices read so far."""

    model: Model
    palm: str
    geoms: list[list[tuple[str, Geom]]]  # palm, finger a, finger b
    package_dirs: dict[str, Path]
    cache: dict = field(default_factory=dict)

    def boxes(self, q: dict[str, float], R: NDArray[np.float64]) -> NDArray[np.float64]:
        """(3, 2, 3): the parts' boxes ``[lo, hi]`` in the frame of rotation ``R`` (3, 3) in the
        palm's, at the palm's origin, with the finger joints at ``q``."""
        poses, T = _link_poses(self.model, self.palm, q), np.eye(4)
        T[:3, :3] = R.T
        out = []
        for part in self.geoms:
            ext = [
                extent(g, T @ poses[n], self.model, self.package_dirs, self.cache) for n, g in part
            ]
            out.append([np.min([e[0] for e in ext], axis=0), np.max([e[1] for e in ext], axis=0)])
        return np.asarray(out)


def _frame(parts: _Parts, a: Joint, approach: Any) -> NDArray[np.float64]:
    """(3, 3) the grasp frame's axes (columns x, y, z) in the palm frame."""
    centres = parts.boxes({}, np.eye(3)).mean(axis=1)  # (3 parts, 3)
    x = _axis(_link_poses(parts.model, parts.palm, {}), a)
    x = x * np.sign(x[np.argmax(np.abs(x))])
    if approach is None:
        z = centres[1:].mean(axis=0) - centres[0]
        z = z - (z @ x) * x
        if np.linalg.norm(z) < 1e-6:
            raise ValidationError(
                "the fingers' centre lies on the closing axis through the palm's: say which way "
                "the hand approaches with approach=(X, Y, Z) in the palm link's frame"
            )
        z = z / np.linalg.norm(z)
        k = int(np.argmax(np.abs(z)))
        if abs(z[k]) > math.cos(math.radians(10.0)) and abs(x[k]) < 1e-6:
            z = np.eye(3)[k] * np.sign(z[k])
    else:
        try:
            z = np.asarray(approach, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            z = np.full(3, np.nan)
        z = z - (z @ x) * x
        if not np.all(np.isfinite(z)) or np.linalg.norm(z) < 1e-6:
            raise ValidationError(
                f"approach {approach!r} must be a direction (3,) not along the closing axis {x}"
            )
    z = z - (z @ x) * x
    z = z / np.linalg.norm(z)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _open_closed(model: Model, a: Joint, b: Joint, parts: _Parts) -> tuple[dict, dict]:
    """The finger joints' values at the opening and the closing limits: for each finger the limit
    that moves it away from (towards) the other finger."""
    rest = parts.boxes({}, np.eye(3)).mean(axis=1)  # (3 parts, 3) centres at zero
    poses = _link_poses(model, parts.palm, {})
    opened, closed = {}, {}
    for j, me, other in ((a, 1, 2), (b, 2, 1)):
        lo, hi = _limits(model, j)
        away = _axis(poses, j) @ (rest[me] - rest[other]) > 0.0  # does +q open this finger?
        opened[j.name], closed[j.name] = (hi, lo) if away else (lo, hi)
    return opened, closed


def _finger_dims(f: NDArray[np.float64]) -> tuple[float, float, float]:
    """Thickness (x), width (y) and length (z) of the two finger boxes (2, 2, 3), the larger of
    each, logged when the fingers differ by more than a millimetre."""
    size = f[:, 1] - f[:, 0]  # (2 fingers, 3)
    if np.any(np.abs(size[0] - size[1]) > 1e-3):
        log.info("the two fingers differ (%s and %s m): the model uses the larger", *size)
    big = size.max(axis=0)
    return float(big[0]), float(big[1]), float(big[2])


def hand_fields(
    path: str | Path,
    palm_link: str | None = None,
    *,
    finger_joints: tuple[str, str] | None = None,
    approach: ArrayLike | None = None,
    tcp_link: str | None = None,
    pad_depth: float = 0.02,
    max_force: float | None = None,
    mass: float | None = None,
    name: str | None = None,
    geometry: str = "auto",
    package_dirs: dict[str, str | Path] | None = None,
) -> dict[str, Any]:
    """The :class:`~gxprob.hand.GripperSpec` fields of the parallel-jaw hand in a URDF or SDF file.

    Parameters
    ----------
    path : str or Path
        The URDF (``<robot>``) or SDF (``<sdf>``) file; meshes are found relative to it.
    palm_link : str, optional
        The hand's base link (e.g. ``"panda_hand"`` in an arm's URDF); by default the parent of
        the only pair of collinear prismatic joints.
    finger_joints : (str, str), optional
        The two finger joints, when the hand has more than one collinear prismatic pair.
    approach : (3,) array_like, optional
        The approach direction in the palm link's frame; by default palm centre to fingers.
    tcp_link : str, optional
        A link whose origin is the grasp centre (the pad's middle); overrides ``pad_depth``.
    pad_depth : float
        Length (m) of the contact pad back from the fingertip (capped at the finger's length).
    max_force : float, optional
        Closing force per finger (N); by default the finger joints' smaller effort limit.
    mass : float, optional
        Mass (kg); by default the sum of the masses of the palm link and every link below it.
    name : str, optional
        The spec's name; by default ``"<robot>/<palm link>"``.
    geometry : {"auto", "collision", "visual"}
        Which elements give the parts' boxes; ``"auto"``: collision, or visual for a part
        without any collision element.
    package_dirs : dict, optional
        Folders of the ``package://NAME`` (or ``model://NAME``) URIs of meshes.

    Returns
    -------
    dict
        Keyword arguments of :class:`~gxprob.hand.GripperSpec`, ``palm_box``, ``palm_link`` and
        ``grasp_in_palm`` (position and xyzw quaternion of the grasp frame in the palm's) set.
    """
    if geometry not in ("auto", "collision", "visual"):
        raise ValidationError(f"geometry must be 'auto', 'collision' or 'visual', got {geometry!r}")
    model = load_description(path)
    palm, a, b = _finger_joints(model, palm_link, finger_joints)
    fingers = [_below(model, j.child, True) for j in (a, b)]
    palm_links = [n for n in _below(model, palm, True) if n not in fingers[0] + fingers[1]]
    geoms = [
        _geoms(model, palm_links, geometry, "palm"),
        *(
            _geoms(model, f, geometry, f"finger on {j.name!r}")
            for f, j in zip(fingers, (a, b), strict=True)
        ),
    ]
    dirs = {k: Path(v) for k, v in (package_dirs or {}).items()}
    parts = _Parts(model, palm, geoms, dirs)
    R = _frame(parts, a, approach)
    boxes = _open_boxes(parts, a, b, R)
    thickness, width, length = _finger_dims(boxes[1:])
    origin, pad = _origin(parts, boxes, R, tcp_link, pad_depth, length)
    palm_box = boxes[0] - origin
    total = sum(model.links[n].mass for n in _below(model, palm, False)) if mass is None else mass
    force = min(a.effort, b.effort) if max_force is None else max_force
    for what, value, arg in (("mass", total, "mass"), ("effort limit", force, "max_force")):
        if not value > 0.0:
            raise ValidationError(
                f"the hand's {what} in {model.name!r} is {value}: give {arg}= (kg; N per finger)"
            )
    from gxprob.geometry import se3

    size = palm_box[1] - palm_box[0]
    return {
        "stroke": float(boxes[1, 0, 0] - boxes[2, 1, 0]),
        "palm_height": float(size[1]),
        "palm_width": float(size[0]),
        "palm_depth": float(size[2]),
        "finger_length": length,
        "finger_width": width,
        "finger_thickness": thickness,
        "pad_depth": pad,
        "max_force": float(force),
        "mass": float(total),
        "name": name or f"{model.name}/{palm}",
        "palm_box": tuple(float(v) for v in palm_box.reshape(-1)),
        "palm_link": palm,
        "grasp_in_palm": tuple(float(v) for v in (*(R @ origin), *se3.quat_from_rotation(R))),
    }


def _right_first(boxes: NDArray[np.float64]) -> NDArray[np.float64]:
    """The boxes (3, 2, 3) of palm and fingers with the finger on +x (the right one) second."""
    return boxes[[0, 2, 1]] if boxes[1, 0, 0] < boxes[2, 0, 0] else boxes


def _open_boxes(parts: _Parts, a: Joint, b: Joint, R: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3, 2, 3) palm, right and left finger in the grasp axes ``R`` (at the palm's origin), the
    fingers open; refused unless they open apart, symmetrically about one centre."""
    opened, closed = _open_closed(parts.model, a, b, parts)
    boxes, shut = _right_first(parts.boxes(opened, R)), _right_first(parts.boxes(closed, R))
    stroke = boxes[1, 0, 0] - boxes[2, 1, 0]
    moved = abs(boxes[1, 0, 0] + boxes[2, 1, 0] - shut[1, 0, 0] - shut[2, 1, 0]) / 2.0
    if stroke <= 0.0 or moved > 1e-3:
        raise ValidationError(
            f"the fingers of {parts.model.name!r} open to {stroke:.4g} m with their middle moving "
            f"{moved:.3g} m: gxprob models hands whose fingers open apart, symmetrically about "
            "the centre; check finger_joints and their limits"
        )
    return boxes


def _origin(
    parts: _Parts,
    boxes: NDArray[np.float64],
    R: NDArray[np.float64],
    tcp_link: str | None,
    pad_depth: float,
    length: float,
) -> tuple[NDArray[np.float64], float]:
    """The grasp centre (3,) in the grasp axes (palm origin) and the pad's depth (m)."""
    right, left = boxes[1], boxes[2]
    z_tip = float(max(right[1, 2], left[1, 2]))
    origin = np.array([0.5 * (right[0, 0] + left[1, 0]), 0.5 * (right[0, 1] + right[1, 1]), 0.0])
    if tcp_link is not None:
        poses = _link_poses(parts.model, parts.palm, {})
        if tcp_link not in poses:
            raise ValidationError(
                f"tcp_link {tcp_link!r} is not a link below {parts.palm!r}: name the link whose "
                "origin is the grasp centre, or give pad_depth="
            )
        pad_depth = 2.0 * (z_tip - float(R[:, 2] @ poses[tcp_link][:3, 3]))
    pad = min(float(pad_depth), length)
    if not pad > 0.0:
        raise ValidationError(
            f"the pad's depth is {pad:.4g} m: give a positive pad_depth, or a tcp_link behind "
            "the fingertips"
        )
    origin[2] = z_tip - 0.5 * pad
    return origin, pad
