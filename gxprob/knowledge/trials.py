"""Grasp trials and robustness: storing trial results, and the decomposition (the graspability paper) whose
``p(g | m_i, c)`` posterior is conditioned on the trials recorded against its clusters. A mixin of
:class:`~gxprob.knowledge.base.KnowledgeBase`.
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np
import sqlalchemy as sa

from gxprob._validate import json_shape
from gxprob.errors import UnknownObjectError, ValidationError
from gxprob.grasp import PROVENANCE
from gxprob.knowledge import schema
from gxprob.knowledge.access import KnowledgeBaseAccess
from gxprob.knowledge.records import ObjectRecord
from gxprob.knowledge.state import KnowledgeState
from gxprob.models.grasp_success import N_FEATURES

__all__ = ["TrialsMixin"]

MAX_TRIAL_JSON = 1 << 20
"""The largest trial result (bytes of JSON) ``record_trial`` stores."""


def _trial_data(result: Any) -> dict[str, Any]:
    """The JSON dict of a trial result, or a ValidationError saying what is wrong with it."""
    to_dict = getattr(result, "to_dict", None)
    if to_dict is None or not hasattr(result, "success"):
        raise ValidationError(
            "record_trial() takes a TrialResult (gxprob.sim), got " + type(result).__name__
        )
    try:
        data = to_dict()
    except (TypeError, ValueError, AttributeError) as exc:
        raise ValidationError(
            f"the trial result cannot be stored: its to_dict() failed ({exc}); build it with "
            "gxprob.sim (a grasp is a (4, 4) pose as nested tuples)"
        ) from exc
    if not isinstance(data, dict):
        raise ValidationError(
            f"record_trial() takes a result whose to_dict() is a dict, got {type(data).__name__}"
        )
    if not isinstance(result.success, bool | np.bool_):
        raise ValidationError(f"a trial's success must be True or False, got {result.success!r}")
    if getattr(result, "task", None) is not None and not isinstance(result.task, str):
        raise ValidationError(f"a trial's task must be a task name, got {result.task!r}")
    json_shape(data, "the trial result")
    try:
        size = len(json.dumps(data, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"the trial result is not JSON-serialisable: {exc}") from exc
    if size > MAX_TRIAL_JSON:
        raise ValidationError(
            f"the trial result is {size} bytes of JSON; at most {MAX_TRIAL_JSON} (a trial "
            "records its outcome, pose and provenance, not data)"
        )
    return data


class TrialsMixin(KnowledgeBaseAccess):
    """``record_trial``, ``trials``, ``decompose`` and ``ellipse_robustness_model``."""

    def record_trial(self, result: Any) -> int:
        """Store a grasp-trial result (anything with ``to_dict()``, ``success`` and ``task``).

        A trial whose ``info["decomposition"]`` names the ellipse cluster, direction and step it
        tested (:mod:`gxprob.decomposition.trials`) also updates the Beta-Bernoulli
        posterior ``p(g | m_i, c)`` of that cell, which :meth:`decompose` then uses.

        Returns
        -------
        int
            The trial's id.
        """
        self._check_open()
        data = _trial_data(result)
        name = getattr(result, "object_name", None)
        task = getattr(result, "task", None)
        info = data.get("info") or {}
        if not isinstance(info, dict):
            raise ValidationError(f"a trial's info must be a dict, got {type(info).__name__}")
        tag = info.get("decomposition")
        if tag is not None:
            from gxprob.decomposition.trials import check_tag

            tag = check_tag(tag)
        # a simulator error says nothing of the grasp: stored, but no evidence
        provenance = info.get(PROVENANCE) if data.get("stage") != "error" else None
        with self._writing() as (conn, state):
            known = state.robustness.get(tag["model"]) if tag is not None else None
            if known is not None and known.n_clusters != tag["n_clusters"]:
                raise ValidationError(
                    f"the trial's model {tag['model']} had {known.n_clusters} clusters before, "
                    f"now {tag['n_clusters']}: a trial tag names its model's own clusters"
                )
            oid = state.names.get(name) if isinstance(name, str) else None
            grasp = None
            if provenance is not None:
                oid, grasp = self._attributed(state, provenance, task)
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
                    **({} if grasp is None else {"grasp": grasp}),
                },
            )
            return trial_id

    def _attributed(
        self, state: KnowledgeState, provenance: Any, task: str | None
    ) -> tuple[int, dict[str, Any]]:
        """The object id and the evidence (prototype, pose features) of a planned grasp's trial,
        checked against this knowledge base (:data:`gxprob.grasp.PROVENANCE`)."""
        if not isinstance(provenance, dict):
            raise ValidationError(
                f"info[{PROVENANCE!r}] of a trial must be the dict a plan of a knowledge base "
                f"gives its grasps, got {type(provenance).__name__}"
            )
        if provenance.get("kb") != self.id:
            raise ValidationError(
                f"this trial's grasp was planned by another knowledge base "
                f"({provenance.get('kb')!r}, this is {self.id!r}); record it there, or plan "
                "the grasp here first"
            )
        oid, k = provenance.get("object_id"), provenance.get("prototype")
        obj = state.objects.get(oid) if isinstance(oid, int) else None
        if obj is None or obj.name != provenance.get("object"):
            raise UnknownObjectError(
                f"the trial's grasp was planned on object {provenance.get('object')!r} (id "
                f"{oid!r}), which this knowledge base does not hold; observe it and plan again"
            )
        if task is None or task != provenance.get("task"):
            raise ValidationError(
                f"the trial ran task {task!r} but its grasp was planned for "
                f"{provenance.get('task')!r}; run the trial with the task the grasp was planned for"
            )
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < len(state.book):
            raise ValidationError(f"the trial's grasp names prototype {k!r}, which does not exist")
        try:
            features = np.asarray(provenance.get("features"), dtype=np.float64)
        except (TypeError, ValueError):
            features = np.full(0, np.nan)
        if features.shape != (N_FEATURES,) or not np.all(np.isfinite(features)):
            raise ValidationError(
                f"the trial's provenance lacks its {N_FEATURES} finite pose features; record the "
                "result of a trial of a grasp that kb.plan returned"
            )
        grasp: dict[str, Any] = {"prototype": k, "features": [float(v) for v in features]}
        local = provenance.get("local")  # absent from the plans of before session 6
        if local is not None:
            try:
                pose = np.asarray(local, dtype=np.float64)
            except (TypeError, ValueError):
                pose = np.full(0, np.nan)
            if pose.shape != (7,) or not np.all(np.isfinite(pose)):
                raise ValidationError(
                    "the trial's provenance has a local pose that is not 7 finite numbers "
                    "(position, xyzw quaternion); record the result of a grasp kb.plan returned"
                )
            grasp["local"] = [float(v) for v in pose]
        return oid, grasp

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

    def decompose(self, obj: ObjectRecord | str | int, **options: Any) -> Any:
        """Graspable regions of ``obj`` and a gripper pose each (the graspability paper), from all its views.

        A single view rarely shows an antipodal contact pair, so every stored view of the object is
        merged first (views from opposite sides, as the paper's two cameras give). Returns a
        :class:`~gxprob.decomposition.decompose.Decomposition`; see
        :func:`~gxprob.decomposition.decompose.decompose` for the options.
        """
        import inspect

        from gxprob.decomposition.decompose import decompose_views

        known = set(inspect.signature(decompose_views).parameters) - {"views", "gripper"}
        unknown = sorted(set(options) - known - {"model"})
        if unknown:
            raise ValidationError(
                f"decompose() got unknown options {unknown}; it takes {sorted(known)}"
            )
        model = self.ellipse_robustness_model(options.pop("model", None))
        record = self.object(obj)
        views = [self.view(record, i) for i in range(record.n_views)]
        return decompose_views(views, model, gripper=self._gripper, **options)

    def ellipse_robustness_model(self, model: Any = None) -> Any:
        """A decomposition model (the shipped one by default) whose ``p(g | m_i, c)`` posterior is
        also conditioned on the trials recorded here against its clusters (the graspability paper)."""
        from gxprob.decomposition.model import DecompositionModel

        self._check_open()
        model = DecompositionModel.default() if model is None else model
        if not isinstance(model, DecompositionModel):
            raise ValidationError(f"model must be a DecompositionModel, got {type(model).__name__}")
        with self._reading() as state:
            evidence = state.robustness.get(model.key)
            if evidence is None:
                return model
            return model.with_robustness(model.robustness.conditioned_on(evidence))
