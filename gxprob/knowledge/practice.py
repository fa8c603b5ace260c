"""Practice: the knowledge base plans, tries and records on its own, and learns how to grasp an
object for a task (issue 14). A mixin of :class:`~gxprob.knowledge.base.KnowledgeBase`.

Each practice trial places the object's simulated counterpart (``kb.simulated(obj)``) at a yaw of
its own seed, captures a view with the simulated camera and observes it (the knowledge base sees the
object again), plans with ``explore=True`` (a Thompson draw from the success posteriors ranks the
candidates, so an uncertain grasp gets tried), runs the trial in PyBullet and records it. With
``workers > 1`` the trials go in batches of ``workers``: every plan of a batch is drawn from the
same posterior, the batch runs on a process pool (or Ray), and its outcomes are recorded in order
before the next batch is planned (batched Thompson sampling).

Practice is the one query of the knowledge base that needs the simulator; it imports
:mod:`gxprob.sim` when called (``tests/test_architecture.py`` names it beside the campaigns).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gxprob.errors import ValidationError
from gxprob.knowledge.access import KnowledgeBaseAccess
from gxprob.knowledge.records import ObjectRecord

__all__ = ["PracticeMixin", "PracticeResult", "placement", "top_plan_outcomes"]


@dataclass(frozen=True)
class PracticeResult:
    """The learning curve of a practice run.

    Attributes
    ----------
    object, task : str
    trials : tuple of dict
        Per trial: ``index``, ``seed``, ``success``, ``stage``, ``prototype``, ``fraction``,
        ``trial_id`` (the recorded trial), ``yaw`` (rad).
    """

    object: str
    task: str
    trials: tuple[dict[str, Any], ...] = field(default_factory=tuple)

    @property
    def successes(self) -> np.ndarray:
        """``(N,)`` bool outcome of each trial, in order."""
        return np.array([t["success"] for t in self.trials], dtype=bool)

    @property
    def curve(self) -> np.ndarray:
        """``(N,)`` running success rate after each trial."""
        s = self.successes.astype(np.float64)
        return np.cumsum(s) / np.arange(1, len(s) + 1) if len(s) else s

    def plot(self, path: str | Path | None = None, window: int = 5) -> Any:
        """A figure of the outcomes, the running rate and a moving average over ``window``
        trials; saved as PNG when ``path`` is given. Returns the matplotlib Figure."""
        from matplotlib.figure import Figure

        s = self.successes.astype(np.float64)
        x = np.arange(1, len(s) + 1)
        fig = Figure(figsize=(6.0, 3.2))
        ax = fig.subplots()
        ax.plot(x, s, "o", alpha=0.4, label="trial outcome")
        ax.plot(x, self.curve, "-", label="running rate")
        if len(s) >= window:
            moving = np.convolve(s, np.ones(window) / window, mode="valid")
            ax.plot(x[window - 1 :], moving, "--", label=f"last {window} trials")
        ax.set(xlabel="practice trial", ylabel="success", ylim=(-0.05, 1.05))
        ax.set_title(f"practice: {self.object}, {self.task}")
        ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        if path is not None:
            fig.savefig(str(path), dpi=120)
        return fig


def placement(spec: Any, seed: int) -> Any:
    """``spec`` (an ``ObjectSpec``) turned about the vertical by a yaw drawn from ``seed``; the
    yaw (rad) is returned with it. The spec's own orientation is kept below the turn."""
    from scipy.spatial.transform import Rotation

    yaw = float(np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi))
    base = Rotation.from_quat(spec.orientation or (0.0, 0.0, 0.0, 1.0))
    q = (Rotation.from_euler("z", yaw) * base).as_quat()
    return dataclasses.replace(spec, orientation=tuple(float(v) for v in q)), yaw


def top_plan_outcomes(kb: Any, obj: str, spec: Any, task: str, seeds: Any) -> list[bool]:
    """How the top plan does on fresh placements: per seed of ``seeds``, ``spec`` (an
    ``ObjectSpec``) is placed at that seed's yaw (:func:`placement`), seen by the simulated
    camera and observed as ``obj``, planned for (``kb.plan(obj, task, k=1, seed=seed)``) and
    tried in PyBullet. A view with no feasible plan counts as a failure. The measurement of
    practice's learning curve on views it did not practise on (issue 14).

    Returns
    -------
    list of bool
        One outcome per seed, in order.
    """
    from gxprob import sim
    from gxprob.sim.tasks import needs_shelf

    out = []
    for s in seeds:
        placed, _ = placement(spec, int(s))
        with sim.Scene(seed=int(s), shelf=needs_shelf(task)) as scene:
            record = kb.observe(scene.camera.capture(placed.add_to(scene)), name=obj)
            try:
                plans = kb.plan(record, task, k=1, seed=int(s))
            except ValidationError:
                out.append(False)
                continue
            out.append(bool(scene.trial(plans[0], task=task).success))
    return out


class PracticeMixin(KnowledgeBaseAccess):
    """``practice``: plan with exploration, try in PyBullet, record; repeat."""

    def practice(
        self,
        obj: ObjectRecord | str | int,
        task: str,
        trials: int = 20,
        *,
        workers: int = 1,
        seed: int = 0,
        backend: str = "process",
        proposals: int = 1024,
        progress: Callable[[int, int], None] | None = None,
    ) -> PracticeResult:
        """Practise grasping ``obj`` for ``task`` on its simulated counterpart.

        Parameters
        ----------
        obj : ObjectRecord, name or id
            An observed object with a simulated counterpart (``kb.observe(..., simulated=spec)``
            or ``kb.set_simulated``).
        task : str
            A task with a demonstrated grasp.
        trials : int
            Practice trials (at least 1).
        workers : int
            Trials run at once (batched Thompson sampling); 1 runs them in this process.
        seed : int
            Seed of the placements, views, plans and execution noise (trial ``i`` uses
            ``seed * 100003 + i``).
        backend : {"process", "ray"}
            Where batches of ``workers > 1`` trials run.
        proposals : int
            Planner budget of each trial.
        progress : callable, optional
            Called as ``progress(done, trials)`` after every recorded trial.

        Returns
        -------
        PracticeResult

        Raises
        ------
        ValidationError
            ``trials`` or ``workers`` not a positive integer, or no simulated counterpart.
        """
        from gxprob import sim
        from gxprob.sim.tasks import needs_shelf

        self._check_open()
        for name, value in (("trials", trials), ("workers", workers)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValidationError(f"practice needs {name} as a positive integer, got {value!r}")
        record = self.object(obj)
        self.task_constraint(task)  # UnknownTaskError before anything is written
        spec = self.simulated(record)
        if spec is None:
            raise ValidationError(
                f"object {record.name!r} has no simulated counterpart to practise on; give it one "
                "with kb.set_simulated(obj, gxprob.sim.ObjectSpec...) or observe it with simulated="
            )
        base = sim.ObjectSpec.from_dict(spec)
        scene = sim.SceneSpec(shelf=needs_shelf(task), gripper=self._gripper)
        done: list[dict[str, Any]] = []
        for start in range(0, int(trials), int(workers)):
            batch = range(start, min(int(trials), start + int(workers)))
            jobs, rows = self._practice_batch(
                sim, record, task, base, scene, batch, seed, proposals
            )
            planned = [row for row in rows if row["stage"] is None]
            mode = "local" if len(jobs) <= 1 else backend
            results = sim.run_trials(jobs, mode, workers=max(1, len(jobs)), progress=False)
            for row, result in zip(planned, results, strict=True):
                row.update(
                    success=bool(result.success),
                    stage=result.stage,
                    trial_id=self.record_trial(result),
                )
            for row in rows:
                done.append(row)
                if progress is not None:
                    progress(len(done), int(trials))
        return PracticeResult(record.name, task, tuple(done))

    def _practice_batch(
        self,
        sim: Any,
        record: ObjectRecord,
        task: str,
        base: Any,
        scene: Any,
        batch: range,
        seed: int,
        proposals: int,
    ) -> tuple[list[Any], list[dict[str, Any]]]:
        """Observe, plan (exploring) and make the trial job of each trial of ``batch``; a trial
        whose view gets no plan is a failure at stage ``"planning"``, with no job."""
        jobs, rows = [], []
        for i in batch:
            t_seed = int(seed) * 100003 + i
            placed, yaw = placement(base, t_seed)
            with sim.Scene(seed=t_seed, shelf=scene.shelf, gripper=self._gripper) as live:
                cloud = live.camera.capture(placed.add_to(live))
            self.observe(cloud, name=record.name)
            row: dict[str, Any] = {"index": i, "seed": t_seed, "yaw": yaw, "stage": None}
            try:
                plans = self.plan(
                    record.name, task, k=1, seed=t_seed, proposals=proposals, explore=True
                )
            except ValidationError as exc:  # no feasible grasp on this view
                row.update(
                    success=False,
                    stage="planning",
                    prototype=None,
                    fraction=None,
                    trial_id=None,
                    error=str(exc),
                )
                rows.append(row)
                continue
            jobs.append(sim.TrialJob(placed, plans[0], task, seed=t_seed, scene=scene))
            row.update(prototype=int(plans.prototypes[0]), fraction=float(plans.fractions[0]))
            rows.append(row)
        return jobs, rows
