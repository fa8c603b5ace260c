"""The in-memory models of a knowledge base: a materialised view of its event log.

:class:`KnowledgeState` applies events in log order; the knowledge base applies each new event
inside the transaction that writes it (to compute the snapshots it stores beside the event) and
replays the events other processes wrote before every query. Replaying the whole log into an empty
state is the rebuild that must reproduce the stored snapshots.

A state can also be assembled from the stored snapshots and the record tables
(:func:`gxprob.knowledge.loading.load_state`), so that opening stays O(objects + tasks): a task's
current demonstrations are then read only when something first needs them (its
:attr:`TaskState.demos`, :attr:`~TaskState.affordance` or :attr:`~TaskState.constraint`, an
object's :attr:`ObjectState.labels`, an event that changes the task), as of the version of the
database that was opened (:class:`TaskLoader`), and its rule is built from them on first use.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from gxprob.attributes import Attribute
from gxprob.geometry.frame import ObjectFrame
from gxprob.hand import GripperSpec
from gxprob.knowledge.prototype_book import PrototypeBook, part_from_payload
from gxprob.models.affordance import AffordanceModel
from gxprob.models.attribute_belief import AttributeBelief
from gxprob.models.ellipse_robustness import EllipseRobustness
from gxprob.models.grasp_success import GraspSuccess
from gxprob.models.task_constraint import TaskConstraintModel

__all__ = [
    "KnowledgeState",
    "ObjectState",
    "PendingExample",
    "TaskLoader",
    "TaskState",
    "snapshot_close",
]


class TaskLoader(Protocol):
    """Reads the current demonstrations of tasks not yet loaded
    (:class:`gxprob.knowledge.loading.DemonstrationLoader`)."""

    def load(self, names: Iterable[str]) -> None:
        """Fill these tasks (and their objects' labels) as of the opened version."""
        ...

    def load_labelling(self, object_id: int) -> None:
        """Fill every task not yet loaded that labels this object."""
        ...


@dataclass
class ObjectState:
    """What the state keeps of one object."""

    id: int
    name: str
    belief: AttributeBelief
    frame: ObjectFrame | None = None
    n_views: int = 0
    #: task name -> demonstration id of the current label, for the loaded tasks (:attr:`labels`)
    _labels: dict[str, int] = field(default_factory=dict, repr=False)
    #: the simulated object the views were taken of (a JSON object the sim layer reads), or None
    simulated: dict[str, Any] | None = None
    #: the state it was loaded into, while that state has tasks whose labels are not read yet
    _owner: KnowledgeState | None = field(default=None, repr=False, compare=False)

    @property
    def labels(self) -> dict[str, int]:
        """Task name -> demonstration id of the object's current label for it, for every task (the
        tasks not loaded yet that label the object are loaded first; a caller that wants one
        task's label reads :meth:`KnowledgeState.label`, which loads that task only)."""
        owner = self._owner
        if owner is not None:
            if owner._loader is not None:
                owner._loader.load_labelling(self.id)
            if owner._loader is None:
                self._owner = None
        return self._labels


#: A task's rule example waiting to be built: (object key, attribute values, afforded, ever negative)
PendingExample = tuple[str, Mapping[str, Any], bool, bool]


@dataclass
class TaskState:
    """The models of one task and its current demonstrations.

    The affordance model is either built (``_affordance``) or pending: the relevance statistics of
    a snapshot and the rule's examples, built into a model on first access of :attr:`affordance`;
    so is the constraint model (its components, checked at load, added on first access of
    :attr:`constraint`), so that opening a large knowledge base builds no model.
    A pending example's values are the object's belief mean when the state was loaded; that stays
    right until the task is built, because every event that moves the mean of a labelled object
    (an observe) or relabels one (a teach) uses the task's model first.

    A task opened from the snapshots may not have read its demonstrations yet (``_loader`` set,
    ``_demos`` None): :attr:`demos`, :attr:`constraint` and :attr:`affordance` read them first
    (:meth:`load`); the summary (the running sums, the count and the relevance statistics) is
    there from the start. No event that changes the task was applied before it is loaded, so what
    the loader reads, the database as of the opened version, is the task's state.
    """

    name: str
    _constraint: TaskConstraintModel | None = field(default=None, repr=False)
    #: the constraint's components ``(object key, fraction, length ratio)`` not yet added
    _components: list[tuple[str, Any, Any]] | None = field(default=None, repr=False)
    #: demonstration id -> (object id, afforded, fraction or None, length ratio or None), or None
    #: while not loaded (:attr:`demos`)
    _demos: dict[int, tuple[int, bool, float | None, float | None]] | None = field(
        default_factory=dict, repr=False
    )
    #: running sums over the current grasp components (O(1) snapshot of the mixture)
    n_components: int = 0
    weight_total: float = 0.0
    weighted_fraction_total: float = 0.0
    _affordance: AffordanceModel | None = field(default=None, repr=False)
    #: the relevance statistics, the rule's examples (None while not loaded) and the attributes
    _pending: tuple[Mapping[str, Any], list[PendingExample] | None, list[Attribute]] | None = field(
        default=None, repr=False
    )
    #: reads the demonstrations of a task not loaded yet; None once loaded
    _loader: TaskLoader | None = field(default=None, repr=False, compare=False)
    #: the number of current demonstrations while they are not loaded
    _n_current: int = 0

    @property
    def loaded(self) -> bool:
        """Whether the task's demonstrations are in memory."""
        return self._loader is None

    def load(self) -> None:
        """Read the task's current demonstrations when they are not in memory yet."""
        if self._loader is not None:
            self._loader.load([self.name])

    @property
    def demos(self) -> dict[int, tuple[int, bool, float | None, float | None]]:
        """Demonstration id -> (object id, afforded, fraction or None, length ratio or None) of
        the task's current demonstrations."""
        self.load()
        assert self._demos is not None
        return self._demos

    @property
    def constraint(self) -> TaskConstraintModel:
        """The task's constraint model (built from the loaded components on first access)."""
        if self._constraint is None:
            self.load()
            self._constraint = TaskConstraintModel()
            for key, fraction, ratio in self._components or ():
                self._constraint.update(key, fraction, ratio)
            self._components = None
        return self._constraint

    @property
    def affordance(self) -> AffordanceModel:
        """The task's affordance model (built from the pending snapshot on first access)."""
        if self._affordance is None:
            self.load()
            if self._pending is None or self._pending[1] is None:
                raise RuntimeError(f"task {self.name!r} has neither a model nor a snapshot")
            stats, examples, attributes = self._pending
            self._affordance = AffordanceModel.from_stats(
                stats, examples, attributes, task=self.name, deferred_counts=True
            )
            self._pending = None
        return self._affordance

    def relevance_state(self) -> dict[str, Any]:
        """The snapshot state of the relevance statistics (without building a pending model)."""
        if self._affordance is None and self._pending is not None:
            return copy.deepcopy(dict(self._pending[0]))
        return self.affordance.stats_to_dict()

    def summary(self) -> dict[str, float]:
        return {
            "n_components": self.n_components,
            "weight_total": self.weight_total,
            "weighted_fraction_total": self.weighted_fraction_total,
            "n_current": self._n_current if self._demos is None else len(self._demos),
        }


class KnowledgeState:
    """Models of every object and task, built by applying events.

    Parameters
    ----------
    attributes : sequence of Attribute
        The attributes the knowledge base measures, in order.
    prototypes : {"builtin", "empty"}
        What the knowledge base's prototype dictionary starts from.
    gripper : GripperSpec, optional
        The knowledge base's hand (an empty dictionary is made for it; the built-in one keeps the
        reference hand it was learned with).
    """

    def __init__(
        self,
        attributes: Sequence[Attribute],
        prototypes: str = "builtin",
        gripper: GripperSpec | None = None,
    ) -> None:
        self.attributes = list(attributes)
        #: what the prototype dictionary starts from ("builtin" or "empty"), and for which hand
        self.prototype_start = prototypes
        self.gripper = gripper
        self._book: PrototypeBook | None = None
        #: success per (prototype, task) and the tried poses per (object, task)
        self.success = GraspSuccess()
        self.objects: dict[int, ObjectState] = {}
        self.names: dict[str, int] = {}
        self.tasks: dict[str, TaskState] = {}
        #: decomposition-model key -> p(g | m_i, c) evidence of the recorded trials (the graspability paper)
        self.robustness: dict[str, EllipseRobustness] = {}
        self.head = 0
        #: reads the demonstrations of the tasks not loaded yet (a state opened from snapshots)
        self._loader: TaskLoader | None = None

    def label(self, object_id: int, task: str) -> int | None:
        """The demonstration id of the object's current label for ``task``, or None (loads that
        task only)."""
        found = self.tasks.get(task)
        if found is not None:
            found.load()
        return self.objects[object_id]._labels.get(task)

    @property
    def book(self) -> PrototypeBook:
        """The knowledge base's prototype dictionary (loaded on first use)."""
        if self._book is None:
            self._book = PrototypeBook(self.prototype_start, self.gripper)
        return self._book

    # -- events -----------------------------------------------------------------------------------
    def apply(self, event_id: int, kind: str, payload: Mapping[str, Any]) -> set[str]:
        """Apply one event; return the snapshot keys it changed."""
        if event_id <= self.head:
            return set()
        handler = {
            "observe": self._observe,
            "teach": self._teach,
            "trial": self._trial,
            "simulated": self._simulated,
        }.get(kind)
        changed = handler(payload) if handler is not None else set()
        self.head = event_id
        return changed

    def replay(self, events: Iterable[tuple[int, str, Mapping[str, Any]]]) -> set[str]:
        """Apply events in order; return every snapshot key they changed."""
        changed: set[str] = set()
        for event_id, kind, payload in events:
            changed |= self.apply(event_id, kind, payload)
        return changed

    def _observe(self, p: Mapping[str, Any]) -> set[str]:
        oid = int(p["object_id"])
        obj = self.objects.get(oid)
        if obj is None:
            obj = ObjectState(id=oid, name=str(p["name"]), belief=AttributeBelief(self.attributes))
            self.objects[oid] = obj
            self.names[obj.name] = oid
        labels = obj.labels  # the tasks labelling it are loaded before its belief moves
        measurement = {k: np.asarray(v, dtype=np.float64) for k, v in p["measurement"].items()}
        obj.belief.update(measurement)
        obj.frame = ObjectFrame.from_dict(p["frame"])
        obj.n_views += 1
        changed = {f"belief/{oid}"}
        if p.get("simulated") is not None:
            obj.simulated = copy.deepcopy(dict(p["simulated"]))
            changed.add(f"simulated/{oid}")
        mean = obj.belief.frozen_mean
        for task_name, demo_id in labels.items():
            task = self.tasks[task_name]
            afforded = task.demos[demo_id][1]
            task.affordance.update(str(oid), mean, afforded)  # supersedes, keeps "ever negative"
            changed.add(f"relevance/{task_name}")
        return changed

    def _teach(self, p: Mapping[str, Any]) -> set[str]:
        name = str(p["task"])
        task = self.tasks.get(name)
        if task is None:
            task = TaskState(
                name=name,
                _constraint=TaskConstraintModel(),
                _affordance=AffordanceModel(self.attributes, task=name, deferred_counts=True),
            )
            self.tasks[name] = task
        oid = int(p["object_id"])
        obj = self.objects[oid]
        key = str(oid)
        previous = self.label(oid, name)
        if previous is not None:
            _, _, old_fraction, old_ratio = task.demos.pop(previous)
            if old_fraction is not None:
                task.constraint.remove(key)
                self._count(task, old_fraction, old_ratio, -1)
        demo_id = int(p["demo_id"])
        afforded = bool(p["afforded"])
        fraction = None if p.get("fraction") is None else float(p["fraction"])
        ratio = None if p.get("length_ratio") is None else float(p["length_ratio"])
        task.demos[demo_id] = (oid, afforded, fraction, ratio)
        obj._labels[name] = demo_id
        # update() supersedes an earlier label of the key and remembers it was ever a negative
        task.affordance.update(key, obj.belief.frozen_mean, afforded)
        if fraction is not None:
            task.constraint.update(key, fraction, ratio)
            self._count(task, fraction, ratio, +1)
        changed = {f"relevance/{name}", f"task/{name}"}
        if p.get("part") is not None:  # a pose: the part under the hand joins the dictionary
            pose = np.asarray(p["pose"], dtype=np.float64).reshape(4, 4)
            k = self.book.add(part_from_payload(p["part"]), pose, demo_id)
            changed.add(f"prototype/{k}")
        return changed

    @staticmethod
    def _count(task: TaskState, fraction: float, ratio: float | None, sign: int) -> None:
        weight = float(ratio)
        task.n_components += sign
        task.weight_total += sign * weight
        task.weighted_fraction_total += sign * weight * fraction

    def _simulated(self, p: Mapping[str, Any]) -> set[str]:
        oid = int(p["object_id"])
        self.objects[oid].simulated = copy.deepcopy(dict(p["spec"]))
        return {f"simulated/{oid}"}

    def _trial(self, p: Mapping[str, Any]) -> set[str]:
        changed = self._grasp_outcome(p)
        tag = p.get("decomposition")
        if not tag or tag.get("direction") is None:  # not a moved decomposition grasp
            return changed
        key = str(tag["model"])
        rob = self.robustness.get(key)
        if rob is None:
            rob = self.robustness[key] = EllipseRobustness(int(tag["n_clusters"]))
        rob.update(int(tag["cluster"]), str(tag["direction"]), bool(p["success"]))
        return changed | {f"robustness/{key}"}

    def _grasp_outcome(self, p: Mapping[str, Any]) -> set[str]:
        """A planned grasp's trial: evidence for its prototype and the object's memory."""
        g = p.get("grasp")
        if not g or p.get("task") is None or p.get("object_id") is None:
            return set()
        k, task, oid = int(g["prototype"]), str(p["task"]), int(p["object_id"])
        self.success.update(k, task, oid, g["features"], bool(p["success"]), g.get("local"))
        return {f"success/{k}/{task}", f"memory/{oid}/{task}"}

    # -- snapshots --------------------------------------------------------------------------------
    def snapshot(self, keys: Iterable[str]) -> dict[str, Any]:
        """The JSON state of each snapshot key (``belief/<id>``, ``relevance/<task>``, ``task/<task>``,
        ``robustness/<decomposition model key>``, ``simulated/<id>``, ``prototype/<k>``,
        ``success/<prototype>/<task>``, ``memory/<object id>/<task>``)."""
        out: dict[str, Any] = {}
        for key in keys:
            kind, _, ident = key.partition("/")
            if kind == "belief":
                out[key] = self.objects[int(ident)].belief.to_dict()
            elif kind == "relevance":
                out[key] = self.tasks[ident].relevance_state()
            elif kind == "task":
                out[key] = self.tasks[ident].summary()
            elif kind == "robustness":
                out[key] = self.robustness[ident].to_dict()
            elif kind == "simulated":
                out[key] = copy.deepcopy(self.objects[int(ident)].simulated)
            elif kind == "prototype":
                out[key] = self.book.snapshot(int(ident))
            elif kind == "success":
                k, _, task = ident.partition("/")
                out[key] = self.success.cell_state(int(k), task)
            elif kind == "memory":
                oid, _, task = ident.partition("/")
                out[key] = self.success.memory_state(int(oid), task)
        return out

    def all_snapshot_keys(self) -> list[str]:
        keys = [f"belief/{oid}" for oid in self.objects]
        for name in self.tasks:
            keys += [f"relevance/{name}", f"task/{name}"]
        keys += [f"robustness/{key}" for key in self.robustness]
        keys += [f"simulated/{oid}" for oid, obj in self.objects.items() if obj.simulated]
        if self._book is not None:
            keys += [f"prototype/{k}" for k in self._book.touched()]
        cells, memories = self.success.keys()
        keys += [f"success/{k}/{task}" for k, task in cells]
        keys += [f"memory/{oid}/{task}" for oid, task in memories]
        return keys


def snapshot_close(a: Any, b: Any, rtol: float = 1e-9, atol: float = 1e-9) -> bool:
    """Compare two JSON snapshot states, numbers within tolerance."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return a.keys() == b.keys() and all(snapshot_close(a[k], b[k], rtol, atol) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(
            snapshot_close(x, y, rtol, atol) for x, y in zip(a, b, strict=True)
        )
    if isinstance(a, bool) or isinstance(b, bool):
        return a == b
    if isinstance(a, int | float) and isinstance(b, int | float):
        if a == b:
            return True
        return bool(np.isclose(float(a), float(b), rtol=rtol, atol=atol))
    return a == b
