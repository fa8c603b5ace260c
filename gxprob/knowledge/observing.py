"""Observing objects: adding views (voxelised, normals oriented, frame and attributes measured)
and reading objects and their stored views back. A mixin of
:class:`~gxprob.knowledge.base.KnowledgeBase`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import sqlalchemy as sa

from gxprob.attributes.shape import measure
from gxprob.constants import tol
from gxprob.errors import CloudError, ValidationError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.knowledge import schema
from gxprob.knowledge.access import KnowledgeBaseAccess
from gxprob.knowledge.integrity import cloud_digest
from gxprob.knowledge.records import ObjectRecord, validate_name, validate_simulated

__all__ = ["MAX_OBJECT_LENGTH", "VIEW_VOXEL", "ObservingMixin"]

MAX_OBJECT_LENGTH = 2.0
"""The longest object (m, its main axis) a view may show: the planner's hands hold objects, not
rooms; a longer one is most often a cloud in millimetres."""

#: Voxel size (m) of the stored, measured view: 3 mm keeps the detail a gripper feels.
VIEW_VOXEL = 0.003


class ObservingMixin(KnowledgeBaseAccess):
    """``observe``, ``object``, ``objects`` and ``view`` of a knowledge base."""

    def observe(
        self,
        cloud: PointCloud,
        name: str,
        *,
        segment: bool = False,
        simulated: Mapping[str, Any] | Any | None = None,
    ) -> ObjectRecord:
        """Add a view of an object (a new object, or another view of a known one).

        The view is voxelised (3 mm), its normals estimated towards the viewpoint when missing, its
        PCA frame and attributes measured, and the object's attribute belief updated.

        Parameters
        ----------
        cloud : PointCloud
            The object's points in the world frame; with ``segment=True`` a scene cloud from which
            the supporting plane is removed and the largest cluster kept.
        name : str
            The object's name; a known name adds a view to that object.
        segment : bool
            Remove the table plane and keep the largest cluster first.
        simulated : mapping or dataclass, optional
            The simulated object the view was taken of (e.g. a
            :class:`gxprob.sim.jobs.ObjectSpec`), stored as its JSON object in the same transaction
            (see :meth:`set_simulated`). A known object keeps one counterpart: observing it with
            another one, or with one after views of none, is refused.

        Returns
        -------
        ObjectRecord

        Raises
        ------
        ValidationError
            Not a point cloud, or a counterpart that is not a JSON object with a ``kind``, or that
            differs from the known object's.
        """
        self._check_open()
        if not isinstance(cloud, PointCloud):
            raise ValidationError(
                f"observe() takes a PointCloud, got {type(cloud).__name__}; build one with "
                "gxprob.PointCloud(points, normals=None, viewpoint=...)"
            )
        name = validate_name(name, "object")
        spec = None if simulated is None else validate_simulated(simulated)
        view = self._prepare_view(cloud, segment)
        frame = ObjectFrame.from_cloud(view)
        if frame.length > MAX_OBJECT_LENGTH:
            raise CloudError(
                f"the observed object is {frame.length:.3g} m long, more than the "
                f"{MAX_OBJECT_LENGTH} m a hand-held object can be; gxprob takes points in metres "
                "(were they in millimetres?), and with segment=False the cloud must hold the "
                "object alone"
            )
        measurement = measure(view, frame=frame, gripper=self._gripper, names=self._attribute_names)
        blob = view.to_bytes()
        now = time.time()
        with self._writing() as (conn, state):
            oid = state.names.get(name)
            if spec is not None and oid is not None and state.objects[oid].simulated != spec:
                before = state.objects[oid].simulated
                raise ValidationError(
                    f"object {name!r} already has views of "
                    f"{'another' if before else 'no'} simulated object; observe this one under "
                    "a new name (or change the counterpart with kb.set_simulated)"
                )
            if oid is None:
                oid = int(
                    conn.execute(
                        schema.objects.insert().values(name=name, created_at=now)
                    ).inserted_primary_key[0]
                )
            view_id = int(
                conn.execute(
                    schema.views.insert().values(
                        object_id=oid,
                        cloud=blob,
                        n_points=len(view),
                        frame=frame.to_dict(),
                        attributes={k: v.tolist() for k, v in measurement.items()},
                        created_at=now,
                    )
                ).inserted_primary_key[0]
            )
            payload = {
                "object_id": oid,
                "name": name,
                "view_id": view_id,
                "cloud_sha256": cloud_digest(blob),
                "measurement": {k: v.tolist() for k, v in measurement.items()},
                "frame": frame.to_dict(),
                **({} if spec is None else {"simulated": spec}),
            }
            self._commit_event(conn, state, "observe", payload)
            return self._record(state, oid)

    def _prepare_view(self, cloud: PointCloud, segment: bool) -> PointCloud:
        if len(cloud) == 0:
            raise CloudError(
                "the cloud is empty; capture the object again or check the segmentation"
            )
        if segment:
            from gxprob.geometry.segmentation import segment_objects

            clusters = segment_objects(cloud)
            if not clusters:
                raise CloudError(
                    "no object was found on the supporting plane; move the camera closer or pass "
                    "segment=False for a cloud that holds only the object"
                )
            cloud = clusters[0]
        view = cloud.voxel_down_sample(VIEW_VOXEL)
        view.require(tol.min_frame_points, "observing an object")
        if not view.has_normals:
            if view.viewpoint is None:
                raise CloudError(
                    "the cloud has neither normals nor a viewpoint; pass viewpoint= (the sensor "
                    "position) so that normals can be oriented, or give normals"
                )
            view = view.estimate_normals()
        return view

    def object(self, obj: ObjectRecord | str | int) -> ObjectRecord:
        """The current record of an object (by record, name or id)."""
        self._check_open()
        with self._reading() as state:
            return self._record(state, self._object_id(state, obj))

    def objects(self) -> list[ObjectRecord]:
        """Every observed object, in the order they were first observed."""
        self._check_open()
        with self._reading() as state:
            return [self._record(state, oid) for oid in sorted(state.objects)]

    def view(self, obj: ObjectRecord | str | int, index: int = -1) -> PointCloud:
        """A stored (voxelised) view of an object; ``index`` counts views in observation order."""
        self._check_open()
        if isinstance(index, bool) or not isinstance(index, int | np.integer):
            raise ValidationError(f"a view index is an integer, got {index!r}")
        with self._reading() as state:
            oid = self._object_id(state, obj)
            n_views = state.objects[oid].n_views
        position = int(index) + n_views if index < 0 else int(index)
        if not 0 <= position < n_views:
            raise ValidationError(f"object has {n_views} views; index {index} is out of range")
        with self._store.read() as conn:  # only the one blob asked for
            blob = conn.execute(
                sa.select(schema.views.c.cloud)
                .where(schema.views.c.object_id == oid)
                .order_by(schema.views.c.id)
                .offset(position)
                .limit(1)
            ).scalar_one()
        return PointCloud.from_bytes(blob)
