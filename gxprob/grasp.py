"""Grasps, the types every layer shares: :class:`Grasp`, one gripper pose in the world frame with its
opening width, and :class:`GraspSet`, a ranked set of planned grasps (graspnetAPI style: arrays in,
a Grasp per index).

The grasp frame: origin midway between the finger pads, +z the approach direction (palm towards
fingertips), +x the closing axis, +y = z x x (see ``docs/architecture.md``).

A grasp without a width (``Grasp(pose)``, or NaN) means "open fully": the hand that executes it
opens to its own stroke. :func:`as_grasp` with a ``gripper`` resolves it to that stroke (the
trial does so with its scene's hand), so that a narrow hand is never asked for the opening of a
wider one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry import se3
from gxprob.hand import GripperSpec

__all__ = ["Grasp", "GraspSet", "as_grasp"]

FloatArray = NDArray[np.float64]

PROVENANCE = "provenance"
"""Key of a planned grasp's provenance in ``Grasp.info`` and ``TrialResult.info``: a JSON dict
naming the knowledge base, object, task, prototype, planner seed and pose features it came from,
by which ``KnowledgeBase.record_trial`` attributes a trial's outcome."""

PER_GRASP = ("ranking", PROVENANCE, "success", "f1f2")
"""Keys of ``GraspSet.info`` that hold a list with one entry per grasp (selected with the grasps;
an integer index puts the grasp's own entry in its ``Grasp.info``)."""


@dataclass(frozen=True)
class Grasp:
    """A parallel-jaw grasp.

    Attributes
    ----------
    pose : (4, 4) float64
        Grasp frame in the world frame.
    width : float
        Opening of the fingers before closing (m), at most the gripper stroke; NaN (the default)
        opens the executing hand fully, to its stroke (:func:`as_grasp` resolves it).
    score : float
        Planner score (for example f1 * f2), NaN when unscored.
    info : dict
        Free-form provenance (planner, prototype id, fraction, ...), JSON-serialisable.
    """

    pose: NDArray[np.float64]
    width: float = float("nan")
    score: float = float("nan")
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        T = se3.validate_pose(self.pose)
        if T.shape != (4, 4):
            raise ValidationError(f"a Grasp holds one (4, 4) pose, actual shape = {T.shape}")
        T = T.copy()
        T.setflags(write=False)
        object.__setattr__(self, "pose", T)
        width = float(self.width)
        if not np.isnan(width) and not (np.isfinite(width) and width > 0.0):
            raise ValidationError(
                f"grasp width must be a positive finite opening in metres (or NaN: open fully), "
                f"got {width}"
            )
        object.__setattr__(self, "width", width)

    @property
    def position(self) -> NDArray[np.float64]:
        """(3,) grasp centre (m)."""
        return self.pose[:3, 3].copy()

    @property
    def approach(self) -> NDArray[np.float64]:
        """(3,) unit approach direction (the frame's +z)."""
        return self.pose[:3, 2].copy()

    @property
    def closing_axis(self) -> NDArray[np.float64]:
        """(3,) unit closing axis (the frame's +x)."""
        return self.pose[:3, 0].copy()

    @property
    def quaternion(self) -> NDArray[np.float64]:
        """(4,) orientation as an xyzw quaternion."""
        return se3.quat_from_rotation(self.pose[:3, :3])

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {
            "pose": self.pose.tolist(),
            "width": None if np.isnan(self.width) else self.width,
            "score": None if np.isnan(self.score) else self.score,
            "info": dict(self.info),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Grasp:
        score, width = data.get("score"), data.get("width")
        return cls(
            pose=np.asarray(data["pose"], dtype=np.float64),
            width=float("nan") if width is None else float(width),
            score=float("nan") if score is None else float(score),
            info=dict(data.get("info", {})),
        )


def _viz(name: str) -> Any:
    # gxprob.viz sits above this module (it draws grasps); the conversions live there and are
    # looked up on first use, as the facade names its exports, so this layer imports nothing above
    import importlib

    return getattr(importlib.import_module("gxprob.viz.convert"), name)


def as_grasp(
    grasp: Grasp | ArrayLike, width: float | None = None, gripper: GripperSpec | None = None
) -> Grasp:
    """A :class:`Grasp` from a Grasp or a bare (4, 4) pose.

    Parameters
    ----------
    grasp : Grasp or (4, 4) array_like
        A grasp, or a bare pose.
    width : float, optional
        Opening (m) of a bare pose, or of a Grasp without one.
    gripper : GripperSpec, optional
        The hand that executes the grasp: a bare pose, or a Grasp without a width, opens to its
        stroke.

    Returns
    -------
    Grasp
        ``grasp`` itself when it is a Grasp with a width. Without ``width`` and ``gripper`` the
        width stays NaN: "open fully", resolved by the hand that executes it.
    """
    if isinstance(grasp, Grasp) and not np.isnan(grasp.width):
        return grasp
    if width is None and gripper is not None:
        if not isinstance(gripper, GripperSpec):
            raise ValidationError(f"gripper must be a GripperSpec, got {type(gripper).__name__}")
        width = gripper.stroke
    w = float("nan") if width is None else float(width)
    if isinstance(grasp, Grasp):
        return Grasp(pose=grasp.pose, width=w, score=grasp.score, info=dict(grasp.info))
    return Grasp(pose=np.asarray(grasp, dtype=np.float64), width=w)


@dataclass(frozen=True)
class GraspSet:
    """Planned grasps, best first.

    Attributes
    ----------
    poses : (k, 4, 4) float64
        Grasp frames in the world frame.
    scores : (k,) float64
        ``f1 * f2`` (``f2`` alone without a task).
    f1, f2 : (k,) float64
        Task and gripper factors (``f1 = 1`` without a task).
    fractions : (k,) float64
        Main-axis fraction g(x, O) of each grasp centre.
    prototypes : (k,) int64
        Prototype id each grasp came from.
    ess : float
        Effective sample size of the final importance-sampling round.
    log_normalizer : float
        Log of the importance-sampling estimate of ``int f1 f2 dx`` (final round).
    width : float
        Opening of the hand for every grasp (m); NaN (the default): the executing hand's stroke.
    info : dict
        Provenance (task, object, proposals, rounds, timings).
    """

    poses: FloatArray
    scores: FloatArray
    f1: FloatArray
    f2: FloatArray
    fractions: FloatArray
    prototypes: NDArray[np.int64]
    ess: float = float("nan")
    log_normalizer: float = float("nan")
    width: float = float("nan")
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        poses = np.asarray(self.poses, dtype=np.float64).reshape(-1, 4, 4)
        k = poses.shape[0]
        cols: dict[str, Any] = {"poses": poses}
        for name in ("scores", "f1", "f2", "fractions"):
            a = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if a.shape != (k,):
                raise ShapeError(f"expected {name} of shape ({k},), actual shape = {a.shape}")
            cols[name] = a
        ids = np.asarray(self.prototypes, dtype=np.int64).reshape(-1)
        if ids.shape != (k,):
            raise ShapeError(f"expected prototypes of shape ({k},), actual shape = {ids.shape}")
        cols["prototypes"] = ids
        for name, a in cols.items():
            a = a.copy()
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @overload
    def __getitem__(self, index: int) -> Grasp: ...

    @overload
    def __getitem__(self, index: slice | NDArray[Any] | list[int]) -> GraspSet: ...

    def __getitem__(self, index: Any) -> Grasp | GraspSet:
        """An integer gives a :class:`Grasp`; a slice, index array or mask a :class:`GraspSet`."""
        if isinstance(index, int | np.integer) and not isinstance(index, bool):
            i = int(index)
            if not -len(self) <= i < len(self):
                raise IndexError(f"grasp index {i} out of range for {len(self)} grasps")
            return Grasp(
                pose=self.poses[i],
                width=self.width,
                score=float(self.scores[i]),
                info={
                    "f1": float(self.f1[i]),
                    "f2": float(self.f2[i]),
                    "fraction": float(self.fractions[i]),
                    "prototype": int(self.prototypes[i]),
                    **{k: v for k, v in self.info.items() if isinstance(v, str | int | float)},
                    **{k: self.info[k][i] for k in PER_GRASP if k in self.info},
                },
            )
        if isinstance(index, slice | list | np.ndarray):
            sel = np.arange(len(self))[index]
            info = dict(self.info)
            for key in PER_GRASP:  # one entry per grasp: select it with them
                if key in info:
                    info[key] = [info[key][j] for j in sel]
            return GraspSet(
                self.poses[sel],
                self.scores[sel],
                self.f1[sel],
                self.f2[sel],
                self.fractions[sel],
                self.prototypes[sel],
                self.ess,
                self.log_normalizer,
                self.width,
                info,
            )
        raise ValidationError(
            f"index a GraspSet with an int or a slice, got {type(index).__name__}"
        )

    def __iter__(self):  # type: ignore[no-untyped-def]
        return (self[i] for i in range(len(self)))

    @property
    def positions(self) -> FloatArray:
        """``(k, 3)`` grasp centres (m)."""
        return self.poses[:, :3, 3].copy()

    @property
    def approaches(self) -> FloatArray:
        """``(k, 3)`` approach directions."""
        return self.poses[:, :3, 2].copy()

    @property
    def ess_fraction(self) -> float:
        """ESS over the proposals of the final round."""
        n = self.info.get("proposals")
        return float(self.ess) / float(n) if n else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {
            "poses": self.poses.tolist(),
            "scores": self.scores.tolist(),
            "f1": self.f1.tolist(),
            "f2": self.f2.tolist(),
            "fractions": self.fractions.tolist(),
            "prototypes": self.prototypes.tolist(),
            "ess": self.ess,
            "log_normalizer": self.log_normalizer,
            "width": self.width,
            "info": dict(self.info),
        }

    def to_graspnet(self, gripper: GripperSpec, object_id: int = -1) -> FloatArray:
        """The grasps in graspnetAPI's ``GraspGroup`` layout, ``(k, 17)`` float64 rows of
        ``[score, width, height, depth, R (9, row-major), t (3), object_id]``.

        graspnetAPI's gripper frame has its x along the approach, y along the closing (width)
        and z along the fingers' height, its translation on the closing line with the fingertips
        ``depth`` ahead along x. In gxprob's grasp frame (+z the approach, +x the closing axis,
        the origin on the closing line, the fingertips half a pad ahead) that is
        ``R = [z, x, y]`` (columns), ``t`` the origin and ``depth = pad_depth / 2``; ``width`` is
        the planned opening (the hand's stroke when the set has none), ``height`` the fingers'
        width. ``score`` is gxprob's ``f1 f2`` as is (not in [0, 1]).

        Parameters
        ----------
        gripper : GripperSpec
            The hand the grasps were planned for.
        object_id : int
            graspnetAPI's object index of every row (-1: none).
        """
        if not isinstance(gripper, GripperSpec):
            raise ValidationError(f"gripper must be a GripperSpec, got {type(gripper).__name__}")
        if isinstance(object_id, bool) or not isinstance(object_id, int | np.integer):
            raise ValidationError(f"object_id must be an integer, got {object_id!r}")
        k = len(self)
        R = self.poses[:, :3, [2, 0, 1]]  # columns: approach, closing, their cross product
        width = gripper.stroke if np.isnan(self.width) else float(self.width)
        out = np.empty((k, 17), dtype=np.float64)
        out[:, 0] = self.scores
        out[:, 1], out[:, 2], out[:, 3] = width, gripper.finger_width, 0.5 * gripper.pad_depth
        out[:, 4:13] = R.reshape(k, 9)
        out[:, 13:16] = self.poses[:, :3, 3]
        out[:, 16] = int(object_id)
        return out

    def to_acronym(self, path: Any, gripper: GripperSpec | None = None, **kwargs: Any) -> Any:
        """Write the grasps in ACRONYM's HDF5 layout (h5py): ``grasps/transforms`` (k, 4, 4) at the
        hand's base (``gripper``'s palm back face; gxprob's reference hand by default),
        ``grasps/qualities/gxprob/*`` (scores, f1, f2, fractions, prototypes),
        ``grasps/qualities/flex/object_in_gripper`` only from trial outcomes (``success=`` or
        ``info["success"]``), ``gripper/*``, ``object/file`` with ``object_file=``. See
        :func:`gxprob.grasp_io.to_acronym`; returns the path."""
        from gxprob.grasp_io import to_acronym

        return to_acronym(self, path, gripper, **kwargs)

    def to_rosbag(
        self, path: Any, topic: str = "/gxprob/grasps", *, frame_id: str = "world",
        version: int = 2, stamp: float = 0.0,
    ) -> Any:  # fmt: skip
        """Write the grasp frames as one ``geometry_msgs/PoseArray`` to a new ROS 2 bag folder
        (``version=2``) or ROS 1 ``.bag`` (``version=1``); see
        :func:`gxprob.grasp_io.write_pose_array`. Returns the path."""
        from gxprob.grasp_io import write_pose_array

        return write_pose_array(path, topic, self.poses, frame_id=frame_id, version=version,
                                stamp=stamp)  # fmt: skip

    def to_open3d(self, gripper: GripperSpec | None = None, cmap: str = "viridis") -> list[Any]:
        """One open3d triangle mesh a grasp (the hand of :func:`gxprob.hand.hand_boxes`, coloured
        by score), like graspnetAPI's ``GraspGroup.to_open3d_geometry_list()``; see
        :func:`gxprob.viz.grasps_to_open3d` (the default hand when ``gripper`` is None)."""
        return _viz("grasps_to_open3d")(self, gripper, cmap)

    def to_trimesh(self, gripper: GripperSpec | None = None, cmap: str = "viridis") -> Any:
        """A ``trimesh.Scene`` with a mesh a grasp, like ACRONYM's; see
        :func:`gxprob.viz.grasps_to_trimesh`."""
        return _viz("grasps_to_trimesh")(self, gripper, cmap)

    def __repr__(self) -> str:
        best = (
            f", best={self.scores[0]:.3g} at fraction {self.fractions[0]:.2f}" if len(self) else ""
        )
        return f"GraspSet(k={len(self)}, ess={self.ess:.1f}{best})"
