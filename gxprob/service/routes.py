"""The service's endpoints: observe, teach, affords, plan, record_trial, and the queries
(objects, tasks, history, trials). Each runs its knowledge-base call through the one
:class:`~gxprob.service.app.KbWorker`; :func:`gxprob.service.app.create_app` mounts them behind
the token.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.responses import Response
from starlette.requests import ClientDisconnect

from gxprob.service.convert import (
    ServiceTrial,
    decode_cloud,
    event_json,
    object_json,
    plain,
    pose_matrix,
)
from gxprob.service.models import PlanIn, TeachIn, TrialIn

__all__ = ["router"]

NameQuery = Annotated[str, Query(min_length=1, max_length=256)]

_BINARY_BODY = {
    "requestBody": {
        "required": True,
        "description": "the cloud's bytes: npz (points, optional normals and viewpoint) or a "
        "CDR-serialised ROS 2 sensor_msgs/msg/PointCloud2",
        "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}},
    }
}


def _refuse(loc: tuple[str, ...], message: str) -> RequestValidationError:
    """A 422 naming the field ``loc`` (as FastAPI's own validation gives)."""
    return RequestValidationError([{"type": "value_error", "loc": loc, "msg": message}])


def _viewpoint(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        values = tuple(float(p) for p in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise _refuse(
            ("query", "viewpoint"),
            f"the sensor's position is x,y,z in metres in the cloud's frame (e.g. 0,0,0 for a "
            f"camera-frame cloud), got {text!r}",
        )
    return values  # type: ignore[return-value]


def _prepared(data: bytes, fmt: str, viewpoint: Any, segment: bool) -> dict[str, Any]:
    """The decoded cloud with its viewpoint, and the support warning (no knowledge base)."""
    from gxprob.geometry.pointcloud import PointCloud
    from gxprob.geometry.segmentation import support_warning

    cloud, frame_id = decode_cloud(data, fmt)
    source = "given" if viewpoint is not None else "the cloud's own"
    if viewpoint is None and cloud.viewpoint is None and not cloud.has_normals:
        if fmt == "npz":
            raise _refuse(
                ("query", "viewpoint"),
                "the cloud has neither normals nor the sensor's position: give viewpoint=x,y,z "
                "(where the sensor was, in the cloud's frame, m) or normals in the npz",
            )
        viewpoint, source = (0.0, 0.0, 0.0), "the origin of the message's frame (the sensor's)"
    if viewpoint is not None:
        cloud = PointCloud(cloud.points, cloud.normals if cloud.has_normals else None, viewpoint)
    warning = None if segment else support_warning(cloud)
    return {"cloud": cloud, "frame_id": frame_id, "viewpoint_source": source, "warning": warning}


def router(kb: Any, run: Any) -> APIRouter:
    """The endpoints on ``kb``; ``run(fn, *args)`` runs a knowledge-base call (the KbWorker)."""
    api = APIRouter()
    _observing(api, kb, run)
    _teaching(api, kb, run)
    _queries(api, kb, run)
    return api


def _observing(api: APIRouter, kb: Any, run: Any) -> None:
    """``/observe``: a cloud's bytes in, the object's record out."""

    @api.post("/observe", tags=["teaching"], openapi_extra=_BINARY_BODY)
    async def observe(
        request: Request,
        name: NameQuery,
        format: Literal["npz", "pointcloud2"] = "npz",
        segment: bool = False,
        viewpoint: Annotated[
            str | None, Query(description="the sensor's position x,y,z (m), cloud's frame")
        ] = None,
    ) -> Any:
        """Add a view of object ``name`` (a new object, or another view of a known one)."""
        vp = _viewpoint(viewpoint)
        try:
            data = await request.body()
        except ClientDisconnect:  # the gate answered 413 (or the client left)
            return Response(status_code=499)
        if not data:
            raise _refuse(
                ("body",), "the body is empty: send the cloud's bytes (npz or PointCloud2)"
            )
        found = await run_in_threadpool(_prepared, data, format, vp, segment)
        record = await run(kb.observe, found["cloud"], name, segment=segment)
        warnings = [] if found["warning"] is None else [
            f"{found['warning']}; observe it again with segment=true (under a new name) to "
            "remove the table"
        ]  # fmt: skip
        viewpoint_out = found["cloud"].viewpoint
        return {
            "object": object_json(record),
            "warnings": warnings,
            "viewpoint": None if viewpoint_out is None else plain(viewpoint_out),
            "viewpoint_source": found["viewpoint_source"],
            "frame_id": found["frame_id"],
        }


def _teaching(api: APIRouter, kb: Any, run: Any) -> None:
    """``/teach``, ``/affords``, ``/plan`` and ``/record_trial``."""

    @api.post("/teach", tags=["teaching"])
    async def teach(body: TeachIn) -> dict[str, Any]:
        """Teach a demonstration; a later one for the same object and task supersedes it."""
        from gxprob.knowledge.records import Demonstration

        def call() -> int:
            grasp: Any = body.fraction
            if body.pose is not None:
                grasp = pose_matrix(body.pose.position, body.pose.quaternion_xyzw)
            demo = Demonstration(body.task, body.object, grasp, body.afforded, body.source)
            return int(kb.teach(demo))

        demo_id = await run(call)
        return {"id": demo_id, "task": body.task, "object": body.object, "afforded": body.afforded}

    @api.get("/affords", tags=["queries"])
    async def affords(object: NameQuery, task: NameQuery) -> dict[str, Any]:
        """Does ``object`` afford ``task``? The Bayesian probability, decision and evidence."""
        belief = await run(kb.affords, object, task)
        return plain(belief.to_dict())

    @api.post("/plan", tags=["queries"])
    async def plan(body: PlanIn) -> dict[str, Any]:
        """Grasps on ``object`` for ``task``, best first: poses as position + xyzw quaternion."""
        from gxprob.cli_planning import plans_json

        def call() -> dict[str, Any]:
            record = kb.object(body.object)
            plans = kb.plan(record, body.task, k=body.k, seed=body.seed, proposals=body.proposals,
                            budget_ms=body.budget_ms)  # fmt: skip
            out = plans_json(record.name, body.task, plans, [], kb.url)
            provenance = plans.info.get("provenance") or [None] * len(plans)
            for grasp, origin in zip(out["grasps"], provenance, strict=True):
                grasp["provenance"] = origin
            out["knowledge_base_id"] = kb.id
            return plain(out)

        return await run(call)

    @api.post("/record_trial", tags=["teaching"])
    async def record_trial(body: TrialIn) -> dict[str, Any]:
        """Record a grasp trial the robot ran; with a plan's ``provenance`` it is evidence."""
        from gxprob.grasp import PROVENANCE

        def call() -> int:
            record = kb.object(body.object)
            info = dict(body.info or {})
            if body.provenance is not None:
                info[PROVENANCE] = body.provenance
            pose = None
            if body.pose is not None:
                pose = pose_matrix(body.pose.position, body.pose.quaternion_xyzw).tolist()
            stage = body.stage or ("done" if body.success else "failed")
            trial = ServiceTrial(body.success, body.task, record.name, stage, pose, body.width,
                                 body.lift_height, info)  # fmt: skip
            return int(kb.record_trial(trial))

        return {"id": await run(call)}


def _queries(api: APIRouter, kb: Any, run: Any) -> None:
    """The read-only endpoints: objects, tasks, history and trials."""

    @api.get("/objects", tags=["queries"])
    async def objects() -> list[dict[str, Any]]:
        """Every observed object, first observed first."""
        return [object_json(r) for r in await run(kb.objects)]

    @api.get("/tasks", tags=["queries"])
    async def tasks() -> list[str]:
        """Every task taught."""
        return list(await run(kb.tasks))

    @api.get("/history", tags=["queries"])
    async def history(
        kind: Annotated[str | None, Query(max_length=64)] = None,
        limit: Annotated[int, Query(ge=1, le=10_000)] = 100,
    ) -> list[dict[str, Any]]:
        """The event log, oldest first: the newest ``limit`` events (of ``kind`` if given)."""
        return [event_json(e) for e in await run(kb.history, kind=kind, limit=limit)]

    @api.get("/trials", tags=["queries"])
    async def trials(
        task: Annotated[str | None, Query(max_length=256)] = None,
        object: Annotated[str | None, Query(max_length=256)] = None,
    ) -> list[dict[str, Any]]:
        """The recorded trials, oldest first (of ``task`` and ``object`` if given)."""
        return plain(await run(kb.trials, task=task, object=object))
