"""Between the knowledge base's records and the service's JSON: clouds in (npz or ROS 2
``sensor_msgs/PointCloud2`` bytes), objects, affordances, events and trials out.

JSON has no ``inf`` or ``NaN``: :func:`plain` turns them into ``null`` (an affordance's distances
may be infinite) and numpy scalars and arrays into Python numbers and lists.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gxprob.cli_json import plain
from gxprob.errors import DependencyError, FileFormatError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.knowledge.records import Event, ObjectRecord

__all__ = [
    "CLOUD_FORMATS",
    "ServiceTrial",
    "decode_cloud",
    "event_json",
    "object_json",
    "plain",
    "pose_matrix",
]

CLOUD_FORMATS = ("npz", "pointcloud2")
"""The cloud encodings ``/observe`` takes: ``npz`` (arrays ``points`` (n, 3), optional ``normals``
(n, 3) and ``viewpoint`` (3,), as ``PointCloud.to_bytes`` writes) and ``pointcloud2`` (a ROS 2
CDR-serialised ``sensor_msgs/msg/PointCloud2``, the bytes of a ``rclpy.serialization``
``serialize_message``)."""


def decode_cloud(data: bytes, fmt: str) -> tuple[PointCloud, str | None]:
    """The cloud in ``data`` and, for a PointCloud2, the frame its message names.

    Raises
    ------
    FileFormatError
        Bytes that are not a cloud of that format.
    DependencyError
        ``pointcloud2`` without :mod:`gxprob.geometry.ros` (a gxprob without the ROS reader).
    """
    if fmt == "npz":
        from gxprob.geometry.cloud_io import cloud_from_npz

        return cloud_from_npz(data, "the uploaded npz"), None
    try:
        from gxprob.geometry.ros import pointcloud2_from_cdr  # type: ignore[import-not-found]
    except ImportError as exc:
        raise DependencyError(
            "this gxprob has no ROS PointCloud2 reader (gxprob.geometry.ros); send the cloud as "
            "npz (format=npz: arrays points, optional normals and viewpoint), or update gxprob"
        ) from exc
    found = pointcloud2_from_cdr(bytes(data))
    frame_id = None
    if isinstance(found, tuple):  # (cloud, frame_id) or a cloud alone
        found, frame_id = found[0], (found[1] if len(found) > 1 else None)
    if not isinstance(found, PointCloud):
        raise FileFormatError("the PointCloud2 reader returned no point cloud")
    return found, None if frame_id is None else str(frame_id)


def pose_matrix(position: list[float], quaternion_xyzw: list[float]) -> np.ndarray:
    """(4, 4) pose of a position (m) and an xyzw quaternion (a PoseError when not unit)."""
    from gxprob.geometry import se3

    return se3.matrix_from_pos_quat(np.asarray(position), np.asarray(quaternion_xyzw))


def object_json(record: ObjectRecord) -> dict[str, Any]:
    """An object: id, name, views, length (m), its frame and the attribute posteriors."""
    return plain(
        {
            "id": record.id,
            "name": record.name,
            "n_views": record.n_views,
            "length": record.length,
            "frame": record.frame.to_dict(),
            "attributes": record.attributes,
            "attribute_std": record.attribute_std,
        }
    )


def event_json(event: Event) -> dict[str, Any]:
    """An event of the log: id, kind, payload and its time (s since the epoch)."""
    return plain(
        {"id": event.id, "kind": event.kind, "payload": event.payload, "time": event.created_at}
    )


@dataclass(frozen=True)
class ServiceTrial:
    """A trial a client reports, in the form ``KnowledgeBase.record_trial`` takes (``success``,
    ``task``, ``object_name`` and ``to_dict``, the keys of a simulated TrialResult's dict where
    they apply)."""

    success: bool
    task: str | None
    object_name: str
    stage: str
    grasp: list[list[float]] | None = None
    width: float | None = None
    lift_height: float | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The stored JSON of the trial."""
        return plain(
            {
                "success": self.success,
                "stage": self.stage,
                "task": self.task,
                "object_name": self.object_name,
                "seed": None,
                "grasp": self.grasp,
                "width": self.width,
                "lift_height": self.lift_height,
                "info": self.info,
            }
        )
