"""The paper's Table 2 in simulation (the graspability paper, sec. 5): decompose held-out objects and grasp them.

For each test object (by default :func:`holdout_objects`: the primitives of
:func:`~.objects.holdout_primitives` and the YCB objects of :data:`~.objects.TEST_YCB`, standing
upright at seeded yaws): Kinect-like views from the camera rig the model was trained with
(``model.info["camera_pairs"]`` pairs of opposite cameras, :func:`~.objects.capture_views`),
:func:`~gxprob.decomposition.decompose.decompose` with the support height known (as table
segmentation gives it) and the scene's hand, and a lift-and-hold trial of the best region's grasp
with execution noise (3 mm, 5 degrees).

- planning success: a region and a pose were found;
- grasp-ellipse success: the fingers closed on the object from both sides (the trial got past the
  collision, approach and close stages);
- overall: the object was lifted and held.

Each is a fraction of all test objects; the paper, on a real robot, reports :data:`PAPER_TABLE2`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gxprob.decomposition.campaign.objects import (
    TEST_YCB,
    TRAIN_YCB,
    capture_views,
    holdout_primitives,
)
from gxprob.decomposition.decompose import decompose
from gxprob.decomposition.model import DecompositionModel
from gxprob.errors import ValidationError

__all__ = [
    "PAPER_TABLE2",
    "PAST_CLOSING",
    "RATES",
    "Table2",
    "Table2Row",
    "evaluate_object",
    "holdout_objects",
    "table2",
]

logger = logging.getLogger(__name__)

RATES = ("planned", "ellipse", "overall")
"""The three columns of Table 2: planning, grasp-ellipse and overall success."""
PAPER_TABLE2 = {"planned": 0.89, "ellipse": 0.78, "overall": 0.57}
"""Table 2 of the paper (19 novel objects, real robot, two Kinects facing each other)."""
PAST_CLOSING = ("lift", "hold", "done")
"""Trial stages reached only after the fingers closed on the object."""


@dataclass(frozen=True)
class Table2Row:
    """One test object of Table 2.

    Attributes
    ----------
    object : str
        The object's name.
    planned, ellipse, overall : bool
        Planning, grasp-ellipse and overall success.
    stage : str
        ``"planning"`` when no grasp was planned, else the stage the trial ended in.
    reason : str
        Why the decomposition is empty (``""`` when it is not).
    probability : float
        ``p(g | c)`` of the best region (NaN when none).
    """

    object: str
    planned: bool
    ellipse: bool
    overall: bool
    stage: str
    reason: str = ""
    probability: float = math.nan


@dataclass(frozen=True)
class Table2:
    """Table 2 of a model on a set of test objects.

    Attributes
    ----------
    rows : tuple of Table2Row
        One per test object, in the order given.
    camera_pairs : int
        Pairs of opposite cameras of the views.
    """

    rows: tuple[Table2Row, ...]
    camera_pairs: int

    def rates(self, prefix: str = "") -> dict[str, float]:
        """The three success rates (fractions in [0, 1]) over the objects whose name starts with
        ``prefix`` (all by default)."""
        rows = [r for r in self.rows if r.object.startswith(prefix)]
        if not rows:
            raise ValidationError(f"no test object's name starts with {prefix!r}")
        return {k: float(np.mean([getattr(r, k) for r in rows])) for k in RATES}

    @property
    def failures(self) -> list[Table2Row]:
        """The rows that were not lifted and held."""
        return [r for r in self.rows if not r.overall]

    def table(self) -> str:
        """A fixed-width text table, one line per object."""
        head = f"{'object':22s} {'planned':8s} {'ellipse':8s} {'overall':8s} stage"
        lines = [
            f"{r.object:22s} {r.planned!s:8s} {r.ellipse!s:8s} {r.overall!s:8s} {r.stage}"
            for r in self.rows
        ]
        return "\n".join([head, *lines])


def holdout_objects(ycb_dir: str | Path | None = None, seed: int = 2) -> list[Any]:
    """The test objects of Table 2 as :class:`~gxprob.sim.jobs.ObjectSpec`: the primitives of
    :func:`~.objects.holdout_primitives`, then, when ``ycb_dir`` is a folder, the YCB objects of
    :data:`~.objects.TEST_YCB` upright at yaws drawn from ``seed``. None of them is a training
    object."""
    from gxprob.sim.ycb import ycb_object

    specs = list(holdout_primitives())
    if ycb_dir is not None and Path(ycb_dir).is_dir():
        rng = np.random.default_rng(seed)
        for name in TEST_YCB:
            a = float(rng.uniform(0.0, 2.0 * math.pi))
            specs.append(ycb_object(ycb_dir, name, (0.0, 0.0, math.sin(a / 2), math.cos(a / 2))))
    return specs


def evaluate_object(
    spec: Any, model: DecompositionModel, *, pairs: int, noise: Any, seed: int
) -> Table2Row:
    """Capture, decompose and grasp one object (:class:`~gxprob.sim.jobs.ObjectSpec`); ``seed``
    seeds the camera noise and the trial's execution noise."""
    from gxprob.sim.jobs import SceneSpec

    scene_spec = SceneSpec()
    scene = scene_spec.build()
    try:
        body = spec.add_to(scene)
        cloud = capture_views(scene, body, seed=seed, pairs=pairs)
        d = decompose(cloud, model, gripper=scene_spec.gripper, support_height=scene.support_height)
        name = spec.name or "object"
        if d.is_empty:
            return Table2Row(name, False, False, False, "planning", reason=d.reason)
        r = scene.trial(d.grasp, target=body, seed=seed, noise=noise)
        return Table2Row(
            name, True, r.stage in PAST_CLOSING, bool(r.success), r.stage,
            probability=float(d.best.probability),
        )  # fmt: skip
    finally:
        scene.close()


def table2(
    objects: Sequence[Any],
    model: DecompositionModel | None = None,
    *,
    pairs: int | None = None,
    noise: Any = "default",
    seed: int = 100,
    select: Sequence[int] | None = None,
) -> Table2:
    """Table 2 of ``model`` (the shipped one by default) on ``objects``.

    Parameters
    ----------
    objects : sequence of ObjectSpec
        Test objects (e.g. :func:`holdout_objects`); none may be one the model was trained on.
    model : DecompositionModel, optional
    pairs : int, optional
        Pairs of opposite cameras; by default the rig the model was trained with
        (``model.info["camera_pairs"]``, 1 for a model that does not record it).
    noise : GraspNoise, None or "default"
        Execution noise of the trials; ``"default"`` is ``GraspNoise()`` (3 mm, 5 degrees).
    seed : int
        Object ``k`` uses ``seed + k`` for its views and its trial.
    select : sequence of int, optional
        Indices into ``objects`` of the objects to evaluate, each with its seed ``seed + k`` (so
        their rows are those of the whole table); all by default.

    Returns
    -------
    Table2

    Raises
    ------
    ValidationError
        No objects, an object the model was trained on (by name), or ``select`` out of range.
    """
    from gxprob.sim.config import GraspNoise

    if model is None:
        model = DecompositionModel.default()
    if not isinstance(model, DecompositionModel):
        raise ValidationError(f"model must be a DecompositionModel, got {type(model).__name__}")
    specs = list(objects)
    if not specs:
        raise ValidationError("table2 needs at least one test object (e.g. holdout_objects())")
    seen = {s.name for s in specs} & (set(model.info.get("objects", ())) | set(TRAIN_YCB))
    if seen:
        raise ValidationError(
            f"{sorted(seen)} are training objects of the model: Table 2 is on novel objects only; "
            "evaluate on holdout_objects()"
        )
    index = list(range(len(specs))) if select is None else [int(k) for k in select]
    if not index or not all(0 <= k < len(specs) for k in index):
        raise ValidationError(
            f"select must hold indices in [0, {len(specs)}) of the objects, got {select!r}"
        )
    if pairs is None:
        pairs = int(model.info.get("camera_pairs", 1))
    if isinstance(noise, str) and noise == "default":
        noise = GraspNoise()
    rows = tuple(
        evaluate_object(specs[k], model, pairs=pairs, noise=noise, seed=seed + k) for k in index
    )
    result = Table2(rows, camera_pairs=pairs)
    logger.info("Table 2 on %d objects, %d camera pairs: %s", len(rows), pairs, result.rates())
    return result
