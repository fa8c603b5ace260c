"""The simulated teacher of issue 14's active-learning experiments (tests/knowledge/
test_active_learning.py): a ground truth, one simulated Kinect view per object, pool / held-out
splits, and learning curves of ``affords`` for ``kb.suggest``'s order and for random orders.

A curve is the held-out accuracy after 0, 1, ... answers. ``Teacher.curve`` runs a knowledge base
(observe, teach, suggest, predict_affordance); ``Teacher.suggested_order`` the questions
``kb.suggest`` asks, in a knowledge base; ``Teacher.replay`` computes the curve of a *given*
order from the task models alone (:class:`~gxprob.models.relevance.RelevanceModel`, updated with
the pool objects' observed attributes as ``teach`` does), about 40 times faster, so that many
random orders over many splits fit in the suite. A test checks that both give the same curve.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

import gxprob as gx
from gxprob.knowledge.records import Demonstration
from gxprob.models.relevance import RelevanceModel, predict_batch

__all__ = [
    "GROUND_TRUTH",
    "WITH_SURFACE",
    "Teacher",
    "answers_to_reach",
    "answers_to_stay",
    "capture_clouds",
    "ground_truth",
    "over_splits",
]

ROOT = Path(__file__).resolve().parents[2]
GROUND_TRUTH = ROOT / "kb" / "paper2014" / "ground_truth.yaml"

#: The paper's attributes and the optional developability (gxprob.attributes.surface), which tells
#: the flat and singly curved surfaces of stocked goods from fruit and tools.
WITH_SURFACE = ["elongation", "roundness", "size", "developability"]


def ground_truth() -> tuple[list[str], dict[str, dict[str, bool]]]:
    """``(tasks, {object: {task: afforded}})`` of kb/paper2014/ground_truth.yaml."""
    doc = yaml.safe_load(GROUND_TRUTH.read_text())
    return doc["tasks"], {
        o: {t: bool(v[0]) for t, v in d.items()} for o, d in doc["objects"].items()
    }


def capture_clouds(ycb: Path) -> dict:
    """``{name: PointCloud}``: one simulated Kinect view of each ground-truth object, scene seed =
    the object's index in name order."""
    from gxprob import sim

    _, truth = ground_truth()
    pack = yaml.safe_load((ROOT / "kb" / "paper2014" / "pack.yaml").read_text())
    shapes = {o["name"]: o["shape"] for o in pack["objects"]}
    out = {}
    for i, name in enumerate(sorted(truth)):
        with sim.Scene(seed=i) as scene:
            if name in shapes:  # boxes turned 0.4 rad about z, so that two faces show
                s = shapes[name]
                yaw = [0, 0, math.sin(0.2), math.cos(0.2)] if s["kind"] == "box" else None
                body = sim.ObjectSpec.from_shape(s, orientation=yaw).add_to(scene)
            else:
                body = sim.ycb_object(ycb, name).add_to(scene)
            out[name] = scene.camera.capture(body)
    return out


_OBSERVED: dict[tuple[int, tuple[str, ...] | None], tuple[dict, dict, list]] = {}


def _observed(clouds: dict, attributes) -> tuple[dict, list]:
    """Each cloud's observed attributes and the attributes themselves, as a knowledge base
    measuring ``attributes`` gives them (observing is deterministic: computed once per set of
    clouds and attributes)."""
    key = (id(clouds), None if attributes is None else tuple(attributes))
    if key not in _OBSERVED or _OBSERVED[key][0] is not clouds:  # an id can be reused
        with gx.KnowledgeBase.open(":memory:", prototypes="empty", attributes=attributes) as ref:
            seen = {n: ref.observe(c, name=n).attributes for n, c in clouds.items()}
            _OBSERVED[key] = clouds, seen, list(ref._state.attributes)
    return _OBSERVED[key][1:]


class Teacher:
    """A simulated teacher over a pool and a held-out set: learning curves of ``affords``."""

    def __init__(self, clouds, tasks, truth, n_held_out=8, seed=0, attributes=None):
        names = sorted(truth)
        self.attributes = attributes
        perm = np.random.default_rng(seed).permutation(len(names))
        self.held_out = sorted(names[i] for i in perm[:n_held_out])
        self.pool = [names[i] for i in perm[n_held_out:]]
        self.clouds, self.tasks, self.truth = clouds, tasks, truth
        seen, self._models = _observed(clouds, attributes)
        self.x = {n: seen[n] for n in self.held_out}
        self._pool_x = {n: seen[n] for n in self.pool}
        self._held_x = {
            a.name: np.array([np.atleast_1d(seen[n][a.name]) for n in self.held_out])
            for a in self._models
        }
        self._held_y = {t: np.array([truth[n][t] for n in self.held_out]) for t in tasks}
        # every order starts with the same answers: the first pool object for every task
        self.first = [(self.pool[0], t) for t in tasks]
        self.rest = [(o, t) for o in self.pool[1:] for t in tasks]

    def accuracy(self, kb) -> float:
        known = set(kb.tasks())
        hits = [
            (kb.predict_affordance(self.x[n], t).decision if t in known else False)
            == self.truth[n][t]
            for n in self.held_out
            for t in self.tasks
        ]
        return float(np.mean(hits))

    def _run(self, order, measure: bool) -> tuple[list[tuple[str, str]], np.ndarray]:
        """Teach a knowledge base the first answers, then ``order`` (``None``: the label question
        ``kb.suggest`` ranks first, each time), every answer from the ground truth: the
        questions after the first answers, and the accuracies when ``measure``."""
        asked, out = [], []
        with gx.KnowledgeBase.open(
            ":memory:", prototypes="empty", attributes=self.attributes
        ) as kb:
            for n in self.pool:
                kb.observe(self.clouds[n], name=n)
            if measure:
                out.append(self.accuracy(kb))
            for i in range(len(self.first) + len(self.rest)):
                if i < len(self.first):
                    o, t = self.first[i]
                elif order is None:
                    s = kb.suggest(k=1, kinds="label")[0]
                    o, t = s.object, s.task
                else:
                    o, t = order[i - len(self.first)]
                if i >= len(self.first):
                    asked.append((o, t))
                kb.teach(Demonstration(task=t, object=o, afforded=self.truth[o][t]))
                if measure:
                    out.append(self.accuracy(kb))
        return asked, np.array(out)

    def curve(self, order=None) -> np.ndarray:
        """Accuracy after 0, 1, ... answers; ``order=None`` asks ``kb.suggest``'s label questions."""
        return self._run(order, measure=True)[1]

    def suggested_order(self) -> list[tuple[str, str]]:
        """The questions ``kb.suggest`` asks after the first answers, in order (:meth:`curve`
        without the accuracies, which :meth:`replay` gives)."""
        return self._run(None, measure=False)[0]

    def replay(self, order) -> np.ndarray:
        """:meth:`curve` of a given order from the task models alone (module docstring)."""
        models: dict[str, RelevanceModel] = {}

        def accuracy() -> float:
            hits = [
                (
                    predict_batch(models[t], self._held_x)[0] > 0.5
                    if t in models
                    else np.zeros(len(self.held_out), dtype=bool)
                )
                == self._held_y[t]
                for t in self.tasks
            ]
            return float(np.mean(np.concatenate(hits)))

        out = [accuracy()]
        for o, t in [*self.first, *order]:
            models.setdefault(t, RelevanceModel(self._models)).update(
                self._pool_x[o], self.truth[o][t]
            )
            out.append(accuracy())
        return np.array(out)

    def random_orders(self, n: int = 10) -> list[list[tuple[str, str]]]:
        """``n`` random orders of the pool's other answers (seeds 100, 101, ...)."""
        return [
            [self.rest[i] for i in np.random.default_rng(100 + s).permutation(len(self.rest))]
            for s in range(n)
        ]


def answers_to_stay(curve: np.ndarray, level: float) -> int:
    """Answers after which the curve stays at or above ``level``."""
    below = np.flatnonzero(curve < level - 1e-9)
    return 0 if below.size == 0 else int(below[-1] + 1)


def answers_to_reach(curve: np.ndarray, level: float) -> int:
    """Answers after which the curve first reaches ``level`` (its length if it never does)."""
    above = np.flatnonzero(curve >= level - 1e-9)
    return int(above[0]) if above.size else len(curve)


def over_splits(clouds, tasks, truth, splits, attributes=None, n_orderings: int = 10) -> dict:
    """``suggest`` against random orders over several splits: the splits whose random orders'
    final accuracy beats the no-answer baseline (else there is nothing to reach) count.

    Returns
    -------
    dict
        ``splits`` (how many counted), ``averaged`` (answers to stay at or above the final
        accuracy, of suggest's curve and of the random orders' mean curve, each averaged over the
        splits), ``reached`` (the answers after which those averaged curves first reach it),
        ``summed`` (per split, summed: suggest, the random orders' mean curve, the mean
        of the orderings' own answers), ``final``, ``baseline`` and the averaged curves.
    """
    suggested, randoms, rows = [], [], []
    for seed in splits:
        teacher = Teacher(clouds, tasks, truth, seed=seed, attributes=attributes)
        curves = np.array([teacher.replay(o) for o in teacher.random_orders(n_orderings)])
        final = float(curves[:, -1].mean())
        if not final > curves[0, 0] + 1e-9:
            continue
        s = teacher.replay(teacher.suggested_order())  # = teacher.curve(), faster (a test)
        suggested.append(s)
        randoms.append(curves.mean(0))
        rows.append(
            (
                answers_to_stay(s, final),
                answers_to_stay(curves.mean(0), final),
                float(np.mean([answers_to_stay(c, final) for c in curves])),
            )
        )
    mean_s, mean_r = np.mean(suggested, 0), np.mean(randoms, 0)
    final = float(mean_r[-1])
    return {
        "splits": len(rows),
        "averaged": (answers_to_stay(mean_s, final), answers_to_stay(mean_r, final)),
        "reached": (answers_to_reach(mean_s, final), answers_to_reach(mean_r, final)),
        "summed": [float(v) for v in np.array(rows).sum(0)],
        "final": final,
        "baseline": float(mean_r[0]),
        "suggest_curve": mean_s,
        "random_curve": mean_r,
    }
