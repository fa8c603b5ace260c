"""What an answer or a plan rests on: the examples, relevances, demonstrations, prototypes and
trials behind ``kb.affords(obj, task)`` and ``kb.plan(obj, task)``. A mixin of
:class:`~gxprob.knowledge.base.KnowledgeBase`.

The affordance (Hjelm et al. 2014, sec. III-B): per attribute, the object's value, its nearest positive
and nearest negative example for the task (the TRANSFER BY ATTRIBUTE rule compares their
distances), whether the rule holds the attribute irrelevant (epsilon-irrelevance) and the
Bayesian relevance. The task constraint (sec. IV-B): the grasp demonstrations whose components
make it, with their weights ``l_n / l_g`` normalised. The plan (sec. IV-D): the prototype of each
top grasp with the demonstrations whose parts made it and the recorded trials of it for the task.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from gxprob.errors import GxprobError
from gxprob.knowledge.access import KnowledgeBaseAccess
from gxprob.knowledge.records import ObjectRecord
from gxprob.knowledge.state import KnowledgeState, TaskState

__all__ = [
    "AttributeReason",
    "ConstraintDemonstration",
    "ExampleRef",
    "ExplainMixin",
    "Explanation",
    "GraspReason",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExampleRef:
    """A labelled example: the object and its distance to the query in one attribute."""

    object: str
    distance: float


@dataclass(frozen=True)
class AttributeReason:
    """What one attribute says about the answer.

    Attributes
    ----------
    name : str
    value : list of float
        The object's attribute (posterior mean of its views).
    relevance : float
        Posterior probability that the task depends on the attribute (Bayesian model).
    irrelevant_by_rule : bool
        The rule skips it (a positive within epsilon of an example shown as negative).
    nearest_positive, nearest_negative : ExampleRef or None
        None when the task has no example of that label.
    """

    name: str
    value: list[float]
    relevance: float
    irrelevant_by_rule: bool
    nearest_positive: ExampleRef | None
    nearest_negative: ExampleRef | None

    @property
    def passes_rule(self) -> bool:
        """It does not veto the rule: irrelevant, or nearer a positive than a negative."""
        pos = math.inf if self.nearest_positive is None else self.nearest_positive.distance
        neg = math.inf if self.nearest_negative is None else self.nearest_negative.distance
        return self.irrelevant_by_rule or pos <= neg


@dataclass(frozen=True)
class ConstraintDemonstration:
    """A grasp demonstration behind the task constraint: one mixture component."""

    demonstration: int
    object: str
    fraction: float
    length_ratio: float
    weight: float


@dataclass(frozen=True)
class GraspReason:
    """One of the top planned grasps and its prototype's evidence.

    Attributes
    ----------
    rank : int
    prototype : int
    fraction, score : float
        Where on the main axis the grasp is, and its planner score ``f1 f2``.
    origin : {"builtin", "taught"}
    demonstrations : list of dict
        The demonstrations whose parts made the prototype (``id``, ``task``, ``object``,
        ``fraction``).
    trials : list of dict
        The recorded trials of the prototype for the task (``id``, ``object``, ``success``,
        ``stage``).
    successes, failures : int
    success_mean : float
        Posterior mean success of the prototype for the task.
    """

    rank: int
    prototype: int
    fraction: float
    score: float
    origin: str
    demonstrations: list[dict[str, Any]]
    trials: list[dict[str, Any]]
    successes: int
    failures: int
    success_mean: float


@dataclass(frozen=True)
class Explanation:
    """What ``kb.affords(obj, task)`` and ``kb.plan(obj, task)`` rest on.

    Attributes
    ----------
    object, task : str
    probability : float
        Bayesian ``P(affords)``.
    decision, rule_decision : bool
        The Bayesian decision (``probability > 0.5``) and that of the paper's rule.
    taught : bool or None
        The object's own label for the task, None when it has none.
    attributes : list of AttributeReason
    constraint : list of ConstraintDemonstration
        Empty when the task has no grasp demonstration.
    constraint_mode : float or None
        The constraint's mode on the main axis.
    grasps : list of GraspReason
        Empty when no plan was asked for or none could be made (see ``notes``).
    notes : list of str
    """

    object: str
    task: str
    probability: float
    decision: bool
    rule_decision: bool
    taught: bool | None
    attributes: list[AttributeReason]
    constraint: list[ConstraintDemonstration]
    constraint_mode: float | None
    grasps: list[GraspReason] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (distances may be ``inf``)."""
        return asdict(self)

    def lines(self) -> list[str]:
        """The explanation as plain sentences, one a line."""
        verdict = "affords" if self.decision else "does not afford"
        rule = "affords" if self.rule_decision else "does not afford"
        out = [f"{self.object} {verdict} {self.task} (P = {self.probability:.2f}; rule: {rule})."]
        if self.taught is not None:
            out.append(f"It was taught as {'afforded' if self.taught else 'not afforded'}.")
        for a in self.attributes:
            pos = "none" if a.nearest_positive is None else _ref(a.nearest_positive)
            neg = "none" if a.nearest_negative is None else _ref(a.nearest_negative)
            skip = ", irrelevant by the rule" if a.irrelevant_by_rule else ""
            out.append(
                f"{a.name} = {_vec(a.value)}: nearest positive {pos}, nearest negative {neg}; "
                f"relevance {a.relevance:.2f}{skip}."
            )
        if self.constraint:
            demos = ", ".join(
                f"{c.object} at {c.fraction:.2f} (weight {c.weight:.2f})" for c in self.constraint
            )
            out.append(
                f"The {self.task} constraint (mode {self.constraint_mode:.2f}) rests on {demos}."
            )
        for g in self.grasps:
            made = ", ".join(f"{d['object']} ({d['task']})" for d in g.demonstrations) or "none"
            out.append(
                f"Grasp {g.rank}: prototype {g.prototype} ({g.origin}, from demonstrations: "
                f"{made}) at {g.fraction:.2f}, score {g.score:.3g}; trials for {self.task}: "
                f"{g.successes} succeeded, {g.failures} failed (mean {g.success_mean:.2f})."
            )
        return out + list(self.notes)


def _ref(r: ExampleRef) -> str:
    return f"{r.object} ({r.distance:.3f})"


def _vec(v: list[float]) -> str:
    return "(" + ", ".join(f"{x:.3f}" for x in v) + ")" if len(v) > 1 else f"{v[0]:.3f}"


def _attribute_reasons(
    kb: KnowledgeBaseAccess, state: KnowledgeState, t: TaskState, oid: int
) -> tuple[Any, list[AttributeReason]]:
    model = t.affordance
    x = state.objects[oid].belief.mean
    belief = model.predict(x)
    keys = model.keys()
    examples = [model.example(key) for key in keys]
    names = [state.objects[int(key)].name for key in keys]
    pos = np.array([e.afforded for e in examples], dtype=bool)
    out = []
    for a in kb._attributes:
        nearest: list[ExampleRef | None] = [None, None]
        if examples:
            X = np.array([e.x[a.name] for e in examples], dtype=np.float64)
            d = np.asarray(a.distance(X, np.asarray(x[a.name], dtype=np.float64)), dtype=float)
            for side, mask in enumerate((pos, ~pos)):
                if mask.any():
                    i = int(np.flatnonzero(mask)[np.argmin(d[mask])])
                    nearest[side] = ExampleRef(names[i], float(d[i]))
        ev = belief.evidence[a.name]
        out.append(
            AttributeReason(
                a.name,
                [float(v) for v in np.ravel(x[a.name])],
                float(ev.relevance),
                bool(ev.irrelevant_by_rule),
                nearest[0],
                nearest[1],
            )
        )
    return belief, out


def _constraint(state: KnowledgeState, t: TaskState) -> list[ConstraintDemonstration]:
    rows = [
        (demo_id, oid, f, r)
        for demo_id, (oid, _, f, r) in sorted(t.demos.items())
        if f is not None and r is not None
    ]
    total = sum(r for *_, r in rows) or 1.0
    return [
        ConstraintDemonstration(demo_id, state.objects[oid].name, f, r, r / total)
        for demo_id, oid, f, r in rows
    ]


class ExplainMixin(KnowledgeBaseAccess):
    """``explain``: the evidence behind an affordance answer and a plan."""

    def explain(
        self,
        obj: ObjectRecord | str | int,
        task: str,
        *,
        grasps: Any = None,
        plan: bool = True,
        k: int = 3,
        seed: int = 0,
    ) -> Explanation:
        """What the answer of ``kb.affords(obj, task)`` and the top grasps of a plan rest on.

        A read: nothing is written.

        Parameters
        ----------
        obj : ObjectRecord, str or int
        task : str
        grasps : GraspSet, optional
            Explain these grasps (from ``kb.plan(obj, task)``) instead of planning.
        plan : bool
            Plan ``k`` grasps (``kb.plan(obj, task, k=k, seed=seed)``) when ``grasps`` is not
            given and the task has a grasp demonstration; False explains the affordance and the
            constraint only.
        k, seed : int
            Of the plan.

        Raises
        ------
        UnknownObjectError, UnknownTaskError
            ``obj`` was never observed, or ``task`` never taught.
        """
        self._check_open()
        with self._reading() as state:
            oid = self._object_id(state, obj)
            t = self._task(state, task)
            belief, attributes = _attribute_reasons(self, state, t, oid)
            constraint = _constraint(state, t)
            mode = float(t.constraint.get().mode()) if constraint else None
            label = state.label(oid, t.name)
            taught = None if label is None else bool(t.demos[label][1])
            name = state.objects[oid].name
        notes: list[str] = []
        if not constraint:
            notes.append(f"{t.name} has no grasp demonstration yet, so no task constraint.")
        if grasps is None and plan and constraint:
            try:
                grasps = self.plan(oid, t.name, k=k, seed=seed)
            except GxprobError as exc:
                notes.append(f"No grasp could be planned: {exc}")
        reasons = [] if grasps is None else self._grasp_reasons(grasps, t.name)
        return Explanation(
            name,
            t.name,
            float(belief.probability),
            bool(belief.decision),
            bool(belief.rule_decision),
            taught,
            attributes,
            constraint,
            mode,
            reasons,
            notes,
        )

    def _grasp_reasons(self, grasps: Any, task: str) -> list[GraspReason]:
        """The prototype evidence of each grasp of a GraspSet."""
        rows = self.prototypes()
        demos = {d["id"]: d for d in self.demonstrations(current=False)}
        trials = self.trials(task=task)
        out = []
        for rank, (k, frac, score) in enumerate(
            zip(grasps.prototypes, grasps.fractions, grasps.scores, strict=True), start=1
        ):
            k = int(k)
            row = rows[k] if 0 <= k < len(rows) else {"origin": "?", "demonstrations": []}
            made = [
                {key: demos[i][key] for key in ("id", "task", "object", "fraction")}
                for i in row["demonstrations"]
                if i in demos
            ]
            tried = [
                {
                    "id": r["id"],
                    "object": prov.get("object", r.get("object_name")),
                    "success": bool(r.get("success")),
                    "stage": r.get("stage"),
                }
                for r, prov in ((r, (r.get("info") or {}).get("provenance") or {}) for r in trials)
                if prov.get("prototype") == k
            ]
            cell = row.get("success", {}).get(task)
            s = 0 if cell is None else int(cell["successes"])
            f = 0 if cell is None else int(cell["failures"])
            mean = 0.5 if cell is None else float(cell["mean"])
            out.append(
                GraspReason(
                    rank, k, float(frac), float(score), row["origin"], made, tried, s, f, mean
                )
            )
        return out
