"""The result of a decomposition (the graspability paper, sec. 4): graspable regions, each with ``p(g | c)`` and
a gripper pose, and what the pipeline saw on the way (candidates, features, reachability, classes).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gxprob.decomposition.candidates import Candidates
from gxprob.decomposition.ellipses import Ellipses
from gxprob.geometry.pointcloud import PointCloud
from gxprob.grasp import Grasp
from gxprob.hand import GripperSpec

__all__ = ["Decomposition", "Region", "empty_decomposition"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
logger = logging.getLogger("gxprob.decomposition.decompose")


@dataclass(frozen=True, eq=False)
class Region:
    """A graspable region: adjacent ellipses of one cluster.

    Attributes
    ----------
    points : (N, 3) float64
        Cloud points inside the grasp volumes of the region's ellipses (m).
    ellipses : Ellipses
        The region's ellipses.
    cluster : int
        Their ellipse cluster ``c``.
    probability : float
        ``p(g | c)``, eq. (12)-(16).
    grasp : Grasp
        The gripper pose of the middle ellipse, eq. (17)-(21).
    middle : int
        Row of the middle ellipse in ``ellipses``.
    """

    points: FloatArray
    ellipses: Ellipses
    cluster: int
    probability: float
    grasp: Grasp
    middle: int

    def __repr__(self) -> str:
        x, y, z = (float(v) for v in self.grasp.position)
        return (
            f"Region(cluster={self.cluster}, p(g|c)={self.probability:.3f}, "
            f"{len(self.ellipses)} ellipses, {len(self.points)} points, "
            f"grasp at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m)"
        )


@dataclass(frozen=True, eq=False)
class Decomposition:
    """Graspable regions of an object, most probable first; empty with a ``reason`` when none.

    Attributes
    ----------
    regions : tuple of Region
    cloud : PointCloud
        The (merged) cloud that was decomposed.
    candidates : Candidates or None
        Supervoxels, contact pairs and all fitted ellipses.
    features : (M, 9) float64
        Feature vector of each candidate ellipse (NaN rows for unreachable ones).
    reachable, graspable : (M,) bool
        Reachable by the hand; classified graspable by the SVM (and reachable).
    cluster : (M,) int64
        Closest cluster of each graspable ellipse, -1 elsewhere.
    reason : str
        Empty when there are regions.
    gripper : GripperSpec or None
        The hand the decomposition was made for (the one its figures draw).
    """

    regions: tuple[Region, ...]
    cloud: PointCloud
    candidates: Candidates | None
    features: FloatArray
    reachable: NDArray[np.bool_]
    graspable: NDArray[np.bool_]
    cluster: IntArray
    reason: str = ""
    gripper: GripperSpec | None = None

    def __len__(self) -> int:
        return len(self.regions)

    def __iter__(self) -> Iterator[Region]:
        return iter(self.regions)

    def __getitem__(self, index: int) -> Region:
        return self.regions[index]

    @property
    def is_empty(self) -> bool:
        return not self.regions

    @property
    def best(self) -> Region | None:
        """The most probable region (None when empty)."""
        return self.regions[0] if self.regions else None

    @property
    def grasp(self) -> Grasp | None:
        """The grasp of the most probable region (None when empty)."""
        return self.regions[0].grasp if self.regions else None

    def __repr__(self) -> str:
        """A few lines: the counts, then one line a region (at most five), or why it is empty."""
        m = len(self.features)
        head = (
            f"Decomposition({len(self.regions)} regions of {len(self.cloud)} points; {m} "
            f"candidate ellipses, {int(self.reachable.sum())} reachable, "
            f"{int(self.graspable.sum())} graspable)"
        )
        if not self.regions:
            return f"{head[:-1]}: empty, {self.reason})"
        lines = [head, *(f"  {r!r}" for r in self.regions[:5])]
        if len(self.regions) > 5:
            lines.append(f"  ... {len(self.regions) - 5} more")
        return "\n".join(lines)


def empty_decomposition(
    cloud: PointCloud,
    reason: str,
    candidates: Candidates | None = None,
    m: int = 0,
    gripper: GripperSpec | None = None,
) -> Decomposition:
    """A decomposition without regions, saying why (``m`` candidate ellipses, none kept)."""
    logger.info("empty decomposition: %s", reason)
    return Decomposition(
        (), cloud, candidates, np.full((m, 9), np.nan), np.zeros(m, dtype=bool),
        np.zeros(m, dtype=bool), np.full(m, -1, dtype=np.int64), reason, gripper,
    )  # fmt: skip
