"""Simulated counterparts of knowledge-base objects, for ``gxprob observe --sim/--ycb`` and
``gxprob plan --execute``.

An object observed from a simulated object (a primitive, ``box:0.06x0.06x0.12``, or a YCB model)
keeps its :class:`~gxprob.sim.jobs.ObjectSpec` in the knowledge base as its simulated counterpart
(``kb.observe(..., simulated=spec)``, read back with ``kb.simulated(obj)``: the spec's fields as a
JSON object, an event of the log); an object of a shipped pack (``paper2014``) has the shape its
pack records. Either
way the object stands where its views were taken: at the workspace centre, resting on the support,
which is where :meth:`ObjectSpec.add_to <gxprob.sim.jobs.ObjectSpec.add_to>` puts it again, so a
plan made on a stored view runs in a fresh scene without re-observing.
"""

from __future__ import annotations

import logging
import math
import os
import re
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gxprob.errors import FileFormatError, SimulationError, ValidationError

if TYPE_CHECKING:
    from gxprob.grasp import GraspSet
    from gxprob.knowledge.base import KnowledgeBase
    from gxprob.knowledge.records import ObjectRecord
    from gxprob.sim.jobs import ObjectSpec
    from gxprob.sim.result import TrialResult

__all__ = [
    "counterpart",
    "executable",
    "execute_plans",
    "observe_simulated",
    "parse_shape",
    "ycb_spec",
]

log = logging.getLogger(__name__)

#: Camera offset from the object's centre at azimuth 0 (m): the default Kinect view of a scene.
CAMERA_OFFSET = (0.65, 0.0, 0.39)
#: How far a stored view may stray outside a pack shape's box (m) and still be of that shape.
SHAPE_MARGIN = 0.015
#: Share of the stored points that must lie inside the pack shape's box.
SHAPE_INSIDE = 0.95
_BOX = re.compile(r"^\s*box\s*:\s*(.+)$")
_CYLINDER = re.compile(
    r"^\s*cylinder\s*:\s*(?:r|radius)\s*=\s*([^,]+),\s*(?:h|height)\s*=\s*([^,]+)$"
)
SHAPE_USAGE = (
    "write box:0.06x0.06x0.12 (x, y, z extents) or cylinder:r=0.033,h=0.12 (radius and height), "
    "in metres"
)
"""How ``--sim`` names a primitive: a cylinder by its radius, named, never by a bare pair (whose
first number earlier releases read as the diameter)."""


def parse_shape(text: str) -> ObjectSpec:
    """A primitive from ``box:XxYxZ`` (extents) or ``cylinder:r=R,h=H`` (radius, height), in
    metres; a cylinder's bare ``AxB`` is refused (radius or diameter would be a guess)."""
    from gxprob.sim.jobs import ObjectSpec

    text = text or ""
    box, cylinder = _BOX.match(text), _CYLINDER.match(text)
    if box is None and cylinder is None:
        hint = (
            "; a cylinder takes its radius by name (cylinder:AxB is ambiguous: radius or diameter)"
            if text.strip().startswith("cylinder")
            else ""
        )
        raise ValidationError(f"cannot read the simulated shape {text!r}{hint}; {SHAPE_USAGE}")
    numbers = box.group(1).split("x") if box is not None else cylinder.groups()  # type: ignore[union-attr]
    try:
        size = [float(v) for v in numbers]
    except ValueError:
        raise ValidationError(f"the sizes of {text!r} are not numbers; {SHAPE_USAGE}") from None
    if len(size) != 3 and box is not None:
        raise ValidationError(f"{text!r} has {len(size)} sizes; {SHAPE_USAGE}")
    widths = size if box is not None else [2.0 * size[0], size[1]]
    if not all(math.isfinite(s) and 0.005 <= s <= 1.0 for s in widths):
        raise ValidationError(
            f"the sizes of {text!r} must give an object between 0.005 and 1 m across (a graspable "
            f"object); {SHAPE_USAGE}"
        )
    if box is not None:
        return ObjectSpec.box(size)
    return ObjectSpec.cylinder(size[0], size[1])


def _ycb_folder(name: str) -> str:
    """``mustard_bottle``, ``mustard-bottle`` or ``YcbMustardBottle`` -> ``YcbMustardBottle``."""
    if name.startswith("Ycb"):
        return name
    return "Ycb" + "".join(w[:1].upper() + w[1:] for w in re.split(r"[_\-\s]+", name) if w)


def ycb_spec(name: str, ycb_dir: str | Path | None) -> ObjectSpec:
    """The spec of a YCB object of ``ycb_dir`` (or ``$GXPROB_YCB``), by folder or snake-case name."""
    from gxprob.sim.ycb import ycb_object

    folder = ycb_dir or os.environ.get("GXPROB_YCB")
    if not folder:
        raise ValidationError(
            "where are the YCB objects? pass --ycb-dir FOLDER (a folder of YcbMustardBottle/, ...) "
            "or set GXPROB_YCB"
        )
    if not Path(folder).is_dir():
        raise FileFormatError(f"the YCB folder {folder} does not exist; pass --ycb-dir FOLDER")
    return ycb_object(folder, _ycb_folder(name))


def _spec_from_dict(data: dict[str, Any]) -> ObjectSpec:
    """The :class:`ObjectSpec` of a stored counterpart (the JSON object of its fields)."""
    from gxprob.sim.jobs import ObjectSpec

    return ObjectSpec.from_dict(data)


def _stored(kb: KnowledgeBase, record: ObjectRecord) -> ObjectSpec | None:
    data = kb.simulated(record)
    return None if data is None else _spec_from_dict(data)


def observe_simulated(
    kb: KnowledgeBase, spec: ObjectSpec, name: str, *, seed: int = 0, azimuth: float = 0.0
) -> ObjectRecord:
    """Build ``spec`` in a scene, capture it with the simulated Kinect and observe the view.

    Parameters
    ----------
    kb : KnowledgeBase
    spec : ObjectSpec
    name : str
        The object's name in the knowledge base (and in the scene).
    seed : int
        Seed of the depth noise.
    azimuth : float
        Camera azimuth about the object (degrees); 180 sees its other side.

    Raises
    ------
    ValidationError
        ``name`` already holds views of another (or of no) simulated object (the knowledge base
        refuses them; checked here first, before the scene is built).
    """
    from gxprob.sim.scene import Scene

    spec = replace(spec, name=name)
    known = {o.name: o for o in kb.objects()}
    if name in known:
        before = _stored(kb, known[name])
        if before != spec:
            raise ValidationError(
                f"object {name!r} already has views of {'another' if before else 'no'} simulated "
                "object; observe this one under a new name"
            )
    with Scene(seed=seed) as scene:
        body = spec.add_to(scene)
        lo, hi = scene.aabb(body)
        centre = (np.asarray(lo) + np.asarray(hi)) / 2.0
        a = math.radians(float(azimuth))
        x, y, z = CAMERA_OFFSET
        eye = centre + np.array([x * math.cos(a) - y * math.sin(a), x * math.sin(a), z])
        scene.camera.look_at(eye, centre)
        cloud = scene.camera.capture(body, seed=seed)
    return kb.observe(cloud, name, simulated=asdict(spec))


def _pack_spec(kb: KnowledgeBase, record: ObjectRecord) -> ObjectSpec | None:
    """The shape of a shipped pack's object of this name, when the stored views lie on it."""
    from gxprob.knowledge.packs import available_packs, read_pack
    from gxprob.sim.jobs import ObjectSpec

    for pack_name in available_packs():
        for obj in read_pack(pack_name).objects:
            if obj.name != record.name or not obj.shape:
                continue
            spec = ObjectSpec.from_shape(obj.shape, name=record.name)
            if spec.kind == "box":
                half = np.array([spec.size[0] / 2.0, spec.size[1] / 2.0])
            else:
                half = np.full(2, spec.size[0])
            lo = np.array([*(-half - SHAPE_MARGIN), -SHAPE_MARGIN])
            hi = np.array([*(half + SHAPE_MARGIN), spec.size[-1] + SHAPE_MARGIN])
            points = np.concatenate([kb.view(record, i).points for i in range(record.n_views)])
            inside = np.all((points >= lo) & (points <= hi), axis=1).mean()
            if inside >= SHAPE_INSIDE:
                return spec
            log.info("%r: only %.0f %% of its points lie on pack %s's shape", record.name,
                     100 * inside, pack_name)  # fmt: skip
    return None


def counterpart(kb: KnowledgeBase, obj: ObjectRecord | str | int) -> ObjectSpec:
    """The simulated object a knowledge-base object stands for.

    Raises
    ------
    SimulationError
        The object was observed from a real (or unknown) cloud: nothing to simulate.
    """
    record = kb.object(obj)
    spec = _stored(kb, record) or _pack_spec(kb, record)
    if spec is None:
        raise SimulationError(
            f"object {record.name!r} has no simulated counterpart: it was not observed with "
            "`gxprob observe NAME --sim box:XxYxZ | --ycb NAME` and is not the object of a "
            "shipped pack; plan without --execute, or observe a simulated object"
        )
    return spec


def executable(kb: KnowledgeBase, obj: ObjectRecord | str | int, task: str | None) -> ObjectSpec:
    """The counterpart of ``obj``, after checking that the simulator runs ``task``.

    Raises
    ------
    ValidationError
        A task the trials do not simulate.
    SimulationError
        No counterpart (:func:`counterpart`).
    """
    from gxprob.sim.tasks import task_names

    if task is not None and task not in task_names():
        raise ValidationError(
            f"the simulator runs the tasks {tuple(task_names())} (or none: lift and hold); "
            f"{task!r} is not one, so plan it without --execute"
        )
    return counterpart(kb, obj)


def execute_plans(
    kb: KnowledgeBase, obj: ObjectRecord | str | int, plans: GraspSet, task: str | None, seed: int
) -> list[tuple[int, TrialResult]]:
    """Run every plan as a PyBullet trial of the object's counterpart and record it.

    Returns
    -------
    list of (trial id, TrialResult)
        In the plans' order; each result's ``info`` names its rank, fraction and scores.
    """
    from gxprob.sim.scene import Scene
    from gxprob.sim.tasks import needs_shelf

    spec = executable(kb, obj, task)
    out = []
    with Scene(seed=seed, shelf=needs_shelf(task)) as scene:
        body = spec.add_to(scene)
        for rank, grasp in enumerate(plans, start=1):
            result = scene.trial(grasp, task=task, target=body, seed=seed)
            info: dict[str, Any] = {"source": "gxprob plan --execute", "rank": rank}
            info.update({k: grasp.info[k] for k in ("fraction", "f1", "f2", "prototype")})
            info["score"] = float(grasp.score)
            result = replace(result, info=info)
            out.append((kb.record_trial(result), result))
    return out
