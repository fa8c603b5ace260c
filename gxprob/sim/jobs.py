"""Trial jobs: small picklable descriptions of a trial (scene, object, grasp, task, seed).

A campaign sends :class:`TrialJob` values to its workers; each worker keeps a :class:`SceneCache`, so
the scene of a (scene, object) description is built once and then reused through
``restoreState``. Trials are deterministic, so a job gives the same :class:`TrialResult` whichever
worker (or backend) runs it, and whether its scene is fresh or reused.
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gxprob.errors import GxprobError, SimulationError, ValidationError
from gxprob.grasp import Grasp, as_grasp
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.sim.client import Client
from gxprob.sim.config import GraspNoise, TrialConfig
from gxprob.sim.result import TrialResult
from gxprob.sim.scene import DEFAULT_FRICTION, Scene
from gxprob.sim.tasks import get_task

__all__ = ["ObjectSpec", "SceneCache", "SceneSpec", "TrialJob"]

log = logging.getLogger(__name__)

_KINDS = ("box", "cylinder", "mesh", "urdf")


def _tuple(x: ArrayLike | None) -> tuple[float, ...] | None:
    return (
        None if x is None else tuple(float(v) for v in np.asarray(x, dtype=np.float64).reshape(-1))
    )


@dataclass(frozen=True)
class ObjectSpec:
    """The object of a trial, as arguments of a ``Scene.add_*`` call (hashable, picklable).

    Build it with :meth:`box`, :meth:`cylinder`, :meth:`mesh` or :meth:`urdf`; ``position`` and
    ``orientation`` as in :meth:`Scene.add_box <gxprob.sim.scene.Scene.add_box>`.
    """

    kind: str
    size: tuple[float, ...] = ()
    path: str | None = None
    scale: float = 1.0
    mass: float | None = None
    friction: float | None = None
    position: tuple[float, ...] | None = None
    orientation: tuple[float, ...] | None = None
    name: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValidationError(f"ObjectSpec.kind must be one of {_KINDS}, got {self.kind!r}")

    @classmethod
    def box(cls, size: ArrayLike, **kw: Any) -> ObjectSpec:
        """A box of extents ``size`` (3,) (m)."""
        return cls("box", size=_tuple(size) or (), **_normalise(kw))

    @classmethod
    def cylinder(cls, radius: float, height: float, **kw: Any) -> ObjectSpec:
        """A cylinder of ``radius`` and ``height`` (m)."""
        return cls("cylinder", size=(float(radius), float(height)), **_normalise(kw))

    @classmethod
    def from_shape(cls, shape: Mapping[str, Any], **kw: Any) -> ObjectSpec:
        """A primitive from a pack's shape description: ``{"kind": "box", "size": [x, y, z]}`` or
        ``{"kind": "cylinder", "radius": r, "height": h}`` (m), as ``kb/paper2014`` (pack format
        2) stores it and :func:`~gxprob.knowledge.packs.read_pack` gives it for every format.

        Raises
        ------
        ValidationError
            Another kind, a missing or non-positive dimension, or a cylinder given by a ``size``
            (format 1's ``[diameter, height]``: read such a pack with ``read_pack``, which
            converts it).
        """
        from gxprob.geometry.synthetic import Primitive

        prim = Primitive.from_shape(shape)
        if prim.kind == "box":
            return cls.box(prim.size, **kw)
        return cls.cylinder(prim.radius, prim.height, **kw)  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ObjectSpec:
        """The spec of a stored counterpart (``kb.simulated(obj)``: the JSON object of its
        fields, lists for tuples)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SimulationError(
                f"the stored simulated counterpart has fields {unknown} that this gxprob's "
                f"ObjectSpec lacks ({sorted(known)}); observe the object again with a spec of "
                "this release"
            )
        out = dict(data)
        for key in ("size", "position", "orientation"):
            if out.get(key) is not None:
                out[key] = _tuple(out[key])
        return cls(**out)

    @classmethod
    def mesh(cls, path: str, scale: float = 1.0, **kw: Any) -> ObjectSpec:
        """An OBJ/STL mesh (decomposed by VHACD in the worker, cached on disk)."""
        return cls("mesh", path=str(path), scale=float(scale), **_normalise(kw))

    @classmethod
    def urdf(cls, path: str, scale: float = 1.0, **kw: Any) -> ObjectSpec:
        """A URDF model."""
        return cls("urdf", path=str(path), scale=float(scale), **_normalise(kw))

    def add_to(self, scene: Scene) -> int:
        """Add the object to ``scene``; returns its body id."""
        place = {"position": self.position, "orientation": self.orientation, "name": self.name}
        friction = DEFAULT_FRICTION if self.friction is None else self.friction
        if self.kind == "box":
            return scene.add_box(self.size, mass=self.mass, friction=friction, **place)
        if self.kind == "cylinder":
            if len(self.size) != 2:
                raise ValidationError(f"a cylinder spec needs (radius, height), got {self.size}")
            return scene.add_cylinder(*self.size, mass=self.mass, friction=friction, **place)
        if self.path is None:
            raise ValidationError(f"a {self.kind} spec needs a path")
        if self.kind == "mesh":
            return scene.add_mesh(self.path, self.scale, mass=self.mass, friction=friction, **place)
        return scene.add_urdf(
            self.path, self.scale, mass=self.mass, friction=self.friction, **place
        )


def _normalise(kw: dict[str, Any]) -> dict[str, Any]:
    out = dict(kw)
    for key in ("position", "orientation"):
        if key in out:
            out[key] = _tuple(out[key])
    return out


@dataclass(frozen=True)
class SceneSpec:
    """The world around the object: table, shelf, gripper and trial settings (hashable).

    The picklable description of a :class:`~gxprob.sim.scene.Scene`, with the facade's defaults
    (the reference hand :data:`~gxprob.hand.DEFAULT_GRIPPER` among them)."""

    table: bool = False
    shelf: bool = False
    gripper: GripperSpec = DEFAULT_GRIPPER
    config: TrialConfig = field(default_factory=TrialConfig)

    def build(self, client: Client | None = None) -> Scene:
        """A new scene of this description (without the object), in ``client`` when given (the
        emptied server of a closed scene, :meth:`Scene.release <gxprob.sim.scene.Scene.release>`)."""
        return Scene(
            seed=0,
            table=self.table,
            shelf=self.shelf,
            gripper=self.gripper,
            config=self.config,
            client=client,
        )


@dataclass(frozen=True, eq=False)
class TrialJob:
    """One trial of a campaign.

    Attributes
    ----------
    object : ObjectSpec
    grasp : Grasp
        A bare (4, 4) pose is turned into a Grasp opened to the full stroke of the scene's hand.
    task : str or None
    seed : int
        Seed of the execution noise.
    noise : GraspNoise or None
    scene : SceneSpec
        ``shelf`` is switched on automatically for a task that needs it (``store``: its
        :attr:`~gxprob.sim.tasks.SimTask.needs_shelf`).
    """

    object: ObjectSpec
    grasp: Grasp
    task: str | None = None
    seed: int = 0
    noise: GraspNoise | None = None
    scene: SceneSpec = field(default_factory=SceneSpec)

    def __post_init__(self) -> None:
        if not isinstance(self.object, ObjectSpec):
            raise ValidationError(
                f"TrialJob.object must be an ObjectSpec, got {type(self.object).__name__}"
            )
        # a bare pose opens to the stroke of the scene's hand
        object.__setattr__(self, "grasp", as_grasp(self.grasp, gripper=self.scene.gripper))
        needs = get_task(self.task)  # ValidationError for an unknown task, naming the known ones
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise ValidationError(f"TrialJob.seed must be an integer, got {self.seed!r}")
        if needs.needs_shelf and not self.scene.shelf:
            object.__setattr__(
                self,
                "scene",
                SceneSpec(self.scene.table, True, self.scene.gripper, self.scene.config),
            )

    @property
    def cache_key(self) -> tuple[SceneSpec, ObjectSpec]:
        """The key of this job's scene in a worker's :class:`SceneCache`: a campaign gives the
        jobs of one scene to the worker that holds it (:mod:`gxprob.sim.schedule`)."""
        return (self.scene, self.object)

    def run(self, cache: SceneCache) -> TrialResult:
        """Run the trial in the cached scene of this job's description."""
        scene, body = cache.get(self.scene, self.object)
        return scene.trial(self.grasp, self.task, target=body, seed=self.seed, noise=self.noise)

    def error_result(self, message: str) -> TrialResult:
        """The error result standing for this job when it could not run."""
        name = self.object.name
        if name is None and self.object.path is not None:
            name = self.object.path
        return TrialResult.failure(self.grasp, self.task, name, int(self.seed), message)


class SceneCache:
    """Scenes built from (SceneSpec, ObjectSpec) descriptions, least recently used ones closed first.

    Parameters
    ----------
    size : int
        Most scenes kept open at once.
    """

    def __init__(self, size: int = 8) -> None:
        self.size = size
        self._scenes: OrderedDict[tuple[SceneSpec, ObjectSpec], tuple[Scene, int]] = OrderedDict()
        self._spare: Client | None = None  # the emptied server of a retired scene

    def get(self, scene: SceneSpec, obj: ObjectSpec) -> tuple[Scene, int]:
        """The scene and object body for this description, built on first use."""
        key = (scene, obj)
        if key in self._scenes:
            self._scenes.move_to_end(key)
            return self._scenes[key]
        while self._scenes and len(self._scenes) >= self.size:  # the oldest makes room
            self._park(self._scenes.popitem(last=False)[1][0])
        client, self._spare = self._spare, None
        built = scene.build(client)
        try:
            body = obj.add_to(built)
        except GxprobError:
            built.close()
            raise
        self._scenes[key] = (built, body)
        return built, body

    def retire(self, key: Any) -> None:
        """Close the scene of ``key`` (a job's ``cache_key``: (SceneSpec, ObjectSpec)) when no more
        jobs need it, keeping its emptied server for the next scene to be built (a new server
        costs about 20 ms of CPU); nothing happens for a key not held."""
        entry = self._scenes.pop(key, None) if isinstance(key, tuple) else None
        if entry is not None:
            self._park(entry[0])

    def _park(self, scene: Scene) -> None:
        """Close a scene no longer held, keeping its emptied server as the spare when there is
        none yet (the next scene is built in it)."""
        if self._spare is None:
            self._spare = scene.release()
        else:
            scene.close()

    def close(self) -> None:
        """Close every cached scene (and the spare server)."""
        for scene, _ in self._scenes.values():
            scene.close()
        self._scenes.clear()
        if self._spare is not None:
            self._spare.disconnect()
            self._spare = None

    def __len__(self) -> int:
        return len(self._scenes)
