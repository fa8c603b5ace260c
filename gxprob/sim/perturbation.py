"""Robustness sweeps (the graspability paper, sec. 3): perturb a grasp along +- three axes and try every step.

The grasp moves along each of three axes m (by default its own x, y, z), outwards and inwards, in
``S`` steps of ``step`` metres; a trial per step (or ``repeats`` seeded trials) estimates
``p(g | s_j, m_i)``, and eq. (1-4) of the graspability paper marginalise the steps with the uniform
``p(s_j | m_i) = 1 / S``::

    p(g | m_i) = sum_j p(g | s_j, m_i) p(s_j | m_i) = (1 / S) sum_j p(g | s_j, m_i)

The paper thresholds an ellipse-area difference to get ``p(g | s_j, m_i)`` (eq. 5); here the trial
outcome itself is the evidence, which is what the robustness posteriors of the decomposition learn from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ShapeError, ValidationError
from gxprob.grasp import Grasp, as_grasp
from gxprob.sim.config import GraspNoise
from gxprob.sim.result import TrialResult

if TYPE_CHECKING:
    from gxprob.sim.campaign import TrialJob
    from gxprob.sim.scene import Scene

__all__ = [
    "DIRECTIONS",
    "SweepResult",
    "direction_probability",
    "sweep",
    "sweep_jobs",
    "sweep_poses",
]

DIRECTIONS = ("+x", "-x", "+y", "-y", "+z", "-z")
"""Direction labels: + and - along axis 0, 1 and 2 (rows of ``axes``; by default the grasp's x, y, z)."""


def _axes(grasp: Grasp, axes: ArrayLike | None) -> NDArray[np.float64]:
    if axes is None:
        return grasp.pose[:3, :3].T.copy()  # rows: the grasp's x, y, z in the world
    A = np.asarray(axes, dtype=np.float64)
    if A.shape != (3, 3):
        raise ShapeError(
            f"axes must be three world directions as rows (3, 3), actual shape = {A.shape}"
        )
    norm = np.linalg.norm(A, axis=1, keepdims=True)
    if not np.all(np.isfinite(A)) or np.any(norm < 1e-9):
        raise ValidationError("sweep axes must be finite non-zero vectors")
    return A / norm


def _check_steps(step: float, steps: int) -> tuple[float, int]:
    if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 1:
        raise ValidationError(f"steps (S) must be a positive integer, got {steps!r}")
    step = float(step)
    if not np.isfinite(step) or step <= 0.0:
        raise ValidationError(f"step must be a positive distance in metres, got {step!r}")
    return step, int(steps)


def sweep_poses(
    grasp: Grasp | ArrayLike, axes: ArrayLike | None = None, step: float = 0.005, steps: int = 5
) -> NDArray[np.float64]:
    """Perturbed grasp poses ``(6, S, 4, 4)``: direction ``2 i`` moves by ``+ (j + 1) step`` along axis
    ``i``, direction ``2 i + 1`` by ``- (j + 1) step`` (rotation unchanged)."""
    g = as_grasp(grasp)
    step, steps = _check_steps(step, steps)
    A = _axes(g, axes)
    signs = np.array([1.0, -1.0])
    dirs = (A[:, None, :] * signs[None, :, None]).reshape(6, 3)  # (6, 3)
    dist = step * np.arange(1, steps + 1, dtype=np.float64)  # (S,)
    poses = np.broadcast_to(g.pose, (6, steps, 4, 4)).copy()
    poses[:, :, :3, 3] += dirs[:, None, :] * dist[None, :, None]
    return poses


def direction_probability(p_step: ArrayLike) -> NDArray[np.float64]:
    """Eq. (4) of the graspability paper: ``p(g | m_i) = sum_j p(g | s_j, m_i) / S`` for ``p_step`` (6, S)."""
    p = np.asarray(p_step, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] == 0:
        raise ShapeError(
            f"expected per-step probabilities of shape (directions, S), actual shape = {p.shape}"
        )
    return p.mean(axis=1)


@dataclass(frozen=True)
class SweepResult:
    """Outcome of a robustness sweep.

    Attributes
    ----------
    axes : (3, 3) float64
        World directions swept (rows).
    step : float
        Step size (m).
    offsets : (S,) float64
        Distance of each step from the grasp (m).
    p_step : (6, S) float64
        ``p(g | s_j, m_i)``: success fraction of the trials at each step, directions as :data:`DIRECTIONS`.
    results : tuple of TrialResult
        Every trial, direction-major, then step, then repeat.
    """

    axes: NDArray[np.float64]
    step: float
    offsets: NDArray[np.float64]
    p_step: NDArray[np.float64]
    results: tuple[TrialResult, ...]

    @property
    def p_direction(self) -> NDArray[np.float64]:
        """(6,) ``p(g | m_i)`` by eq. (4)."""
        return direction_probability(self.p_step)

    @property
    def success(self) -> NDArray[np.bool_]:
        """(6, S) whether the majority of each step's trials succeeded."""
        return self.p_step > 0.5

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (trials as :meth:`TrialResult.to_dict`)."""
        return {
            "directions": list(DIRECTIONS),
            "axes": self.axes.tolist(),
            "step": self.step,
            "offsets": self.offsets.tolist(),
            "p_step": self.p_step.tolist(),
            "p_direction": self.p_direction.tolist(),
            "results": [r.to_dict() for r in self.results],
        }

    @classmethod
    def from_results(
        cls, results: list[TrialResult], axes: ArrayLike, step: float, steps: int, repeats: int = 1
    ) -> SweepResult:
        """Assemble a sweep from the trials of :func:`sweep_jobs` (in their order)."""
        step, steps = _check_steps(step, steps)
        if len(results) != 6 * steps * repeats:
            raise ValidationError(
                f"a sweep of 6 directions x {steps} steps x {repeats} repeats needs {6 * steps * repeats} "
                f"results, got {len(results)}"
            )
        ok = np.array([r.success for r in results], dtype=np.float64).reshape(6, steps, repeats)
        offsets = step * np.arange(1, steps + 1, dtype=np.float64)
        return cls(
            np.asarray(axes, dtype=np.float64), step, offsets, ok.mean(axis=2), tuple(results)
        )


def sweep(
    scene: Scene,
    grasp: Grasp | ArrayLike,
    *,
    axes: ArrayLike | None = None,
    step: float = 0.005,
    steps: int = 5,
    repeats: int = 1,
    task: str | None = None,
    target: str | int | None = None,
    seed: int | None = None,
    noise: GraspNoise | None = None,
) -> SweepResult:
    """Sweep a grasp in one scene, trial after trial (for parallel sweeps see :func:`sweep_jobs`).

    Parameters
    ----------
    scene : Scene
    grasp : Grasp or (4, 4) array_like
    axes : (3, 3) array_like, optional
        World directions to move along (rows); the grasp's own x, y, z by default (for the graspability paper,
        the ellipse's principal axes and their normal).
    step : float
        Step size (m).
    steps : int
        Number of steps S per direction.
    repeats : int
        Seeded trials per step (useful with ``noise``); trial ``k`` uses seed ``seed + k``.
    task, target, noise : as :meth:`Scene.trial <gxprob.sim.scene.Scene.trial>`
    seed : int, optional
        First seed; the scene's seed by default.

    Returns
    -------
    SweepResult
    """
    g = as_grasp(grasp)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValidationError(f"repeats must be a positive integer, got {repeats!r}")
    poses = sweep_poses(g, axes, step, steps)
    seed = scene.seed if seed is None else int(seed)
    results = []
    k = 0
    for pose in poses.reshape(-1, 4, 4):
        for _ in range(repeats):
            trial = Grasp(pose, width=g.width, info=dict(g.info))
            results.append(scene.trial(trial, task, target=target, seed=seed + k, noise=noise))
            k += 1
    return SweepResult.from_results(results, _axes(g, axes), step, steps, repeats)


def sweep_jobs(
    job: TrialJob,
    *,
    axes: ArrayLike | None = None,
    step: float = 0.005,
    steps: int = 5,
    repeats: int = 1,
) -> list[TrialJob]:
    """The trials of a sweep around ``job``'s grasp as campaign jobs, in :meth:`SweepResult.from_results` order.

    Run them with :func:`gxprob.sim.campaign.run_trials` and assemble the sweep with
    ``SweepResult.from_results(results, axes, step, steps, repeats)``.
    """
    from dataclasses import replace

    g = as_grasp(job.grasp)
    poses = sweep_poses(g, axes, step, steps)
    jobs = []
    k = 0
    for pose in poses.reshape(-1, 4, 4):
        for _ in range(repeats):
            jobs.append(replace(job, grasp=Grasp(pose, width=g.width), seed=job.seed + k))
            k += 1
    return jobs
