"""KnowledgeBase: the facade users teach and query (observe, teach, affords, task_constraint, ...).

Every write is one transaction that appends an event, writes the records it creates and the
snapshots of the posteriors it changes. The in-memory models are a materialised view of the event
log: before each call the knowledge base applies the events other processes appended, so several
processes (or threads) can teach one knowledge base at once.

Opening loads the models from the stored snapshots when they describe the end of the log
(:mod:`gxprob.knowledge.loading`) and replays the whole log otherwise.
"""

from __future__ import annotations

import copy
import json
import logging
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import sqlalchemy as sa
from numpy.typing import ArrayLike

from gxprob import attributes as attribute_registry
from gxprob.attributes.shape import measure
from gxprob.constants import DEFAULT_GRIPPER, GripperSpec, tol
from gxprob.errors import (
    CloudError,
    GxprobError,
    KnowledgeBaseError,
    UnknownObjectError,
    UnknownTaskError,
    ValidationError,
)
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.knowledge import loading, schema
from gxprob.knowledge.records import (
    Demonstration,
    Event,
    ObjectRecord,
    validate_name,
    validate_simulated,
)
from gxprob.knowledge.state import KnowledgeState, TaskState, snapshot_close
from gxprob.knowledge.store import Store
from gxprob.models.affordance import AffordanceBelief
from gxprob.models.task_constraint import TaskConstraint

__all__ = ["KnowledgeBase"]

log = logging.getLogger(__name__)

#: Voxel size (m) of the stored, measured view: 3 mm keeps the detail a gripper feels.
VIEW_VOXEL = 0.003


class KnowledgeBase:
    """A persistent, incrementally updated knowledge base of objects, tasks and demonstrations.

    Open one with :meth:`open`; use it as a context manager or call :meth:`close`.
    """

    def __init__(
        self,
        store: Store,
        gripper: GripperSpec,
        attributes: Sequence[str],
        *,
        replay: bool = False,
    ) -> None:
        self._store = store
        self._gripper = gripper
        self._attribute_names = list(attributes)
        self._attributes = attribute_registry.registered(self._attribute_names)
        self._lock = threading.RLock()
        self._state = KnowledgeState(self._attributes)
        #: try the snapshots before replaying into the (empty) state
        self._load_pending = not replay
        self._closed = False
        with self._store.read() as conn:
            loaded = self._sync(conn)
        if not loaded and not replay and self._state.head > 0:
            self._mark_snapshots()

    # -- opening and closing ----------------------------------------------------------------------
    @classmethod
    def open(
        cls,
        path_or_url: str | Path = ":memory:",
        *,
        gripper: GripperSpec | None = None,
        attributes: Sequence[str] | None = None,
        replay: bool = False,
    ) -> KnowledgeBase:
        """Open (or create) a knowledge base.

        The models are loaded from the stored snapshots when those describe the end of the event
        log (reading the objects, tasks and current demonstrations, updating no model; see
        :mod:`gxprob.knowledge.loading`); otherwise the whole log is replayed, and when that replay
        agrees with the stored snapshots they are marked as current, so that the next open is fast.

        Parameters
        ----------
        path_or_url : str or Path
            A SQLite file (created when missing), ``":memory:"`` for a throwaway, or a SQLAlchemy URL.
        gripper : GripperSpec, optional
            The gripper whose palm height scales the task constraints. Stored in a new knowledge
            base; an existing one keeps its own and refuses a different one.
        attributes : sequence of str, optional
            Attribute names to measure (default: every registered attribute). Stored likewise.
        replay : bool
            Ignore the snapshots and replay the whole event log (as :meth:`rebuild` does).

        Raises
        ------
        KnowledgeBaseError
            A corrupt or foreign file, or a gripper / attribute set that differs from the stored one.
        """
        store = Store(path_or_url)
        try:
            gripper, names = cls._settings(store, gripper, attributes)
            return cls(store, gripper, names, replay=replay)
        except BaseException:
            store.dispose()
            raise

    @staticmethod
    def _settings(
        store: Store, gripper: GripperSpec | None, attributes: Sequence[str] | None
    ) -> tuple[GripperSpec, list[str]]:
        with store.read() as conn:
            rows = dict(conn.execute(sa.select(schema.meta.c.key, schema.meta.c.value)).all())
        wanted_names = None if attributes is None else [str(a) for a in attributes]
        if wanted_names is not None:
            attribute_registry.registered(wanted_names)  # unknown names raise here
        if "gripper" in rows:
            stored = GripperSpec.from_dict(json.loads(rows["gripper"]))
            names = json.loads(rows["attributes"])
            if gripper is not None and gripper != stored:
                raise KnowledgeBaseError(
                    f"this knowledge base was built for the gripper {stored}; open it without a "
                    "gripper argument, or start a new knowledge base for another gripper"
                )
            if wanted_names is not None and wanted_names != names:
                raise KnowledgeBaseError(
                    f"this knowledge base measures the attributes {names}; open it without an "
                    "attributes argument, or start a new one"
                )
            return stored, names
        chosen = gripper or DEFAULT_GRIPPER
        names = wanted_names or attribute_registry.names()
        try:
            with store.write() as conn:
                conn.execute(
                    schema.meta.insert(),
                    [
                        {"key": "gripper", "value": json.dumps(chosen.to_dict())},
                        {"key": "attributes", "value": json.dumps(names)},
                    ],
                )
        except sa.exc.IntegrityError:  # another process stored its settings first: check those
            return KnowledgeBase._settings(store, gripper, attributes)
        return chosen, names

    def close(self) -> None:
        """Release the database; further calls raise."""
        with self._lock:
            if not self._closed:
                self._store.dispose()
                self._closed = True

    def __enter__(self) -> KnowledgeBase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"KnowledgeBase({self._store.url!r}, objects={len(self._state.objects)}, tasks={sorted(self._state.tasks)})"

    @property
    def url(self) -> str:
        """The SQLAlchemy URL of the store."""
        return self._store.url

    @property
    def gripper(self) -> GripperSpec:
        """The gripper this knowledge base scales its task constraints by."""
        return self._gripper

    @property
    def attribute_names(self) -> list[str]:
        """Names of the attributes measured on every view."""
        return list(self._attribute_names)

    # -- synchronisation --------------------------------------------------------------------------
    def _sync(self, conn: sa.Connection) -> bool:
        """Catch up with the log; an empty state is first loaded from the snapshots when they are
        current. Returns whether it was so loaded."""
        loaded = False
        if self._load_pending:
            self._load_pending = False
            state, reason = loading.load_state(conn, self._attributes)
            if state is not None:
                self._state, loaded = state, True
            log.info("%s: %s", self._store.url, reason)
        rows = conn.execute(
            sa.select(schema.events.c.id, schema.events.c.kind, schema.events.c.payload)
            .where(schema.events.c.id > self._state.head)
            .order_by(schema.events.c.id)
        ).all()
        if rows:
            self._state.replay((int(r[0]), r[1], r[2]) for r in rows)
            log.debug("%s: replayed events %d to %d", self._store.url, rows[0][0], rows[-1][0])
        return loaded

    def _mark_snapshots(self) -> None:
        """After a full replay at open: when the stored snapshots equal the replayed state, record
        them as current (a knowledge base written before the snapshot head existed, or by a writer
        that did not keep it), so that the next open loads them. The head is kept only if loading
        then succeeds; disagreeing snapshots are left alone for :meth:`verify` to report."""
        state = self._state
        replayed = state.snapshot(state.all_snapshot_keys())
        stored = self.stored_snapshots()
        if set(replayed) != set(stored) or not all(
            snapshot_close(replayed[k], stored[k]) for k in replayed
        ):
            log.warning(
                "%s: the stored snapshots differ from a replay of the event log; every open "
                "replays the log until they agree (see KnowledgeBase.verify)",
                self._store.url,
            )
            return
        try:
            with self._store.write() as conn:
                if self._store.head(conn) != state.head:
                    return  # another process wrote meanwhile; it marked its own snapshots
                e = schema.events
                row = conn.execute(
                    sa.select(e.c.kind, e.c.payload).where(e.c.id == state.head)
                ).one()
                loading.write_head(conn, state.head, row.kind, row.payload)
                loaded, reason = loading.load_state(conn, self._attributes)
                if loaded is None:
                    raise _Unmarked(reason)
        except _Unmarked as exc:  # rolled back: the snapshots agree, the tables do not
            log.warning("%s: every open replays the event log (%s)", self._store.url, exc)
        except (KnowledgeBaseError, sa.exc.DBAPIError) as exc:  # e.g. a read-only file
            log.info("%s: could not mark the snapshots as current (%s)", self._store.url, exc)

    def _check_open(self) -> None:
        if self._closed:
            raise KnowledgeBaseError(
                "this knowledge base is closed; open it again with KnowledgeBase.open"
            )

    def _reading(self) -> _Reading:
        return _Reading(self)

    def _writing(self) -> _Writing:
        return _Writing(self)

    # -- observe ----------------------------------------------------------------------------------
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
                "measurement": {k: v.tolist() for k, v in measurement.items()},
                "frame": frame.to_dict(),
                **({} if spec is None else {"simulated": spec}),
            }
            self._commit_event(conn, state, "observe", payload)
            return self._record(state, oid)

    # -- simulated counterparts -------------------------------------------------------------------
    def set_simulated(self, obj: ObjectRecord | str | int, spec: Mapping[str, Any] | Any) -> None:
        """Record the simulated object that ``obj``'s views were taken of (an event of the log).

        Parameters
        ----------
        obj : ObjectRecord, str or int
            A known object.
        spec : mapping or dataclass
            A JSON object with a ``kind`` (for :mod:`gxprob.sim`: an ``ObjectSpec`` or its
            fields); it replaces any earlier counterpart.

        Raises
        ------
        UnknownObjectError
            ``obj`` was never observed.
        ValidationError
            ``spec`` is not a JSON object with a ``kind`` (nothing is written).
        """
        self._check_open()
        data = validate_simulated(spec)
        with self._writing() as (conn, state):
            oid = self._object_id(state, obj)
            self._commit_event(conn, state, "simulated", {"object_id": oid, "spec": data})

    def simulated(self, obj: ObjectRecord | str | int) -> dict[str, Any] | None:
        """The simulated counterpart of ``obj`` as stored (a copy), or None when it has none."""
        self._check_open()
        with self._reading() as state:
            found = state.objects[self._object_id(state, obj)].simulated
            return None if found is None else copy.deepcopy(found)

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

    # -- teach ------------------------------------------------------------------------------------
    def teach(self, demonstration: Demonstration) -> int:
        """Record a demonstration and update the posteriors, in one transaction.

        A later label for the same object and task supersedes the earlier one (the history keeps
        both). A demonstration whose ``source`` was taught before is ignored (idempotent imports).

        Returns
        -------
        int
            The demonstration's id.
        """
        self._check_open()
        if not isinstance(demonstration, Demonstration):
            raise ValidationError(
                f"teach() takes a gxprob.Demonstration, got {type(demonstration).__name__}"
            )
        d = demonstration
        now = time.time()
        with self._writing() as (conn, state):
            if d.source is not None:
                existing = conn.execute(
                    sa.select(schema.demonstrations.c.id).where(
                        schema.demonstrations.c.source == d.source
                    )
                ).scalar()
                if existing is not None:
                    return int(existing)
            oid = self._object_id(state, d.object)
            obj = state.objects[oid]
            fraction = d.fraction
            if d.pose is not None:
                fraction = float(obj.frame.fraction(d.pose[:3, 3][None])[0])
            ratio = None if fraction is None else obj.frame.extents[0] / self._gripper.palm_height
            task_id = conn.execute(
                sa.select(schema.tasks.c.id).where(schema.tasks.c.name == d.task)
            ).scalar()
            if task_id is None:
                task_id = conn.execute(
                    schema.tasks.insert().values(name=d.task)
                ).inserted_primary_key[0]
            previous = obj.labels.get(d.task)
            demo_id = int(
                conn.execute(
                    schema.demonstrations.insert().values(
                        task_id=task_id,
                        object_id=oid,
                        afforded=d.afforded,
                        fraction=fraction,
                        length_ratio=ratio,
                        pose=None if d.pose is None else d.pose.tolist(),
                        source=d.source,
                        created_at=now,
                    )
                ).inserted_primary_key[0]
            )
            if previous is not None:
                conn.execute(
                    schema.demonstrations.update()
                    .where(schema.demonstrations.c.id == previous)
                    .values(superseded_by=demo_id)
                )
            payload = {
                "demo_id": demo_id,
                "task": d.task,
                "object_id": oid,
                "afforded": d.afforded,
                "fraction": fraction,
                "length_ratio": None if ratio is None else float(ratio),
                "supersedes": previous,
            }
            self._commit_event(conn, state, "teach", payload)
            return demo_id

    def _commit_event(
        self, conn: sa.Connection, state: KnowledgeState, kind: str, payload: dict[str, Any]
    ) -> int:
        event_id = self._store.append_event(conn, kind, payload)
        changed = state.apply(event_id, kind, payload)
        self._store.put_snapshots(conn, event_id, state.snapshot(changed))
        loading.write_head(conn, event_id, kind, payload)
        return event_id

    # -- trials -----------------------------------------------------------------------------------
    def record_trial(self, result: Any) -> int:
        """Store a grasp-trial result (anything with ``to_dict()``, ``success`` and ``task``).

        A trial whose ``info["decomposition"]`` names the ellipse cluster, direction and step it
        tested (:mod:`gxprob.planning.decomposition.trials`) also updates the Beta-Bernoulli
        posterior ``p(g | m_i, c)`` of that cell, which :meth:`decompose` then uses.

        Returns
        -------
        int
            The trial's id.
        """
        self._check_open()
        to_dict = getattr(result, "to_dict", None)
        if to_dict is None or not hasattr(result, "success"):
            raise ValidationError(
                "record_trial() takes a TrialResult (gxprob.sim), got " + type(result).__name__
            )
        data = to_dict()
        try:
            json.dumps(data, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ValidationError(f"the trial result is not JSON-serialisable: {exc}") from exc
        name = getattr(result, "object_name", None)
        task = getattr(result, "task", None)
        tag = (data.get("info") or {}).get("decomposition")
        if tag is not None:
            from gxprob.planning.decomposition.trials import check_tag

            tag = check_tag(tag)
        with self._writing() as (conn, state):
            known = state.robustness.get(tag["model"]) if tag is not None else None
            if known is not None and known.n_clusters != tag["n_clusters"]:
                raise ValidationError(
                    f"the trial's model {tag['model']} had {known.n_clusters} clusters before, "
                    f"now {tag['n_clusters']}: a trial tag names its model's own clusters"
                )
            oid = state.names.get(name) if isinstance(name, str) else None
            trial_id = int(
                conn.execute(
                    schema.trials.insert().values(
                        object_id=oid,
                        task=task,
                        success=bool(result.success),
                        result=data,
                        created_at=time.time(),
                    )
                ).inserted_primary_key[0]
            )
            self._commit_event(
                conn,
                state,
                "trial",
                {
                    "trial_id": trial_id,
                    "object_id": oid,
                    "task": task,
                    "success": bool(result.success),
                    **({} if tag is None else {"decomposition": tag}),
                },
            )
            return trial_id

    def trials(
        self, *, task: str | None = None, object: ObjectRecord | str | int | None = None
    ) -> list[dict[str, Any]]:
        """Stored trial results (their ``to_dict()`` form with ``id``), oldest first.

        Parameters
        ----------
        task : str, optional
            Only the trials of this task.
        object : ObjectRecord, str or int, optional
            Only the trials of this object (by record, name or id): those recorded while an object
            of their ``object_name`` was known.

        Raises
        ------
        UnknownObjectError
            ``object`` was never observed.
        """
        self._check_open()
        t = schema.trials
        query = sa.select(t.c.id, t.c.result).order_by(t.c.id)
        if task is not None:
            query = query.where(t.c.task == task)
        if object is not None:
            with self._reading() as state:
                query = query.where(t.c.object_id == self._object_id(state, object))
        with self._store.read() as conn:
            return [{"id": int(i), **r} for i, r in conn.execute(query).all()]

    # -- queries ----------------------------------------------------------------------------------
    def _object_id(self, state: KnowledgeState, obj: ObjectRecord | str | int) -> int:
        if isinstance(obj, ObjectRecord):  # a record of another knowledge base must not alias
            known = state.objects.get(obj.id)
            oid = obj.id if known is not None and known.name == obj.name else None
        elif isinstance(obj, bool):
            oid = None
        elif isinstance(obj, int | np.integer):
            oid = int(obj) if int(obj) in state.objects else None
        elif isinstance(obj, str):
            oid = state.names.get(obj.strip())
        else:
            raise ValidationError(
                f"an object is named by an ObjectRecord, a name or an id, got {type(obj).__name__}"
            )
        if oid is None:
            known = sorted(state.names)[:10]
            raise UnknownObjectError(
                f"unknown object {getattr(obj, 'name', obj)!r}; observe it first with kb.observe(cloud, name) "
                f"(known objects: {known})"
            )
        return oid

    def _task(self, state: KnowledgeState, task: str) -> TaskState:
        name = validate_name(task, "task")
        found = state.tasks.get(name)
        if found is None:
            raise UnknownTaskError(
                f"task {name!r} has not been taught; teach a gxprob.Demonstration(task={name!r}, ...) "
                f"first (known tasks: {sorted(state.tasks)})"
            )
        return found

    @staticmethod
    def _record(state: KnowledgeState, oid: int) -> ObjectRecord:
        obj = state.objects[oid]
        posterior = obj.belief.get()
        return ObjectRecord(
            id=oid,
            name=obj.name,
            n_views=obj.n_views,
            frame=obj.frame,
            attributes={k: np.array(v[0]) for k, v in posterior.items()},
            attribute_std={k: np.array(v[1]) for k, v in posterior.items()},
        )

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

    def tasks(self) -> list[str]:
        """Names of the tasks taught so far."""
        self._check_open()
        with self._reading() as state:
            return sorted(state.tasks)

    def affords(self, obj: ObjectRecord | str | int, task: str) -> AffordanceBelief:
        """Does ``obj`` afford ``task``? The rule's decision and the Bayesian probability."""
        self._check_open()
        with self._reading() as state:
            oid = self._object_id(state, obj)
            model = self._task(state, task).affordance
            return model.predict(state.objects[oid].belief.mean)

    def predict_affordance(self, attributes: dict[str, ArrayLike], task: str) -> AffordanceBelief:
        """The affordance belief for hypothetical attribute values (analysis without observing).

        Parameters
        ----------
        attributes : dict of str to (d,) array_like
            A value for every attribute the knowledge base measures (see ``attribute_names``).
        task : str
        """
        self._check_open()
        missing = set(self._attribute_names) - set(attributes)
        if missing:
            raise ValidationError(
                f"predict_affordance needs a value for every attribute; missing {sorted(missing)}"
            )
        with self._reading() as state:
            return self._task(state, task).affordance.predict(attributes)

    def task_constraint(self, task: str) -> TaskConstraint:
        """The task constraint t(y) on the main axis learned from the task's grasp demonstrations."""
        self._check_open()
        with self._reading() as state:
            found = self._task(state, task)
            if found.n_components == 0:
                raise UnknownTaskError(
                    f"task {task!r} has no demonstrated grasp yet; teach a Demonstration with a grasp "
                    "(a fraction of the main axis or a pose)"
                )
            return found.constraint.get()

    def infer_fraction(self, obj: ObjectRecord | str | int, task: str) -> float:
        """Where to grasp ``obj`` for ``task``: the constraint's mode within the admissible range.

        The admissible range keeps a palm of height ``l_g`` on the object
        (:meth:`ObjectRecord.admissible_fractions`).
        """
        record = self.object(obj)
        constraint = self.task_constraint(task)
        return float(constraint.mode(admissible=record.admissible_fractions(self._gripper)))

    def plan(
        self,
        obj: ObjectRecord | str | int,
        task: str | None = None,
        k: int = 5,
        seed: int = 0,
        proposals: int = 1024,
        **options: Any,
    ) -> Any:
        """Grasps on ``obj`` for ``task`` by importance sampling of f1 * f2 (paper 000, eq. 8-11).

        Returns a :class:`~gxprob.planning.graspset.GraspSet` (best first); without a task the
        grasps are ranked by the gripper constraint f2 alone. See :func:`gxprob.planning.api.plan`
        for the options (``dictionary``, ``config``, ``plane_z``).
        """
        from gxprob.planning.api import plan

        return plan(self, obj, task, k=k, seed=seed, proposals=proposals, **options)

    def decompose(self, obj: ObjectRecord | str | int, **options: Any) -> Any:
        """Graspable regions of ``obj`` and a gripper pose each (paper 001), from all its views.

        A single view rarely shows an antipodal contact pair, so every stored view of the object is
        merged first (views from opposite sides, as the paper's two cameras give). Returns a
        :class:`~gxprob.planning.decomposition.decompose.Decomposition`; see
        :func:`~gxprob.planning.decomposition.decompose.decompose` for the options.
        """
        from gxprob.planning.decomposition.decompose import decompose_views

        model = self.ellipse_robustness_model(options.pop("model", None))
        record = self.object(obj)
        views = [self.view(record, i) for i in range(record.n_views)]
        return decompose_views(views, model, gripper=self._gripper, **options)

    def ellipse_robustness_model(self, model: Any = None) -> Any:
        """A decomposition model (the shipped one by default) whose ``p(g | m_i, c)`` posterior is
        also conditioned on the trials recorded here against its clusters (paper 001)."""
        from gxprob.planning.decomposition.training import DecompositionModel

        self._check_open()
        model = DecompositionModel.default() if model is None else model
        if not isinstance(model, DecompositionModel):
            raise ValidationError(f"model must be a DecompositionModel, got {type(model).__name__}")
        with self._reading() as state:
            evidence = state.robustness.get(model.key)
            if evidence is None:
                return model
            return model.with_robustness(model.robustness.conditioned_on(evidence))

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

    def history(self, *, kind: str | None = None, limit: int | None = None) -> list[Event]:
        """The event log, oldest first (the newest ``limit`` events when given)."""
        self._check_open()
        query = sa.select(schema.events).order_by(schema.events.c.id.desc())
        if kind is not None:
            query = query.where(schema.events.c.kind == kind)
        if limit is not None:
            query = query.limit(int(limit))
        with self._store.read() as conn:
            rows = conn.execute(query).all()
        return [
            Event(id=int(r.id), kind=r.kind, payload=r.payload, created_at=float(r.created_at))
            for r in reversed(rows)
        ]

    def demonstrations(
        self, task: str | None = None, *, current: bool = True
    ) -> list[dict[str, Any]]:
        """Demonstrations as dicts (task, object, afforded, fraction, ...); superseded ones too when ``current=False``."""
        self._check_open()
        d, t, o = schema.demonstrations, schema.tasks, schema.objects
        query = (
            sa.select(
                d.c.id,
                t.c.name.label("task"),
                o.c.name.label("object"),
                d.c.afforded,
                d.c.fraction,
                d.c.length_ratio,
                d.c.superseded_by,
                d.c.source,
            )
            .join(t, t.c.id == d.c.task_id)
            .join(o, o.c.id == d.c.object_id)
            .order_by(d.c.id)
        )
        if task is not None:
            query = query.where(t.c.name == task)
        if current:
            query = query.where(d.c.superseded_by.is_(None))
        with self._store.read() as conn:
            return [dict(r._mapping) for r in conn.execute(query).all()]

    # -- integrity --------------------------------------------------------------------------------
    def rebuild(self) -> dict[str, Any]:
        """Replay the whole event log into fresh models; return their snapshot states."""
        self._check_open()
        fresh = KnowledgeState(self._attributes)
        with self._store.read() as conn:
            rows = conn.execute(
                sa.select(
                    schema.events.c.id, schema.events.c.kind, schema.events.c.payload
                ).order_by(schema.events.c.id)
            ).all()
        fresh.replay((int(r[0]), r[1], r[2]) for r in rows)
        return fresh.snapshot(fresh.all_snapshot_keys())

    def stored_snapshots(self) -> dict[str, Any]:
        """The snapshot states stored in the database."""
        self._check_open()
        with self._store.read() as conn:
            return {
                k: s
                for k, s in conn.execute(
                    sa.select(schema.snapshots.c.key, schema.snapshots.c.state)
                ).all()
            }

    def verify(self) -> list[str]:
        """Keys whose stored snapshot differs from a rebuild from the event log (empty when sound)."""
        rebuilt = self.rebuild()
        stored = self.stored_snapshots()
        keys = set(rebuilt) | set(stored)
        return sorted(k for k in keys if not snapshot_close(rebuilt.get(k), stored.get(k)))

    # -- packs ------------------------------------------------------------------------------------
    def load_pack(self, name: str | Path, scenario: str | None = None) -> dict[str, int]:
        """Import a knowledge pack (``kb/<name>`` shipped with gxprob, or a folder); idempotent.

        Returns
        -------
        dict
            Counts of what was new: ``{"objects": ..., "views": ..., "demonstrations": ...}``.
        """
        from gxprob.knowledge.packs import load_pack

        return load_pack(self, name, scenario=scenario)


class _Unmarked(Exception):  # noqa: N818 (not an error: a reason to roll back)
    """The snapshots agree with the log but would not load; the head is not written."""


class _Reading:
    """Context: lock, catch up with the log, yield the state."""

    def __init__(self, kb: KnowledgeBase) -> None:
        self.kb = kb

    def __enter__(self) -> KnowledgeState:
        self.kb._lock.acquire()
        try:
            with self.kb._store.read() as conn:
                self.kb._sync(conn)
        except BaseException:
            self.kb._lock.release()
            raise
        return self.kb._state

    def __exit__(self, *exc: object) -> None:
        self.kb._lock.release()


class _Writing:
    """Context: lock, one write transaction, catch up; on failure the models are rebuilt."""

    def __init__(self, kb: KnowledgeBase) -> None:
        self.kb = kb
        self._tx: Any = None
        self._synced_head = 0

    def __enter__(self) -> tuple[sa.Connection, KnowledgeState]:
        self.kb._lock.acquire()
        try:
            self._tx = self.kb._store.write()
            conn = self._tx.__enter__()
            self.kb._sync(conn)
            self._synced_head = self.kb._state.head
        except BaseException:
            self._tx = None
            self.kb._lock.release()
            raise
        return conn, self.kb._state

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> bool:
        try:
            try:
                self._tx.__exit__(exc_type, exc, tb)
            except BaseException:
                self._reset()
                raise
            if exc_type is not None:
                self._reset()
                if isinstance(exc, sa.exc.DBAPIError) and not isinstance(exc, GxprobError):
                    raise KnowledgeBaseError(
                        f"the knowledge base could not be written ({exc.orig}); nothing was changed"
                    ) from exc
        finally:
            self.kb._lock.release()
        return False

    def _reset(self) -> None:
        # The transaction rolled back. If the in-memory models already applied its event, rebuild
        # them from the log on the next call; a failure before that (a bad argument) costs nothing.
        if self.kb._state.head != self._synced_head:
            self.kb._state = KnowledgeState(self.kb._attributes)
            self.kb._load_pending = True
