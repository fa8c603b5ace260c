"""Named tolerances: no magic numbers scattered through the code.

``tol`` holds the numeric tolerances (a frozen dataclass, used as ``tol.zero``). The gripper's
dimensions, :class:`~gxprob.hand.GripperSpec`, are in :mod:`gxprob.hand` (their old names here
warn for one release). All lengths in metres, angles in radians, forces in newtons.
"""

from __future__ import annotations

from dataclasses import dataclass

from gxprob._compat import moved_names

__all__ = ["Tolerances", "tol"]


@dataclass(frozen=True)
class Tolerances:
    """Numeric tolerances shared by the library.

    Attributes
    ----------
    zero : float
        Below this a float is treated as zero.
    rotation : float
        Maximal deviation of ``R^T R`` from identity (and of ``det R`` from 1) for a valid rotation.
    min_frame_points : int
        Fewest points from which an object frame (PCA) is computed.
    extent_quantile : float
        Extents are the spread between this quantile and its complement along each axis, which
        makes them robust to that fraction of outliers at each end.
    degenerate_ratio : float
        A cloud whose second or third extent is below this fraction of the first is collinear or
        planar: no object frame exists.
    upright_cos : float
        A main axis whose cosine with "up" exceeds this is treated as upright and oriented upwards.
    """

    zero: float = 1e-12
    rotation: float = 1e-5
    min_frame_points: int = 10
    extent_quantile: float = 0.005
    degenerate_ratio: float = 1e-3
    upright_cos: float = 0.5


tol = Tolerances()


# GripperSpec and DEFAULT_GRIPPER moved to gxprob.hand (kept here for one release)
__getattr__ = moved_names(
    __name__, {n: f"gxprob.hand.{n}" for n in ("DEFAULT_GRIPPER", "GripperSpec")}
)
