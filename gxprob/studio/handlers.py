"""The studio's actions as plain functions: each takes the knowledge base (and the page's inputs)
and returns a :class:`Reply` (a message for the page and the data to draw).

Every action goes through the public :class:`~gxprob.knowledge.base.KnowledgeBase` API, so every
write is one event of the log. A gxprob error becomes a reply with ``ok=False`` and the error's
message (what was wrong and what to do), never a stack trace; the knowledge base refuses bad
input before it writes, so a refused action writes nothing. The viser wiring
(:mod:`gxprob.studio.app`) only calls these and draws their data, so they are tested without a
browser.
"""

from __future__ import annotations

import functools
import logging
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ParamSpec

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import FileFormatError, GxprobError, ValidationError
from gxprob.geometry import se3
from gxprob.geometry.pointcloud import PointCloud
from gxprob.hand import hand_boxes
from gxprob.knowledge.records import Demonstration

if TYPE_CHECKING:
    from gxprob.knowledge.base import KnowledgeBase

__all__ = [
    "CLOUD_SUFFIXES",
    "Reply",
    "beliefs",
    "guarded",
    "history",
    "label",
    "load_cloud",
    "object_names",
    "plan",
    "show_object",
    "suggestions",
    "teach_grasp",
]

log = logging.getLogger(__name__)

#: The cloud files the page loads (read by :func:`gxprob.geometry.cloud_io.read_cloud`).
CLOUD_SUFFIXES = (".ply", ".pcd", ".npz", ".xyz")
#: Largest uploaded cloud file (bytes); a view of one object is a few MB at most.
MAX_UPLOAD = 64 << 20

P = ParamSpec("P")


@dataclass(frozen=True)
class Reply:
    """What an action tells the page.

    Attributes
    ----------
    ok : bool
        False when the action was refused (``message`` says why; nothing was written).
    message : str
        One or two sentences for the page.
    data : dict
        What to draw (arrays, rows, lines); empty on a refusal.
    """

    ok: bool
    message: str
    data: dict[str, Any] = field(default_factory=dict)


def guarded(fn: Callable[P, Reply]) -> Callable[P, Reply]:
    """Run an action; a gxprob error becomes ``Reply(False, "error: ...")``. Any other exception
    is logged with its traceback (for the studio's console) and the page gets one line."""

    @functools.wraps(fn)
    def run(*args: P.args, **kwargs: P.kwargs) -> Reply:
        try:
            return fn(*args, **kwargs)
        except GxprobError as exc:
            return Reply(False, "error: " + " ".join(str(exc).split()))
        except Exception as exc:  # a bug must not put a traceback on the page
            log.exception("studio action %s failed", fn.__name__)
            return Reply(
                False,
                f"internal error in {fn.__name__} ({type(exc).__name__}: {str(exc)[:200]}); "
                "the studio's console has the details",
            )

    return run


def object_names(kb: KnowledgeBase) -> list[str]:
    """The names of the knowledge base's objects, in observation order (re-read every call)."""
    return [o.name for o in kb.objects()]


def _fraction_colors(fractions: NDArray[np.float64]) -> NDArray[np.uint8]:
    """``(N, 3)`` uint8 colours of points by their fraction of the main axis (0 bottom: dark)."""
    from matplotlib import colormaps

    rgb = colormaps["viridis"](np.clip(fractions, 0.0, 1.0))[:, :3]
    return (255 * rgb).astype(np.uint8)


@guarded
def show_object(kb: KnowledgeBase, name: str) -> Reply:
    """The object's latest view, main axis and attributes.

    Returns
    -------
    Reply
        ``data``: ``points`` (N, 3) float32 (m, world frame), ``colors`` (N, 3) uint8 (by the
        fraction of the main axis), ``axis`` (2, 3) the main axis's bottom and top (m),
        ``centroid`` (3,), ``length`` (m), ``admissible`` (lo, hi) fractions, ``attributes``
        text lines.
    """
    record = kb.object(name)
    cloud = kb.view(record)
    frame = record.frame
    fractions = frame.fraction(cloud.points)
    lo, hi = record.admissible_fractions(kb.gripper)
    lines = [f"**{record.name}**: {record.n_views} view(s), {len(cloud)} points"]
    lines.append(f"main axis {frame.length * 100:.1f} cm; admissible fractions {lo:.2f}-{hi:.2f}")
    for key, value in record.attributes.items():
        std = record.attribute_std[key]
        values = ", ".join(f"{v:.3f} ± {s:.3f}" for v, s in zip(value, std, strict=True))
        lines.append(f"{key} = {values}")
    return Reply(
        True,
        f"showing {record.name}",
        {
            "points": cloud.points.astype(np.float32),
            "colors": _fraction_colors(fractions),
            "axis": frame.position_at(np.array([0.0, 1.0])),
            "centroid": np.asarray(frame.centroid, dtype=np.float64),
            "length": float(frame.length),
            "admissible": (float(lo), float(hi)),
            "attributes": lines,
        },
    )


@guarded
def beliefs(kb: KnowledgeBase, name: str, task: str | None = None) -> Reply:
    """Per task, the affordance belief of the object; for ``task`` its explanation.

    Returns
    -------
    Reply
        ``data``: ``rows`` (task, probability, decision, rule decision) per taught task and
        ``explanation`` (lines of :meth:`KnowledgeBase.explain`, without planning) for ``task``.
    """
    rows = []
    for t in kb.tasks():
        b = kb.affords(name, t)
        rows.append((t, float(b.probability), bool(b.decision), bool(b.rule_decision)))
    explanation: list[str] = []
    if task and task in kb.tasks():
        explanation = kb.explain(name, task, plan=False).lines()
    message = f"{len(rows)} task(s) taught" if rows else "no task taught yet: teach one"
    return Reply(True, message, {"rows": rows, "explanation": explanation})


def _read_upload(filename: str, content: bytes, viewpoint: Any) -> PointCloud:
    suffix = Path(filename or "").suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise FileFormatError(
            f"{filename or 'the file'}: not a cloud file; load a {', '.join(CLOUD_SUFFIXES)} file"
        )
    if len(content) > MAX_UPLOAD:
        raise FileFormatError(
            f"{filename}: {len(content) >> 20} MB is more than the {MAX_UPLOAD >> 20} MB a view "
            "of one object needs; crop or downsample it first"
        )
    with tempfile.TemporaryDirectory(prefix="gxprob-studio-") as folder:
        path = Path(folder) / f"upload{suffix}"
        path.write_bytes(content)
        try:
            cloud = PointCloud.from_file(path)
        except FileFormatError as exc:  # name the file the person chose, not the temporary copy
            raise FileFormatError(str(exc).replace(str(path), filename)) from exc
    if cloud.viewpoint is None and not cloud.has_normals and viewpoint is not None:
        cloud = PointCloud(cloud.points, viewpoint=np.asarray(viewpoint, dtype=np.float64))
    return cloud


@guarded
def load_cloud(
    kb: KnowledgeBase,
    filename: str,
    content: bytes,
    name: str,
    *,
    segment: bool = True,
    viewpoint: Any = None,
) -> Reply:
    """Observe a cloud file (PLY, PCD, NPZ, XYZ) as a view of object ``name``.

    Parameters
    ----------
    filename : str
        The uploaded file's name (its suffix says the format).
    content : bytes
    name : str
        The object's name (a known name adds a view to that object).
    segment : bool
        Remove the supporting plane and keep the largest cluster (``kb.observe(segment=True)``).
    viewpoint : (3,) array_like, optional
        The sensor position (m) for a file with neither normals nor a viewpoint.
    """
    cloud = _read_upload(filename, content, viewpoint)
    record = kb.observe(cloud, name, segment=segment)
    return Reply(
        True,
        f"observed {record.name} from {filename} ({len(cloud)} points"
        f"{', segmented' if segment else ''}); it has {record.n_views} view(s)",
        {"name": record.name},
    )


def _plan_data(kb: KnowledgeBase, plans: Any) -> dict[str, Any]:
    width = None if math.isnan(plans.width) else float(plans.width)
    return {
        "grasps": plans,
        "poses": np.asarray(plans.poses, dtype=np.float64),
        "scores": np.asarray(plans.scores, dtype=np.float64),
        "fractions": np.asarray(plans.fractions, dtype=np.float64),
        "boxes": hand_boxes(kb.gripper, width),
    }


@guarded
def plan(kb: KnowledgeBase, name: str, task: str | None, k: int = 5, seed: int = 0) -> Reply:
    """Plan ``k`` grasps on the object for ``task`` (``kb.plan``; f2 alone without a task).

    Returns
    -------
    Reply
        ``data``: ``grasps`` (the GraspSet), ``poses`` (k, 4, 4), ``scores`` (k,), ``fractions``
        (k,), ``boxes`` (3, 2, 3) the hand's boxes in the grasp frame
        (:func:`gxprob.hand.hand_boxes`), ``planner_ms`` (the time of ``kb.plan`` within this
        call) and ``handler_ms`` (this call's).
    """
    start = time.perf_counter()
    plans = kb.plan(name, task or None, k=int(k), seed=int(seed))
    planned = time.perf_counter()
    data = _plan_data(kb, plans)
    data["planner_ms"] = 1e3 * (planned - start)
    data["handler_ms"] = 1e3 * (time.perf_counter() - start)
    if len(plans) == 0:
        return Reply(True, f"no grasp found on {name}; observe another view", data)
    best = ", ".join(f"{f:.2f}" for f in data["fractions"])
    return Reply(
        True,
        f"{len(plans)} grasps on {name} for {task or 'no task (f2 alone)'} at fractions {best} "
        f"(best score {data['scores'][0]:.3g}, {data['handler_ms']:.0f} ms)",
        data,
    )


def pose_from_gizmo(wxyz: Any, position: Any) -> NDArray[np.float64]:
    """A (4, 4) pose from a viser gizmo's ``wxyz`` quaternion and ``position`` (m)."""
    w, x, y, z = (float(v) for v in wxyz)
    return se3.matrix_from_pos_quat(np.asarray(position, dtype=np.float64), [x, y, z, w])


def gizmo_from_pose(pose: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The viser ``(wxyz, position)`` of a (4, 4) pose."""
    position, q = se3.pos_quat_from_matrix(np.asarray(pose, dtype=np.float64))
    return np.array([q[3], q[0], q[1], q[2]]), position


@guarded
def teach_grasp(kb: KnowledgeBase, name: str, task: str, pose: Any) -> Reply:
    """Teach the grasp at ``pose`` (4, 4; world frame of the object's latest view) for ``task``.

    The knowledge base refuses a pose with no object surface under the hand (a
    :class:`~gxprob.errors.CloudError`; nothing is written)."""
    if not task:
        raise ValidationError("choose a task (or type a new one) before teaching a grasp")
    demo_id = kb.teach(Demonstration(task, name, grasp=np.asarray(pose, dtype=np.float64)))
    fraction = next(
        (d["fraction"] for d in kb.demonstrations(task) if d["id"] == demo_id), math.nan
    )
    return Reply(
        True,
        f"taught demonstration {demo_id}: {name} grasped for {task} at fraction {fraction:.2f}",
        {"demo_id": demo_id},
    )


@guarded
def label(kb: KnowledgeBase, name: str, task: str, afforded: bool) -> Reply:
    """Label the object as affording ``task`` or not (a demonstration without a grasp)."""
    if not task:
        raise ValidationError("choose a task (or type a new one) before labelling")
    demo_id = kb.teach(Demonstration(task, name, afforded=bool(afforded)))
    return Reply(
        True,
        f"taught demonstration {demo_id}: {name} {'affords' if afforded else 'does not afford'} "
        f"{task}",
        {"demo_id": demo_id},
    )


def _event_line(event: Any, names: dict[int, str]) -> str:
    p = event.payload
    when = time.strftime("%H:%M:%S", time.localtime(event.created_at))
    obj = p.get("name") or names.get(p.get("object_id", -1), "?")
    if event.kind == "teach":
        what = "afforded" if p.get("afforded") else "not afforded"
        at = "" if p.get("fraction") is None else f" at {p['fraction']:.2f}"
        text = f"taught {obj}: {p.get('task')} {what}{at}"
    elif event.kind == "observe":
        text = f"observed {obj}"
    elif event.kind == "trial":
        outcome = "success" if p.get("success") else "failed"
        text = f"trial on {obj}: {p.get('task') or 'lift and hold'} {outcome}"
    else:
        text = f"{event.kind} {obj if obj != '?' else ''}".strip()
    return f"#{event.id} {when} {text}"


def history(kb: KnowledgeBase, limit: int = 12) -> list[str]:
    """The newest ``limit`` events of the log as one line each, newest first."""
    names = {o.id: o.name for o in kb.objects()}
    return [_event_line(e, names) for e in reversed(kb.history(limit=limit))]


def suggestions(kb: KnowledgeBase, k: int = 3) -> list[str]:
    """What to teach next (``kb.suggest``), one line each; empty before any demonstration."""
    out = []
    for s in kb.suggest(k=k):
        what = s.object or "-"
        out.append(f"{s.kind}: {what} / {s.task} (gain {s.gain:.2f} nats): {s.reason}")
    return out
