"""The free-floating parallel-jaw gripper: its URDF (built from a GripperSpec) and its control.

The URDF's base link frame *is* the grasp frame: origin midway between the finger pads, +z the
approach direction (palm towards fingertips), +x the closing axis, +y = z x x. The palm is a box of
``palm_width x palm_height x palm_depth`` behind the fingers (or where ``GripperSpec.palm_box``
puts it: a hand read by ``GripperSpec.from_urdf`` is built from the same boxes as the planner's
collision model, not from its meshes); each finger is a box of
``finger_thickness x finger_width x finger_length`` on a prismatic joint along x whose value is the
distance of its inner face from the centre (0 closed, ``stroke / 2`` fully open). The contact pad is
the last ``pad_depth`` of the finger's inner face, and the grasp origin lies in its middle.

The hand floats free: a fixed constraint (``createConstraint(JOINT_FIXED)``) ties it to a target pose
that :meth:`Gripper.drive` moves with ``changeConstraint``; the fingers close under velocity control
with the force limit ``GripperSpec.max_force`` per finger, coupled by a gear constraint (equal and
opposite, like the hand's mechanism) so that they meet on the grasp centre.
:meth:`Gripper.clearance` measures, without physics, how far the hand at given poses stays from
other bodies (the swept check of a trial's kinematic approach, :mod:`gxprob.sim.trial`).
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import ValidationError
from gxprob.geometry import se3
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec, hand_boxes
from gxprob.sim.client import Client

__all__ = ["FINGER_FRICTION", "Gripper", "default_urdf_path", "gripper_urdf", "urdf_path_for"]

log = logging.getLogger(__name__)

FINGER_FRICTION = 1.0
"""Lateral friction of the finger pads (rubber). PyBullet multiplies the two bodies' coefficients."""
FINGER_MASS = 0.015
"""Mass of one finger (kg); the palm carries the rest of ``GripperSpec.mass``."""
FINGER_SPEED = 0.2
"""Closing and opening speed of one finger (m/s)."""
HOLD_FORCE = 2000.0
"""Force limit of the constraint that carries the hand (N); far above what a grasp needs."""
_ASSET = "gxprob_hand.urdf"


def _box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    x, y, z = size
    return (
        mass * (y * y + z * z) / 12.0,
        mass * (x * x + z * z) / 12.0,
        mass * (x * x + y * y) / 12.0,
    )


def _link(name: str, mass: float, size: tuple[float, float, float], xyz: tuple[float, ...]) -> str:
    ixx, iyy, izz = _box_inertia(mass, size)
    pos = " ".join(f"{v:.6g}" for v in xyz)
    dims = " ".join(f"{v:.6g}" for v in size)
    geom = f'<origin xyz="{pos}" rpy="0 0 0"/><geometry><box size="{dims}"/></geometry>'
    return (
        f'  <link name="{name}">\n'
        f'    <contact><lateral_friction value="{FINGER_FRICTION}"/>'
        '<spinning_friction value="0.001"/><rolling_friction value="0.0"/></contact>\n'
        f'    <inertial><origin xyz="{pos}" rpy="0 0 0"/><mass value="{mass:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>\n'
        f'    <visual>{geom}<material name="grey"><color rgba="0.6 0.6 0.65 1"/></material></visual>\n'
        f"    <collision>{geom}</collision>\n"
        "  </link>\n"
    )


def _centre_size(box: NDArray[np.float64]) -> tuple[tuple[float, ...], tuple[float, float, float]]:
    """Centre ``(3,)`` and size ``(3,)`` of a box ``[lo, hi]`` (2, 3), as tuples of floats."""
    lo, hi = box
    size = hi - lo
    return tuple(float(v) for v in 0.5 * (lo + hi)), (
        float(size[0]),
        float(size[1]),
        float(size[2]),
    )


def gripper_urdf(spec: GripperSpec) -> str:
    """URDF text of the hand described by ``spec`` (base link frame = grasp frame).

    The link boxes are those of :func:`gxprob.hand.hand_boxes` with the fingers closed (width 0):
    the palm is fixed in the base frame, and each finger's link frame sits on the grasp frame's
    z axis at the height of the finger's centre, so that the prismatic joint's value is the
    distance of the finger's inner face from the centre.

    Parameters
    ----------
    spec : GripperSpec
        Dimensions (m), force limit (N) and mass (kg).

    Returns
    -------
    str
        The URDF document.
    """
    palm_mass = spec.mass - 2.0 * FINGER_MASS
    if palm_mass <= 0.0:
        raise ValidationError(
            f"GripperSpec.mass {spec.mass} kg is too small: each finger weighs {FINGER_MASS} kg"
        )
    boxes = hand_boxes(spec, 0.0)  # palm, right finger, left finger; the fingers closed
    palm_at, palm = _centre_size(boxes[0])
    (x_right, _, z_finger), finger = _centre_size(boxes[1])
    (x_left, _, _), _ = _centre_size(boxes[2])
    joints = ""
    for side, sign in (("left", -1.0), ("right", 1.0)):
        joints += (
            f'  <joint name="finger_{side}_joint" type="prismatic">\n'
            f'    <parent link="palm"/><child link="finger_{side}"/>\n'
            f'    <origin xyz="0 0 {z_finger:.6g}" rpy="0 0 0"/><axis xyz="{sign:g} 0 0"/>\n'
            f'    <limit lower="0" upper="{spec.stroke / 2.0:.6g}" effort="{spec.max_force:.6g}" '
            f'velocity="{FINGER_SPEED:.6g}"/>\n'
            "  </joint>\n"
        )
    name = escape(spec.name, {'"': "&quot;"})  # a name read from a robot description
    return (
        '<?xml version="1.0"?>\n'
        f"<!-- gxprob parallel-jaw hand '{name.replace('--', '- -')}', generated by "
        "gxprob.sim.gripper.gripper_urdf; base link frame = grasp frame -->\n"
        f'<robot name="{name}">\n'
        + _link("palm", palm_mass, palm, palm_at)
        + _link("finger_left", FINGER_MASS, finger, (x_left, 0.0, 0.0))
        + _link("finger_right", FINGER_MASS, finger, (x_right, 0.0, 0.0))
        + joints
        + "</robot>\n"
    )


def default_urdf_path() -> Path:
    """Path of the shipped URDF of :data:`~gxprob.hand.DEFAULT_GRIPPER`."""
    return Path(str(resources.files("gxprob.sim") / "assets" / _ASSET))


def urdf_path_for(spec: GripperSpec, cache_dir: Path) -> Path:
    """The shipped URDF for the default spec; otherwise one generated into ``cache_dir``."""
    if spec == DEFAULT_GRIPPER:
        return default_urdf_path()
    text = gripper_urdf(spec)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = cache_dir / "grippers" / f"{digest}.urdf"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{np.random.default_rng().integers(1 << 30)}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return path


@dataclass
class Gripper:
    """A loaded hand in one scene.

    Attributes
    ----------
    client : Client
        The scene's PyBullet client.
    body : int
        Body id of the hand.
    spec : GripperSpec
        Its dimensions.
    fingers : tuple[int, int]
        Joint (= link) indices of the left and right finger.
    constraint : int
        Id of the fixed constraint that carries the hand.
    """

    client: Client
    body: int
    spec: GripperSpec
    fingers: tuple[int, int]
    constraint: int
    _com_offset: NDArray[np.float64]  # (4, 4) base COM frame in the grasp (link) frame

    def __post_init__(self) -> None:
        # the offset and its inverse as (position, quaternion), for pybullet.multiplyTransforms
        pos, quat = se3.pos_quat_from_matrix(self._com_offset, check=False)
        ipos, iquat = se3.pos_quat_from_matrix(
            se3.invert(self._com_offset, check=False), check=False
        )
        self._offset = (pos.tolist(), quat.tolist())
        self._inverse = (ipos.tolist(), iquat.tolist())
        self._quats: dict[bytes, list[float]] = {}

    def _pos_quat(self, pose: NDArray[np.float64]) -> tuple[list[float], list[float]]:
        """Position (3,) and xyzw quaternion (4,) of ``pose`` (4, 4) as lists.

        The quaternions of the last few rotations are kept: a trial's poses share a few rotations
        (pre-grasp, grasp and the path between them, the parking pose), and a conversion costs
        about 50 us.
        """
        return np.asarray(pose[:3, 3], dtype=np.float64).tolist(), self.quaternion(pose[:3, :3])

    def quaternion(self, rotation: NDArray[np.float64]) -> list[float]:
        """The xyzw quaternion (4,) of ``rotation`` (3, 3), from the cache of the last few
        rotations converted (:func:`gxprob.geometry.se3.quat_from_rotation`, about 50 us a call)."""
        R = np.ascontiguousarray(rotation, dtype=np.float64)
        key = R.tobytes()
        quat = self._quats.get(key)
        if quat is None:
            quat = se3.quat_from_rotation(R).tolist()
            if len(self._quats) >= 8:
                del self._quats[next(iter(self._quats))]
            self._quats[key] = quat
        return quat

    @classmethod
    def load(
        cls, client: Client, spec: GripperSpec, urdf: Path, pose: NDArray[np.float64]
    ) -> Gripper:
        """Load the hand from ``urdf`` at ``pose`` (4, 4) and attach its carrying constraint."""
        p = client.p
        pos, quat = se3.pos_quat_from_matrix(pose, check=False)
        body = client.call("loadURDF", str(urdf), pos.tolist(), quat.tolist(), useFixedBase=False)
        info = client.call("getDynamicsInfo", body, -1)
        com = se3.matrix_from_pos_quat(np.asarray(info[3]), np.asarray(info[4]))
        names = {
            client.call("getJointInfo", body, j)[1].decode(): j
            for j in range(client.call("getNumJoints", body))
        }
        fingers = (names["finger_left_joint"], names["finger_right_joint"])
        for link in (-1, *fingers):
            client.call(
                "changeDynamics",
                body,
                link,
                lateralFriction=FINGER_FRICTION,
                linearDamping=0.0,
                angularDamping=0.0,
            )
        inv_com = se3.invert(com, check=False)
        ppos, pquat = se3.pos_quat_from_matrix(inv_com, check=False)
        cid = client.call(
            "createConstraint",
            body,
            -1,
            -1,
            -1,
            p.JOINT_FIXED,
            [0.0, 0.0, 0.0],
            ppos.tolist(),
            pos.tolist(),
            parentFrameOrientation=pquat.tolist(),
            childFrameOrientation=quat.tolist(),
        )
        client.call("changeConstraint", cid, maxForce=HOLD_FORCE)
        # couple the fingers like the hand's mechanism: equal and opposite, centred on the grasp
        gear = client.call(
            "createConstraint",
            body,
            fingers[0],
            body,
            fingers[1],
            p.JOINT_GEAR,
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
        )
        client.call("changeConstraint", gear, gearRatio=-1.0, erp=0.2, maxForce=spec.max_force)
        grip = cls(client, body, spec, fingers, cid, com)
        grip.teleport(pose, spec.stroke)
        return grip

    # -- state --------------------------------------------------------------------------------------
    def pose(self) -> NDArray[np.float64]:
        """(4, 4) current grasp frame in the world."""
        pos, quat = self.client.call("getBasePositionAndOrientation", self.body)
        return self.client.matrix(*self.client.p.multiplyTransforms(pos, quat, *self._inverse))

    def opening(self) -> float:
        """Current distance between the finger pads (m)."""
        states = self.client.call("getJointStates", self.body, list(self.fingers))
        return float(states[0][0] + states[1][0])

    def teleport(self, pose: NDArray[np.float64], width: float) -> None:
        """Put the hand at ``pose`` (4, 4) with the fingers ``width`` apart, at rest, without physics."""
        p, (pos, quat) = self.client.p, self._pos_quat(pose)
        com = p.multiplyTransforms(pos, quat, *self._offset)  # the base COM frame, pose @ offset
        self.client.call("resetBasePositionAndOrientation", self.body, *com)
        self.client.call("resetBaseVelocity", self.body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        for j in self.fingers:
            self.client.call("resetJointState", self.body, j, width / 2.0, 0.0)
        self.hold_fingers(width)
        self._drive(pos, quat)

    def clearance(
        self, poses: NDArray[np.float64], bodies: list[int], cap: float
    ) -> NDArray[np.float64]:
        """Distances (m) from the hand at each of ``poses`` (n, 4, 4) to each of ``bodies`` (m,).

        The fingers stay as they are. Returns (n, m): the smallest distance between the hand and the
        body (negative: penetration), or ``cap`` when they are ``cap`` or more apart. The hand is
        moved without physics and left at the last pose: :meth:`teleport` it before stepping.
        """
        com = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4) @ self._com_offset
        pos, quat = se3.pos_quat_from_matrix(com, check=False)  # batched, no conversion per pose
        out = np.full((len(com), len(bodies)), float(cap))
        # PyBullet answers one pair at one pose per call: a loop over the few poses of a path
        for k in range(len(com)):
            self.client.call(
                "resetBasePositionAndOrientation", self.body, pos[k].tolist(), quat[k].tolist()
            )
            for j, body in enumerate(bodies):
                points = self.client.call("getClosestPoints", self.body, body, cap)
                if points:
                    out[k, j] = min(cap, min(pt[8] for pt in points))
        return out

    def drive(self, pose: NDArray[np.float64]) -> None:
        """Move the carrying constraint's target to ``pose`` (4, 4); physics pulls the hand there."""
        self._drive(*self._pos_quat(pose))

    def _drive(self, pos: list[float], quat: list[float]) -> None:
        self.client.call(
            "changeConstraint",
            self.constraint,
            jointChildPivot=pos,
            jointChildFrameOrientation=quat,
            maxForce=HOLD_FORCE,
        )

    # -- fingers ------------------------------------------------------------------------------------
    def hold_fingers(self, width: float) -> None:
        """Keep the fingers at ``width`` apart under position control."""
        p = self.client.p
        self.client.call(
            "setJointMotorControlArray",
            self.body,
            list(self.fingers),
            p.POSITION_CONTROL,
            targetPositions=[width / 2.0, width / 2.0],
            forces=[self.spec.max_force, self.spec.max_force],
        )

    def close(self, force: float | None = None) -> None:
        """Start closing both fingers at :data:`FINGER_SPEED`, each pushing with at most ``force`` (N)."""
        force = self.spec.max_force if force is None else force
        p = self.client.p
        self.client.call(
            "setJointMotorControlArray",
            self.body,
            list(self.fingers),
            p.VELOCITY_CONTROL,
            targetVelocities=[-FINGER_SPEED, -FINGER_SPEED],
            forces=[force, force],
        )

    def open(self) -> None:
        """Start opening both fingers to the full stroke."""
        p = self.client.p
        self.client.call(
            "setJointMotorControlArray",
            self.body,
            list(self.fingers),
            p.VELOCITY_CONTROL,
            targetVelocities=[FINGER_SPEED, FINGER_SPEED],
            forces=[self.spec.max_force, self.spec.max_force],
        )

    def finger_contacts(self, body: int) -> tuple[int, int]:
        """Number of contact points of the left and right finger with ``body``."""
        left = self.client.call("getContactPoints", self.body, body, self.fingers[0])
        right = self.client.call("getContactPoints", self.body, body, self.fingers[1])
        return len(left), len(right)
