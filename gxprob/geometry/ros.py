"""ROS clouds without a ROS install: ``sensor_msgs/PointCloud2`` messages and ROS 1 / ROS 2 bags,
through the pure-Python ``rosbags`` package.

Public entry points (their signatures are stable: the JSON service calls the first two):

- :func:`pointcloud2_to_arrays` decodes a PointCloud2 message, the object ``rosbags`` deserialises
  or any object (an ``rclpy`` message, a mapping) with the message's fields, into arrays.
- :func:`pointcloud2_from_cdr` builds a :class:`PointCloud` from ROS 2 CDR-serialised message
  bytes (what ``rclpy.serialization.serialize_message`` writes and a ROS 2 bag stores).
- :func:`read_rosbag_cloud` (``PointCloud.from_rosbag``) picks one message of a topic of a bag and
  moves it into a target frame by the bag's ``/tf_static`` tree.

Writing poses (``GraspSet.to_rosbag``) is :func:`gxprob.grasp_io.write_pose_array`.

The decoding is vectorised: the message's bytes are viewed as a numpy structured array with the
fields' offsets, byte order and ``point_step``; rows padded beyond ``width * point_step`` are cut
with ``row_step``. Points with a NaN or inf coordinate (an organised cloud's missing pixels) are
dropped whatever ``is_dense`` says.
"""

from __future__ import annotations

import logging
import os
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import CloudError, DependencyError, FileFormatError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.pointcloud import PointCloud

__all__ = [
    "FRAME_ORIGIN",
    "PointCloud2Arrays",
    "pointcloud2_from_cdr",
    "pointcloud2_to_arrays",
    "read_rosbag_cloud",
]

FloatArray = NDArray[np.float64]
logger = logging.getLogger(__name__)

FRAME_ORIGIN = "frame_origin"
"""The default viewpoint: the origin of the cloud's own frame (``header.frame_id``), where a
depth camera's driver puts the sensor, moved with the points into the target frame."""

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
TF_STATIC = "/tf_static"
_DATATYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_SIZES = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 8: 8}


class PointCloud2Arrays(NamedTuple):
    """A decoded PointCloud2, finite points only, in the message's frame.

    Attributes
    ----------
    points : (N, 3) float64
        Positions (m).
    normals : (N, 3) float64 or None
        ``normal_x, normal_y, normal_z`` when the message has them (and they are finite, nonzero).
    colors : (N, 3) uint8 or None
        RGB from a packed ``rgb`` / ``rgba`` field (float32 or uint32) or from ``r, g, b``.
    frame_id : str
        ``header.frame_id`` without a leading ``/``.
    stamp : float
        ``header.stamp`` (s).
    """

    points: FloatArray
    normals: FloatArray | None
    colors: NDArray[np.uint8] | None
    frame_id: str
    stamp: float


def _rosbags() -> ModuleType:
    try:
        import rosbags.typesys

        return rosbags.typesys
    except ImportError as exc:  # pragma: no cover - depends on the machine
        raise DependencyError(
            f"reading and writing ROS messages needs the rosbags package ({exc}): "
            "pip install rosbags"
        ) from exc


def _get(msg: Any, name: str) -> Any:
    """A field of a message object or of a mapping; a missing field raises ValidationError."""
    try:
        return msg[name] if isinstance(msg, Mapping) else getattr(msg, name)
    except (KeyError, AttributeError) as exc:
        raise ValidationError(
            f"not a sensor_msgs/PointCloud2 message: it has no field {name!r}"
        ) from exc


def _stamp(header: Any) -> float:
    stamp = _get(header, "stamp")
    if isinstance(stamp, Mapping) or hasattr(stamp, "sec") or hasattr(stamp, "nanosec"):
        return float(_get(stamp, "sec")) + 1e-9 * float(_get(stamp, "nanosec"))
    return float(_get(stamp, "secs")) + 1e-9 * float(_get(stamp, "nsecs"))  # rospy's Time


def _record(msg: Any) -> tuple[np.ndarray, dict[str, tuple[int, int]]]:
    """The points as a structured array (n,) of the wanted fields, and the fields' table."""
    height, width = int(_get(msg, "height")), int(_get(msg, "width"))
    point_step, row_step = int(_get(msg, "point_step")), int(_get(msg, "row_step"))
    order = ">" if bool(_get(msg, "is_bigendian")) else "<"
    fields: dict[str, tuple[int, int]] = {}
    for f in _get(msg, "fields"):
        name, offset, datatype = (
            str(_get(f, "name")),
            int(_get(f, "offset")),
            int(_get(f, "datatype")),
        )
        if datatype not in _DATATYPES:
            raise ValidationError(f"PointCloud2 field {name!r} has an unknown datatype {datatype}")
        if offset < 0 or offset + _SIZES[datatype] * max(int(_get(f, "count")), 1) > point_step:
            raise ValidationError(
                f"PointCloud2 field {name!r} (offset {offset}) does not fit in point_step "
                f"{point_step}; the message is malformed"
            )
        fields[name] = (offset, datatype)
    missing = [c for c in "xyz" if c not in fields]
    if missing or any(fields[c][1] not in (7, 8) for c in "xyz"):
        raise ValidationError(
            f"a PointCloud2 needs float fields x, y, z; got fields {sorted(fields)} "
            f"(missing {missing})"
        )
    if height < 0 or width < 0 or point_step <= 0 or row_step < width * point_step:
        raise ValidationError(
            f"PointCloud2 with height {height}, width {width}, point_step {point_step}, row_step "
            f"{row_step}: row_step must be at least width * point_step"
        )
    data = _get(msg, "data")
    try:
        buf = (
            np.frombuffer(data, dtype=np.uint8)
            if not isinstance(data, list)
            else np.array(data, np.uint8)
        )
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"PointCloud2 data must be bytes, got {type(data).__name__}") from exc
    if buf.size < height * row_step:
        raise ValidationError(
            f"PointCloud2 data holds {buf.size} bytes, fewer than height * row_step = "
            f"{height * row_step}; the message is truncated"
        )
    rows = buf[: height * row_step].reshape(height, row_step)[:, : width * point_step]
    wanted = {k: v for k, v in fields.items() if k in _WANTED}
    formats = []
    for name, (_, datatype) in wanted.items():
        # a packed colour is read as its four bytes, whatever type the field declares
        kind = "u4" if name in ("rgb", "rgba") and _SIZES[datatype] == 4 else _DATATYPES[datatype]
        formats.append(order + kind)
    dtype = np.dtype(
        {
            "names": list(wanted),
            "formats": formats,
            "offsets": [off for off, _ in wanted.values()],
            "itemsize": point_step,
        }
    )
    return np.ascontiguousarray(rows).reshape(-1).view(dtype), wanted


_WANTED = ("x", "y", "z", "normal_x", "normal_y", "normal_z", "rgb", "rgba", "r", "g", "b")


def pointcloud2_to_arrays(msg: Any) -> PointCloud2Arrays:
    """Decode a ``sensor_msgs/PointCloud2`` message into arrays (vectorised, no loop over points).

    Parameters
    ----------
    msg : object or mapping
        A PointCloud2 message: the object ``rosbags`` deserialises, an ``rclpy`` / ``rospy``
        message, or a mapping with the message's fields (``header``, ``height``, ``width``,
        ``fields`` (name, offset, datatype, count), ``is_bigendian``, ``point_step``,
        ``row_step``, ``data`` (bytes, a uint8 array or ``array.array``), ``is_dense``).

    Returns
    -------
    PointCloud2Arrays
        Points (N, 3) in the message's frame with rows whose x, y or z is NaN or inf dropped,
        normals and colours when the message has them, ``frame_id`` and ``stamp``.

    Raises
    ------
    ValidationError
        Not a PointCloud2 (a field missing), no float x, y, z fields, a field outside
        ``point_step``, or data shorter than ``height * row_step``.
    CloudError
        No finite point.
    """
    header = _get(msg, "header")
    frame_id, stamp = str(_get(header, "frame_id")).lstrip("/"), _stamp(header)
    rec, fields = _record(msg)
    pts = np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float64)
    keep = np.isfinite(pts).all(axis=1)
    if not keep.any():
        raise CloudError(
            f"the PointCloud2 in frame {frame_id!r} holds no finite point ({len(pts)} points, "
            "all NaN or inf, or none); check the sensor and the topic"
        )
    normals = None
    if all(f"normal_{c}" in fields for c in "xyz"):
        n = np.stack([rec[f"normal_{c}"] for c in "xyz"], axis=1).astype(np.float64)[keep]
        if np.isfinite(n).all() and np.all(np.linalg.norm(n, axis=1) > 1e-9):
            normals = n
        else:
            logger.warning("PointCloud2 normals with NaN, inf or zero length: normals dropped")
    colors = None
    packed = "rgb" if "rgb" in fields else "rgba" if "rgba" in fields else None
    if packed is not None and fields[packed][1] in (6, 7):
        v = rec[packed][keep].astype(np.uint32)
        colors = np.stack([(v >> 16) & 255, (v >> 8) & 255, v & 255], axis=1).astype(np.uint8)
    elif all(c in fields for c in "rgb"):
        colors = np.stack([rec[c][keep] for c in "rgb"], axis=1).astype(np.uint8)
    if not keep.all():
        logger.info("PointCloud2: dropped %d points with NaN or inf", int((~keep).sum()))
    return PointCloud2Arrays(pts[keep], normals, colors, frame_id, stamp)


def _viewpoint(viewpoint: ArrayLike | str | None) -> FloatArray | None:
    if isinstance(viewpoint, str):
        if viewpoint != FRAME_ORIGIN:
            raise ValidationError(
                f"viewpoint must be {FRAME_ORIGIN!r}, None or an (3,) position, got {viewpoint!r}"
            )
        return np.zeros(3)
    return None if viewpoint is None else np.asarray(viewpoint, dtype=np.float64)


def pointcloud2_from_cdr(
    data: bytes, viewpoint: ArrayLike | str | None = FRAME_ORIGIN
) -> PointCloud:
    """A :class:`PointCloud` from a ROS 2 CDR-serialised ``sensor_msgs/msg/PointCloud2``.

    Parameters
    ----------
    data : bytes
        The serialised message (``rclpy.serialization.serialize_message(msg)``, or a ROS 2
        bag's raw record), CDR with its 4-byte encapsulation header.
    viewpoint : "frame_origin", None or (3,) array_like
        The sensor position in the message's frame: by default its origin (where a depth
        camera's driver puts the sensor); None for none.

    Returns
    -------
    PointCloud
        In the message's frame (``header.frame_id``; the frame is not stored in the cloud).

    Raises
    ------
    ValidationError
        Bytes that do not deserialise as a PointCloud2, or a malformed message (see
        :func:`pointcloud2_to_arrays`).
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise ValidationError(f"expected CDR bytes of a PointCloud2, got {type(data).__name__}")
    store = _rosbags().get_typestore(_rosbags().Stores.ROS2_HUMBLE)
    try:
        msg = store.deserialize_cdr(bytes(data), POINTCLOUD2)
    except Exception as exc:  # rosbags raises plain struct/index/value errors on garbage
        raise ValidationError(
            f"the bytes are not a CDR-serialised sensor_msgs/msg/PointCloud2 ({exc!r}); send "
            "rclpy.serialization.serialize_message(msg) of a PointCloud2"
        ) from exc
    arrays = pointcloud2_to_arrays(msg)
    return PointCloud(arrays.points, arrays.normals, _viewpoint(viewpoint))


# -- bags -----------------------------------------------------------------------------------------
def _open_reader(path: str | os.PathLike[str]) -> Any:
    p = Path(path)
    if not p.exists():
        raise FileFormatError(f"{p}: no such bag; check the path")
    if not (p.is_dir() or p.suffix in (".bag", ".mcap", ".db3")):
        raise FileFormatError(
            f"{p}: not a ROS bag: give a ROS 1 .bag file, a ROS 2 bag folder (with its "
            "metadata.yaml) or a ROS 2 .mcap / .db3 file"
        )
    _rosbags()
    from rosbags.highlevel import AnyReader

    try:
        return AnyReader([p])
    except Exception as exc:  # AnyReaderError, FileNotFoundError, ReaderError
        raise FileFormatError(f"{p}: rosbags cannot read it as a bag ({exc})") from exc


def _pick(stamps: list[int], start: int, index: int | None, time: float | None, topic: str) -> int:
    n = len(stamps)
    if index is not None and time is not None:
        raise ValidationError("give index= or time=, not both")
    if time is not None:
        t = float(time)
        if not np.isfinite(t):
            raise ValidationError(f"time must be a finite number of seconds, got {time!r}")
        return int(np.argmin(np.abs(np.asarray(stamps, dtype=np.float64) - (start + t * 1e9))))
    i = 0 if index is None else index
    if isinstance(i, bool) or not isinstance(i, int | np.integer) or not -n <= i < n:
        raise ValidationError(
            f"index {index!r} is out of range: topic {topic!r} holds {n} messages "
            f"(index 0 to {n - 1}, or negative from the end)"
        )
    return int(i) % n


def read_rosbag_cloud(
    path: str | os.PathLike[str],
    topic: str,
    *,
    index: int | None = None,
    time: float | None = None,
    target_frame: str | None = None,
    viewpoint: ArrayLike | str | None = FRAME_ORIGIN,
) -> PointCloud:
    """One PointCloud2 of a ROS 1 or ROS 2 bag; see :meth:`PointCloud.from_rosbag`."""
    if not isinstance(topic, str) or not topic:
        raise ValidationError(f"topic must be a topic name such as '/camera/points', got {topic!r}")
    reader = _open_reader(path)
    try:
        with reader:
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns:
                known = ", ".join(sorted(f"{c.topic} ({c.msgtype})" for c in reader.connections))
                raise ValidationError(
                    f"{path}: no topic {topic!r} in the bag; it holds {known or 'no topics'}"
                )
            if any(c.msgtype != POINTCLOUD2 for c in conns):
                raise ValidationError(
                    f"{path}: topic {topic!r} holds {conns[0].msgtype}, not {POINTCLOUD2}"
                )
            stamps = [t for _, t, _ in reader.messages(connections=conns)]
            i = _pick(stamps, reader.start_time, index, time, topic)
            con, _, raw = next(iter(reader.messages(conns, stamps[i], stamps[i] + 1)))
            arrays = pointcloud2_to_arrays(reader.deserialize(raw, con.msgtype))
            logger.info("%s: message %d of %d on %s, frame %r", path, i, len(stamps), topic,
                        arrays.frame_id)  # fmt: skip
            T = np.eye(4)
            if target_frame is not None and target_frame.lstrip("/") != arrays.frame_id:
                T = _static_chain(reader, arrays.frame_id, target_frame.lstrip("/"), path)
    except (FileFormatError, ValidationError, CloudError):
        raise
    except Exception as exc:  # a corrupt bag: rosbags' reader and deserialiser errors
        raise FileFormatError(f"{path}: the bag is corrupt or unreadable ({exc!r})") from exc
    vp = _viewpoint(viewpoint)
    cloud = PointCloud(arrays.points, arrays.normals, np.zeros(3) if vp is not None else None)
    cloud = cloud.transformed(T)
    if vp is not None and not isinstance(viewpoint, str):
        cloud = PointCloud(cloud.points, cloud.normals, vp)  # given in the output frame
    return cloud


def _static_chain(reader: Any, source: str, target: str, path: object) -> FloatArray:
    """``T_target_source`` (4, 4) composed along the bag's ``/tf_static`` tree (either way)."""
    conns = [c for c in reader.connections if c.topic == TF_STATIC]
    graph: dict[str, list[tuple[str, FloatArray]]] = {}
    for con, _, raw in reader.messages(connections=conns):
        for tf in reader.deserialize(raw, con.msgtype).transforms:
            parent, child = tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/")
            tr, q = tf.transform.translation, tf.transform.rotation
            quat = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
            quat = quat / max(float(np.linalg.norm(quat)), 1e-300)
            T_pc = se3.matrix_from_pos_quat([tr.x, tr.y, tr.z], quat)  # child coords -> parent
            graph.setdefault(child, []).append((parent, T_pc))
            graph.setdefault(parent, []).append((child, se3.invert(T_pc, check=False)))
    found: dict[str, FloatArray] = {source: np.eye(4)}  # frame -> T_frame_source
    queue = deque([source])
    while queue:
        frame = queue.popleft()
        for nxt, M in graph.get(frame, []):
            if nxt not in found:
                found[nxt] = M @ found[frame]
                queue.append(nxt)
    if target not in found:
        raise ValidationError(
            f"{path}: no chain of static transforms from the cloud's frame {source!r} to "
            f"{target!r} on {TF_STATIC} (frames there: {sorted(graph) or 'none'}); only "
            f"{TF_STATIC} is read: leave target_frame out to keep the cloud's frame"
        )
    return found[target]
