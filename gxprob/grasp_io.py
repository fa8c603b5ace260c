"""Planned grasps out, in formats other tools read: ACRONYM's HDF5 layout (h5py) and
``geometry_msgs/PoseArray`` in a ROS 1 or ROS 2 bag (rosbags). :class:`~gxprob.grasp.GraspSet`'s
``to_acronym`` and ``to_rosbag`` delegate here; h5py and rosbags are imported on first use.

ACRONYM (Eppner, Mousavian and Fox, ICRA 2021) stores one object's grasps in an HDF5 file:
``grasps/transforms`` (N, 4, 4), the hand's pose with +z the approach and +x the closing axis
like gxprob's grasp frame, but with the origin at the hand's base (the Franka hand's
``panda_hand`` frame, its fingertips 0.112 m ahead) instead of midway between the pads;
``grasps/qualities/flex/object_in_gripper`` (N,) the simulated outcome; ``gripper/type`` and
``gripper/configuration``; ``object/file`` and ``object/scale`` the mesh.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gxprob.errors import DependencyError, FileFormatError, ShapeError, ValidationError
from gxprob.geometry import se3
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec

__all__ = ["acronym_base_offset", "to_acronym", "write_pose_array"]

logger = logging.getLogger(__name__)


def _import(name: str) -> ModuleType:
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError as exc:  # pragma: no cover - depends on the machine
        raise DependencyError(f"{name} is needed here ({exc}): pip install {name}") from exc


def acronym_base_offset(gripper: GripperSpec) -> float:
    """z of the hand's base (the palm's back face) in gxprob's grasp frame (m, negative):
    ``pad_depth / 2 - finger_length - palm_depth``, by :func:`gxprob.hand.hand_boxes`' model."""
    return 0.5 * gripper.pad_depth - gripper.finger_length - gripper.palm_depth


def to_acronym(
    grasps: Any,
    path: str | os.PathLike[str],
    gripper: GripperSpec | None = None,
    *,
    success: ArrayLike | None = None,
    object_file: str | None = None,
    object_scale: float = 1.0,
) -> Path:
    """Write a :class:`~gxprob.grasp.GraspSet` in ACRONYM's HDF5 layout (see
    :meth:`~gxprob.grasp.GraspSet.to_acronym`); written to a temporary name and moved into place.

    Parameters
    ----------
    grasps : GraspSet
        (Typed loosely: this module sits beside ``gxprob.grasp``, which imports it.)
    path : path-like
        The ``.h5`` file (replaced if it exists).
    gripper : GripperSpec, optional
        The hand the grasps were planned for; gxprob's reference hand by default.
    success : (k,) bool array_like, optional
        Trial outcomes, written as ``grasps/qualities/flex/object_in_gripper`` (the label
        ACRONYM's loaders read); by default ``grasps.info["success"]`` when present, else none.
    object_file, object_scale : str, float
        ``object/file`` and ``object/scale``, the object's mesh, when given.
    """
    gripper = DEFAULT_GRIPPER if gripper is None else gripper
    if not isinstance(gripper, GripperSpec):
        raise ValidationError(f"gripper must be a GripperSpec, got {type(gripper).__name__}")
    k = len(grasps)
    p = Path(path)
    if not p.parent.is_dir():
        raise FileFormatError(f"{p}: the folder {p.parent} does not exist; create it first")
    outcome = None
    if success is None and "success" in grasps.info:
        success = grasps.info["success"]
    if success is not None:
        outcome = np.asarray(success)
        if outcome.shape != (k,) or outcome.dtype.kind not in "bi":
            raise ShapeError(f"success must be ({k},) booleans, one per grasp, got {outcome.shape}")
    shift = np.eye(4)
    shift[2, 3] = acronym_base_offset(gripper)
    transforms = grasps.poses @ shift
    width = gripper.stroke if np.isnan(grasps.width) else float(grasps.width)
    h5py = _import("h5py")
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        with h5py.File(tmp, "w") as f:
            f.create_dataset("grasps/transforms", data=transforms)
            q = "grasps/qualities/"
            if outcome is not None:  # ACRONYM's label: only from executed trials, never invented
                f.create_dataset(q + "flex/object_in_gripper", data=outcome.astype(np.int64))
                f[q + "flex/object_in_gripper"].attrs["source"] = (
                    "gxprob trials (PyBullet), not FleX"
                )
            for name in ("scores", "f1", "f2", "fractions"):
                f.create_dataset(q + "gxprob/" + name, data=getattr(grasps, name))
            f.create_dataset(q + "gxprob/prototypes", data=grasps.prototypes)
            f.create_dataset("gripper/type", data="gxprob_parallel_jaw")
            f.create_dataset("gripper/configuration", data=np.array([width / 2.0, width / 2.0]))
            for key, value in gripper.to_dict().items():
                f["gripper"].attrs[key] = value
            if object_file is not None:
                f.create_dataset("object/file", data=str(object_file))
                f.create_dataset("object/scale", data=float(object_scale))
            f.attrs["gxprob_grasp_frame_to_transform_z"] = acronym_base_offset(gripper)
            for key in ("object", "task"):
                if isinstance(grasps.info.get(key), str):
                    f.attrs[key] = grasps.info[key]
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)
    return p


def write_pose_array(
    path: str | os.PathLike[str],
    topic: str,
    poses: ArrayLike,
    *,
    frame_id: str = "world",
    version: int = 2,
    stamp: float = 0.0,
) -> Path:
    """Write poses as one ``geometry_msgs/PoseArray`` message to a new bag.

    Parameters
    ----------
    path : path-like
        The bag to create: a folder for ROS 2 (``version=2``: rosbag2 format 8, SQLite storage),
        a ``.bag`` file for ROS 1 (``version=1``). It must not exist.
    topic : str
        Topic name, e.g. ``/gxprob/grasps``.
    poses : (k, 4, 4) array_like
        Rigid transforms (m); written as positions and xyzw orientations.
    frame_id : str
        ``header.frame_id`` of the message.
    version : {1, 2}
        ROS 1 (Noetic message definitions) or ROS 2 (Humble's).
    stamp : float
        ``header.stamp`` and the record time (s since the epoch).

    Raises
    ------
    FileFormatError
        The path exists, or its folder does not.
    ValidationError
        Not rigid transforms, a bad version or topic.
    """
    T = se3.validate_pose(np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4))
    if isinstance(version, bool) or version not in (1, 2):
        raise ValidationError(f"version must be 1 (ROS 1) or 2 (ROS 2), got {version!r}")
    if not isinstance(topic, str) or not topic.startswith("/"):
        raise ValidationError(f"topic must be a ROS topic name starting with '/', got {topic!r}")
    p = Path(path)
    if p.exists():
        raise FileFormatError(
            f"{p} exists; bags are never overwritten: remove it or pick a new name"
        )
    if not p.parent.is_dir():
        raise FileFormatError(f"{p}: the folder {p.parent} does not exist; create it first")
    if version == 1 and p.suffix != ".bag":
        raise FileFormatError(f"{p}: a ROS 1 bag is a .bag file; name it {p.name}.bag")
    typesys = _import("rosbags.typesys")
    store = typesys.get_typestore(
        typesys.Stores.ROS1_NOETIC if version == 1 else typesys.Stores.ROS2_HUMBLE
    )
    msgtype = "geometry_msgs/msg/PoseArray"
    sec = int(np.floor(float(stamp)))  # split first: float seconds * 1e9 loses the nanoseconds
    ns = sec * 10**9 + round((float(stamp) - sec) * 1e9)
    msg = _pose_array(store.types, T, frame_id, version, ns)
    if version == 1:
        writer: Any = _import("rosbags.rosbag1").Writer(p)
        data = store.serialize_ros1(msg, msgtype)
    else:
        writer = _import("rosbags.rosbag2").Writer(p, version=8)
        data = store.serialize_cdr(msg, msgtype)
    with writer:
        con = writer.add_connection(topic, msgtype, typestore=store)
        writer.write(con, ns, data)
    return p


def _pose_array(ty: Any, T: np.ndarray, frame_id: str, version: int, ns: int) -> Any:
    time = ty["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    extra = {"seq": 0} if version == 1 else {}  # ROS 1's Header has a sequence number
    header = ty["std_msgs/msg/Header"](**extra, stamp=time, frame_id=str(frame_id))
    pos, quat = se3.pos_quat_from_matrix(T, check=False)
    Pose, Point, Quat = (ty[f"geometry_msgs/msg/{n}"] for n in ("Pose", "Point", "Quaternion"))
    poses = [
        Pose(position=Point(x=float(a), y=float(b), z=float(c)),
             orientation=Quat(x=float(qx), y=float(qy), z=float(qz), w=float(qw)))
        for (a, b, c), (qx, qy, qz, qw) in zip(pos, quat, strict=True)
    ]  # fmt: skip
    return ty["geometry_msgs/msg/PoseArray"](header=header, poses=poses)
