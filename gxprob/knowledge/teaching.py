"""Teaching and the task queries: demonstrations in; affordances, task constraints, grasp
fractions and planned grasps out (Hjelm et al. 2014). A mixin of
:class:`~gxprob.knowledge.base.KnowledgeBase`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import sqlalchemy as sa
from numpy.typing import ArrayLike

from gxprob._validate import optional_name
from gxprob.errors import CloudError, UnknownTaskError, ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.knowledge import schema
from gxprob.knowledge.access import KnowledgeBaseAccess
from gxprob.knowledge.prototype_book import part_payload
from gxprob.knowledge.records import Demonstration, ObjectRecord
from gxprob.models.affordance import AffordanceBelief
from gxprob.models.task_constraint import TaskConstraint

__all__ = ["PLAN_OPTIONS", "TeachingMixin"]

PLAN_OPTIONS = frozenset({"budget_ms", "config", "dictionary", "explore", "plane_z", "sampler"})
"""The keyword options ``kb.plan`` passes to :func:`gxprob.knowledge.planning.plan`."""


class TeachingMixin(KnowledgeBaseAccess):
    """``teach``, ``demonstrations`` and the affordance and task-constraint queries."""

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
            part = None
            if d.pose is not None:
                fraction = float(obj.frame.fraction(d.pose[:3, 3][None])[0])
                part = d.part if d.part is not None else self._part_under_hand(conn, oid, d)
            ratio = None if fraction is None else obj.frame.extents[0] / self._gripper.palm_height
            task_id = conn.execute(
                sa.select(schema.tasks.c.id).where(schema.tasks.c.name == d.task)
            ).scalar()
            if task_id is None:
                task_id = conn.execute(
                    schema.tasks.insert().values(name=d.task)
                ).inserted_primary_key[0]
            previous = state.label(oid, d.task)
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
            if part is not None:  # the state reads the part back from the payload, as a replay
                payload["pose"] = d.pose.tolist()
                payload["part"] = part_payload(part)
            self._commit_event(conn, state, "teach", payload)
            return demo_id

    def _part_under_hand(self, conn: sa.Connection, oid: int, d: Demonstration) -> Any:
        """The surface of the object's latest view within the hand at the demonstration's pose
        (grasp frame; :func:`~gxprob.models.prototypes.extract_part`). A pose with too little
        surface under the hand is refused with a :class:`~gxprob.errors.CloudError`."""
        from gxprob.models.prototypes import extract_part

        blob = conn.execute(
            sa.select(schema.views.c.cloud)
            .where(schema.views.c.object_id == oid)
            .order_by(schema.views.c.id.desc())
            .limit(1)
        ).scalar_one()
        try:
            return extract_part(PointCloud.from_bytes(blob), d.pose, self._gripper)
        except CloudError as exc:
            raise CloudError(
                f"the grasp taught on {d.object if isinstance(d.object, str) else oid!r} for "
                f"{d.task!r} has no object surface under the hand ({exc}); check that the pose is "
                "in the world frame of the object's latest view, or teach a fraction instead"
            ) from exc

    def demonstrations(
        self, task: str | None = None, *, current: bool = True
    ) -> list[dict[str, Any]]:
        """Demonstrations as dicts (task, object, afforded, fraction, ...); superseded ones too when ``current=False``."""
        self._check_open()
        task = optional_name(task, "task")
        if not isinstance(current, bool):
            raise ValidationError(f"current must be True or False, got {current!r}")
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
        if not isinstance(attributes, Mapping):
            raise ValidationError(
                "predict_affordance takes a dict of attribute name to value, got "
                f"{type(attributes).__name__}; see kb.attribute_names for the names"
            )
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
        """Grasps on ``obj`` for ``task`` by importance sampling of f1 * f2 (Hjelm et al. 2014, eq. 8-11).

        Returns a :class:`~gxprob.grasp.GraspSet` (best first); without a task the
        grasps are ranked by the gripper constraint f2 alone. See :func:`gxprob.knowledge.planning.plan`
        for the options (``dictionary``, ``config``, ``plane_z``, ``explore``, ``budget_ms``,
        ``sampler``).
        """
        from gxprob.knowledge.planning import plan

        unknown = sorted(set(options) - PLAN_OPTIONS)
        if unknown:
            raise ValidationError(
                f"kb.plan() takes no option {', '.join(unknown)}; its options are "
                f"{', '.join(sorted(PLAN_OPTIONS))}"
            )
        return plan(self, obj, task, k=k, seed=seed, proposals=proposals, **options)
