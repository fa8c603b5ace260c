"""Grasp success from trial outcomes: a Beta-Bernoulli posterior per (prototype, task) and a memory
of the poses tried on each object, the evidence that closes the learning loop (Hjelm et al. 2014 plans
with ``f1 f2``; this adds ``P(success | prototype, task, nearby outcomes)``).

Generative model, per prototype ``i`` and task ``t``, and trial ``k`` of a grasp of prototype
``i_k`` for task ``t_k`` on object ``o_k`` at pose features ``x_k``::

    theta_it ~ Beta(alpha0, beta0)                            the cell's success rate
    y_k ~ Bernoulli(theta_{i_k t_k})                          the trial's outcome

The cell posterior ``Beta(alpha0 + s_it, beta0 + f_it)`` depends on the trials only through their
counts (:meth:`GraspSuccess.update` in O(1), :meth:`~GraspSuccess.remove` exact, any order).

The memory: a grasp near one that failed on the same object for the same task should not be planned
again unchanged. The predictive success of a candidate at features ``x`` adds the outcomes of the
object's earlier trials of the task, each weighted by a kernel ``k(x, x_j)`` in ``[0, 1]``, as
pseudo-counts (a kernel-regression Beta, as in the Beta-process bandits of the grasp-learning
literature)::

    P(y = 1 | x) = (a_it + sum_j k(x, x_j) y_j) / (a_it + b_it + sum_j k(x, x_j))

The features (:func:`pose_features`) are the grasp's pose relative to the object's main axis and
section: height along the axis (m), distance of the grasp centre from the axis (m), the angle
of the approach to the axis and of the closing axis to it (rad, folded by the hand's half-turn
symmetry), the azimuth of the approach about the axis, and the angle of the closing axis to the
object's shortest axis (across a box's thin or wide faces). The azimuth of a flat section (a box:
shortest extent under :data:`ROUND_SECTION` times the second) is the approach's angle to the
section's second axis, folded by the section's mirror symmetries to ``[0, pi / 2]`` (onto the wide
faces or the narrow ones); that of a round section, which has no faces to tell, is measured from
the sensor's side (the seen surface against the side the completion guesses). None of them
changes when the object turns on its support, the way the placements of an object resting on a
table differ, so the memory carries over to new views of the object.

A trial's row also keeps the grasp's pose in the object frame (:func:`local_pose`) and its
prototype: the poses that succeeded on an object are where the planner looks again on its next
view (:meth:`GraspSuccess.successes`, mapped by :func:`frame_symmetries`). The kernel is Gaussian with bandwidths :data:`POSITION_BANDWIDTH` (1 cm),
:data:`ANGLE_BANDWIDTH` (0.25 rad) and :data:`AZIMUTH_BANDWIDTH` (0.35 rad).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob._validate import positive_number
from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry.frame import ObjectFrame
from gxprob.models.base import FloatArray, StreamingPosterior

__all__ = [
    "ANGLE_BANDWIDTH",
    "AZIMUTH_BANDWIDTH",
    "N_FEATURES",
    "POSITION_BANDWIDTH",
    "ROUND_SECTION",
    "GraspSuccess",
    "frame_symmetries",
    "local_pose",
    "pose_features",
    "pose_kernel",
]

POSITION_BANDWIDTH = 0.01
"""Bandwidth (m) of the memory kernel along the axis and across it."""
ANGLE_BANDWIDTH = 0.25
"""Bandwidth (rad) of the memory kernel on the approach and closing angles."""

AZIMUTH_BANDWIDTH = 0.35
"""Bandwidth (rad) of the memory kernel on the approach's azimuth and the closing axis's face."""

ROUND_SECTION = 0.8
"""Ratio of the shortest extent to the second at or above which a section counts as round."""

N_FEATURES = 6
_LOCAL = 7  # a local pose: position (3) and xyzw quaternion (4)
_SCALES = np.array([POSITION_BANDWIDTH] * 2 + [ANGLE_BANDWIDTH] * 2 + [AZIMUTH_BANDWIDTH] * 2)


def pose_features(
    frame: ObjectFrame, poses: ArrayLike, viewpoint: ArrayLike | None = None
) -> FloatArray:
    """``(M, 6)`` features of grasp poses ``(M, 4, 4)`` (or one ``(4, 4)``) relative to the object
    (module docstring).

    Columns: height along the main axis from the centroid (m); distance of the grasp centre from
    the axis (m); angle between the approach and the axis, in ``[0, pi]``; angle between the
    closing axis and the axis, in ``[0, pi / 2]`` (the hand's half turn flips the closing axis);
    azimuth of the approach about the axis: for a flat section its angle to the frame's second
    axis, in ``[0, pi / 2]``, for a round one (:data:`ROUND_SECTION`) its angle from the direction
    of the sensor (``viewpoint``, or the frame's second axis without one), in ``[0, pi]`` (0: the
    hand comes from the seen side); angle between the closing axis and the frame's third
    (shortest) axis, in ``[0, pi / 2]``.
    """
    T = np.asarray(poses, dtype=np.float64)
    T = T[None] if T.ndim == 2 else T
    if T.ndim != 3 or T.shape[1:] != (4, 4) or not np.all(np.isfinite(T)):
        raise ShapeError(f"expected finite poses of shape (M, 4, 4), actual shape = {T.shape}")
    axis = frame.main_axis
    d = T[:, :3, 3] - frame.centroid
    h = d @ axis
    r = np.linalg.norm(d - h[:, None] * axis, axis=1)
    a, x = T[:, :3, 2], T[:, :3, 0]
    approach = np.arccos(np.clip(a @ axis, -1.0, 1.0))
    closing = np.arccos(np.clip(np.abs(x @ axis), 0.0, 1.0))
    across = a - (a @ axis)[:, None] * axis  # the approach's part across the axis, towards it
    norm = np.linalg.norm(across, axis=1)
    round_ = float(frame.extents[2]) >= ROUND_SECTION * float(frame.extents[1])
    if round_:
        ref = (
            frame.axes[:, 1] if viewpoint is None else np.asarray(viewpoint, float) - frame.centroid
        )
        ref = ref - (ref @ axis) * axis
        if float(np.linalg.norm(ref)) < 1e-9:  # a sensor on the axis: the frame's second axis
            ref = frame.axes[:, 1]
        cos = -across @ (ref / float(np.linalg.norm(ref)))
    else:  # the section's faces: folded by its mirror symmetries
        cos = np.abs(across @ frame.axes[:, 1])
    cos = np.where(norm > 1e-9, cos / np.maximum(norm, 1e-12), 1.0)
    azimuth = np.arccos(np.clip(cos, -1.0, 1.0))
    face = np.arccos(np.clip(np.abs(x @ frame.axes[:, 2]), 0.0, 1.0))
    return np.column_stack([h, r, approach, closing, azimuth, face])


def local_pose(frame: ObjectFrame, poses: ArrayLike) -> FloatArray:
    """``(M, 7)`` grasp poses ``(M, 4, 4)`` in the object frame: position (m) and xyzw quaternion."""
    from gxprob.geometry.se3 import pos_quat_from_matrix

    T = np.asarray(poses, dtype=np.float64)
    T = T[None] if T.ndim == 2 else T
    if T.ndim != 3 or T.shape[1:] != (4, 4) or not np.all(np.isfinite(T)):
        raise ShapeError(f"expected finite poses of shape (M, 4, 4), actual shape = {T.shape}")
    L = np.linalg.inv(frame.pose) @ T
    pos, quat = pos_quat_from_matrix(L, check=False)
    return np.concatenate([pos, quat], axis=1)


def frame_symmetries(frame: ObjectFrame) -> FloatArray:
    """``(S, 4, 4)`` turns in the object frame that its axes cannot tell apart: the half turn
    about the main axis (the second axis's sign follows the view's skewness), and for an object
    that is not upright the half turns that reverse the main axis too."""
    eye = np.eye(4)
    turns = [eye, np.diag([1.0, -1.0, -1.0, 1.0])]
    if not frame.upright:
        turns += [np.diag([-1.0, 1.0, -1.0, 1.0]), np.diag([-1.0, -1.0, 1.0, 1.0])]
    return np.stack(turns)


def pose_kernel(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """``(M, N)`` Gaussian kernel in ``[0, 1]`` between features ``a (M, 6)`` and ``b (N, 6)``."""
    x = np.asarray(a, dtype=np.float64).reshape(-1, N_FEATURES) / _SCALES
    y = np.asarray(b, dtype=np.float64).reshape(-1, N_FEATURES) / _SCALES
    d2 = np.square(x[:, None, :] - y[None, :, :]).sum(-1)
    return np.exp(-0.5 * d2)


_Row = tuple[tuple[float, ...], bool, tuple[float, ...]]


def _extra(prototype: int, local: ArrayLike | None) -> tuple[float, ...]:
    """A memory row's tail: ``()`` without a local pose, else the prototype id and the pose."""
    if local is None:
        return ()
    v = np.asarray(local, dtype=np.float64).reshape(-1)
    if v.shape != (_LOCAL,) or not np.all(np.isfinite(v)):
        raise ShapeError(f"local must be {_LOCAL} finite numbers (local_pose), got {v.shape}")
    if abs(float(np.linalg.norm(v[3:])) - 1.0) > 1e-3:
        raise ValidationError("local's quaternion (xyzw) must have unit norm")
    return (float(prototype), *(float(c) for c in v))


class GraspSuccess(StreamingPosterior):
    """Success posteriors per (prototype, task) and the per-object memory of tried poses.

    Parameters
    ----------
    alpha0, beta0 : float
        Beta prior of every cell (1, 1: uniform, a predictive of 0.5 before any trial).

    Examples
    --------
    >>> s = GraspSuccess()
    >>> s.update(prototype=3, task="pour", object_id=1, features=[0, 0, 1.6, 1.5, 0, 0], success=False)
    >>> float(s.cell_mean(3, "pour"))
    0.3333333333333333
    """

    def __init__(self, alpha0: float = 1.0, beta0: float = 1.0) -> None:
        self.alpha0 = positive_number(alpha0, "alpha0")
        self.beta0 = positive_number(beta0, "beta0")
        #: (prototype, task) -> [successes, failures]
        self._cells: dict[tuple[int, str], list[int]] = {}
        #: (object id, task) -> list of (6 features, success, (prototype, 7 local) or ())
        self._memory: dict[tuple[int, str], list[_Row]] = {}

    # ------------------------------------------------------------------ input
    @staticmethod
    def _trial(
        prototype: Any,
        task: Any,
        object_id: Any,
        features: ArrayLike,
        success: Any,
        local: ArrayLike | None,
    ) -> tuple[int, str, int, _Row]:
        """``(prototype, task, object id, memory row)`` of one trial, checked."""
        if isinstance(prototype, bool) or not isinstance(prototype, int | np.integer):
            raise ValidationError(f"prototype must be an integer id, got {prototype!r}")
        if not isinstance(task, str) or not task:
            raise ValidationError(f"task must be a non-empty name, got {task!r}")
        if isinstance(object_id, bool) or not isinstance(object_id, int | np.integer):
            raise ValidationError(f"object_id must be an integer id, got {object_id!r}")
        if not isinstance(success, bool | np.bool_):
            raise ValidationError(f"success must be True or False, got {success!r}")
        x = np.asarray(features, dtype=np.float64).reshape(-1)
        if x.shape != (N_FEATURES,) or not np.all(np.isfinite(x)):
            raise ShapeError(
                f"features must be {N_FEATURES} finite numbers (pose_features), got {x.shape}"
            )
        row = (tuple(float(v) for v in x), bool(success), _extra(int(prototype), local))
        return int(prototype), task, int(object_id), row

    # ------------------------------------------------------------------ contract
    def update(
        self,
        prototype: int,
        task: str,
        object_id: int,
        features: ArrayLike,
        success: bool,
        local: ArrayLike | None = None,
    ) -> None:
        """Condition on one trial (in place, O(1)); ``local`` is the grasp's pose in the object
        frame (:func:`local_pose`, 7 numbers), kept so that :meth:`successes` can return it."""
        i, t, o, row = self._trial(prototype, task, object_id, features, success, local)
        cell = self._cells.setdefault((i, t), [0, 0])
        cell[0 if row[1] else 1] += 1
        self._memory.setdefault((o, t), []).append(row)

    def remove(
        self,
        prototype: int,
        task: str,
        object_id: int,
        features: ArrayLike,
        success: bool,
        local: ArrayLike | None = None,
    ) -> None:
        """Exactly undo :meth:`update` with the same trial."""
        i, t, o, row = self._trial(prototype, task, object_id, features, success, local)
        y = row[1]
        cell = self._cells.get((i, t))
        tried = self._memory.get((o, t), [])
        if cell is None or cell[0 if y else 1] == 0 or row not in tried:
            raise ValidationError("cannot remove a trial that was never added to the posterior")
        cell[0 if y else 1] -= 1
        tried.remove(row)

    def merge(self, other: GraspSuccess) -> GraspSuccess:
        """A new posterior conditioned on the trials of both (same prior)."""
        self._check_same_kind(other)
        if (other.alpha0, other.beta0) != (self.alpha0, self.beta0):
            raise ValidationError("cannot merge success posteriors with different priors")
        out = GraspSuccess(self.alpha0, self.beta0)
        for src in (self, other):
            for key, (s, f) in src._cells.items():
                cell = out._cells.setdefault(key, [0, 0])
                cell[0] += s
                cell[1] += f
            for key, tried in src._memory.items():
                out._memory.setdefault(key, []).extend(tried)
        return out

    def get(self) -> dict[tuple[int, str], tuple[float, float]]:
        """The cell posteriors: ``(prototype, task) -> (alpha, beta)`` of every tried cell."""
        return {k: (self.alpha0 + s, self.beta0 + f) for k, (s, f) in self._cells.items()}

    # ------------------------------------------------------------------ reading
    def counts(self, prototype: int, task: str) -> tuple[int, int]:
        """``(successes, failures)`` of one cell."""
        s, f = self._cells.get((int(prototype), str(task)), (0, 0))
        return int(s), int(f)

    def has_evidence(self, object_id: int, task: str) -> bool:
        """Whether a trial of ``task`` was recorded, on any prototype or on this object."""
        return any(t == task for _, t in self._cells) or (int(object_id), task) in self._memory

    def successes(self, object_id: int, task: str) -> tuple[FloatArray, NDArray[np.int64]]:
        """The poses that succeeded on an object for ``task``: ``(S, 4, 4)`` in its object frame
        (trials recorded with their local pose; each distinct pose once, sorted) and ``(S,)``
        their prototype ids."""
        from gxprob.geometry.se3 import matrix_from_pos_quat

        rows = [r[2] for r in self._memory.get((int(object_id), str(task)), []) if r[1] and r[2]]
        if not rows:
            return np.zeros((0, 4, 4)), np.zeros(0, dtype=np.int64)
        e = np.unique(np.array(rows, dtype=np.float64), axis=0)  # a pose tried again: once
        return matrix_from_pos_quat(e[:, 1:4], e[:, 4:]), e[:, 0].astype(np.int64)

    def cell_mean(self, prototype: int, task: str) -> float:
        """Posterior mean success of one cell."""
        s, f = self.counts(prototype, task)
        return (self.alpha0 + s) / (self.alpha0 + self.beta0 + s + f)

    def tried(self, object_id: int, task: str) -> tuple[FloatArray, NDArray[np.bool_]]:
        """``(T, 6)`` features and ``(T,)`` outcomes of the object's trials of ``task``."""
        rows = self._memory.get((int(object_id), str(task)), [])
        x = np.array([r[0] for r in rows], dtype=np.float64).reshape(-1, N_FEATURES)
        return x, np.array([r[1] for r in rows], dtype=bool)

    def posterior(
        self, prototypes: ArrayLike, task: str, object_id: int | None, features: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """``(alpha, beta)``, each ``(M,)``, of the success of ``M`` candidates: their cells'
        posteriors plus the kernel-weighted outcomes of the object's tried poses (module
        docstring). ``object_id=None`` uses the cells only."""
        ids = np.asarray(prototypes, dtype=np.int64).reshape(-1)
        x = np.asarray(features, dtype=np.float64).reshape(-1, N_FEATURES)
        if x.shape[0] != ids.shape[0]:
            raise ShapeError(f"{ids.shape[0]} prototypes but {x.shape[0]} feature rows")
        uniq, where = np.unique(ids, return_inverse=True)  # a lookup per prototype, not per pose
        sf = np.array([self.counts(int(i), task) for i in uniq], dtype=np.float64).reshape(-1, 2)
        a, b = self.alpha0 + sf[where, 0], self.beta0 + sf[where, 1]
        if object_id is not None:
            tx, ty = self.tried(object_id, task)
            if len(ty):
                k = pose_kernel(x, tx)  # (M, T)
                a = a + k @ ty.astype(np.float64)
                b = b + k @ (~ty).astype(np.float64)
        return a, b

    def predictive(
        self, prototypes: ArrayLike, task: str, object_id: int | None, features: ArrayLike
    ) -> FloatArray:
        """``(M,)`` posterior predictive success ``alpha / (alpha + beta)`` of the candidates."""
        a, b = self.posterior(prototypes, task, object_id, features)
        return a / (a + b)

    def thompson(
        self,
        prototypes: ArrayLike,
        task: str,
        object_id: int | None,
        features: ArrayLike,
        seed: int,
    ) -> FloatArray:
        """``(M,)`` draws of the candidates' success from their posteriors (Thompson sampling).

        One uniform per prototype id, drawn from ``seed`` and the id alone, put through each
        candidate's inverse Beta CDF (common random numbers): candidates of a prototype with the
        same evidence get the same draw in every call with that seed, whichever other prototypes
        are present, and more evidence of success draws higher, so the draw reorders prototypes,
        not neighbours."""
        from scipy import stats

        a, b = self.posterior(prototypes, task, object_id, features)
        ids = np.asarray(prototypes, dtype=np.int64).reshape(-1)
        if ids.size and ids.min() < 0:
            raise ValidationError("prototype ids are non-negative")
        u = np.random.default_rng(seed).random(int(ids.max(initial=-1)) + 1)
        return stats.beta.ppf(u[ids], a, b)

    def model(
        self, prototype: ArrayLike, success: ArrayLike | None = None, n_cells: int = 1
    ) -> Any:
        """The cell model as a Pyro program: ``theta ~ Beta`` per cell, ``y ~ Bernoulli``.

        Parameters
        ----------
        prototype : (T,) array_like of int
            Cell index of each trial in ``0 .. n_cells - 1``.
        success : (T,) array_like of bool, optional
            Observed outcomes (sampled when omitted).
        """
        import pyro
        import pyro.distributions as dist
        import torch

        cells = torch.as_tensor(np.asarray(prototype, dtype=np.int64))
        with pyro.plate("cells", int(n_cells)):
            theta = pyro.sample(
                "theta",
                dist.Beta(
                    torch.tensor(self.alpha0, dtype=torch.float64),
                    torch.tensor(self.beta0, dtype=torch.float64),
                ),
            )
        obs = None if success is None else torch.as_tensor(np.asarray(success, dtype=np.float64))
        with pyro.plate("trials", int(cells.shape[0])):
            return pyro.sample("y", dist.Bernoulli(theta[..., cells]), obs=obs)

    # ------------------------------------------------------------------ snapshots
    def cell_state(self, prototype: int, task: str) -> dict[str, int]:
        """The snapshot of one cell."""
        s, f = self.counts(prototype, task)
        return {"successes": s, "failures": f}

    def memory_state(self, object_id: int, task: str) -> list[list[float]]:
        """The snapshot of one object's memory for ``task``: rows of 6 features and 0 / 1, then,
        for a trial with its local pose, the prototype id and the 7 numbers of the pose."""
        rows = self._memory.get((int(object_id), str(task)), [])
        return [[*x, float(y), *e] for x, y, e in rows]

    def keys(self) -> tuple[list[tuple[int, str]], list[tuple[int, str]]]:
        """The tried cells and the (object, task) pairs with a memory."""
        return sorted(self._cells), sorted(self._memory)

    def to_dict(self) -> dict[str, Any]:
        return {
            "alpha0": self.alpha0,
            "beta0": self.beta0,
            "cells": [[i, t, s, f] for (i, t), (s, f) in sorted(self._cells.items())],
            "memory": [[o, t, self.memory_state(o, t)] for (o, t) in sorted(self._memory)],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> GraspSuccess:
        out = cls(data.get("alpha0", 1.0), data.get("beta0", 1.0))
        for i, t, s, f in data.get("cells", []):
            out.set_cell(int(i), str(t), int(s), int(f))
        for o, t, rows in data.get("memory", []):
            out.set_memory(int(o), str(t), rows)
        return out

    def set_cell(self, prototype: int, task: str, successes: int, failures: int) -> None:
        """Restore one cell from its snapshot."""
        if successes < 0 or failures < 0:
            raise ValidationError("a cell's counts cannot be negative")
        self._cells[(int(prototype), str(task))] = [int(successes), int(failures)]

    def set_memory(self, object_id: int, task: str, rows: Any) -> None:
        """Restore one object's memory from its snapshot (:meth:`memory_state`)."""
        out = []
        for row in rows:
            if len(row) not in (N_FEATURES + 1, N_FEATURES + 2 + _LOCAL) or not all(
                math.isfinite(float(v)) for v in row
            ):
                raise ValidationError(
                    f"a memory row is {N_FEATURES} features and an outcome, then optionally a "
                    f"prototype id and a {_LOCAL}-number local pose"
                )
            extra = tuple(float(v) for v in row[N_FEATURES + 1 :])
            x = tuple(float(v) for v in row[:N_FEATURES])
            out.append((x, bool(row[N_FEATURES]), extra))
        self._memory[(int(object_id), str(task))] = out
