"""What the hand's collision tests derive from a cloud alone, computed once per cloud.

The tests of :mod:`gxprob.planning.collision` sort the cloud along its principal axis (to find
each pose's window of points) and, for the open-hand test, take nested subsets of it (one point
in 64, 16, 4, then all). None of that depends on the poses: :class:`HandCloud` holds it, so that
a planner, which tests the same completed cloud a dozen times a plan, sorts it once. Every test
gives the same answer to the bit with a :class:`HandCloud` as with the bare array: these are the
same arrays, computed by the same functions.
"""

from __future__ import annotations

from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    import torch

__all__ = ["HandCloud", "as_hand_cloud"]

FloatArray = NDArray[np.float64]

ROUNDS = 3
"""The open-hand test tests one point in ``4**ROUNDS`` = 64 first, then 16, 4 and all of them."""


def nested_order(n: int, rounds: int) -> NDArray[np.int64]:
    """A permutation of ``range(n)`` whose first ``n / 4**k`` entries are every ``4**k``-th index
    (``k = rounds, ..., 0``): nested, evenly spread subsets of the points (bit-reversed offsets)."""
    bits = 2 * rounds
    r = np.arange(1 << bits)
    rev = np.zeros_like(r)
    for b in range(bits):  # the bits of an offset, reversed (a handful)
        rev |= ((r >> b) & 1) << (bits - 1 - b)
    i = np.arange(n)
    return np.argsort(rev[i % (1 << bits)] * (n // (1 << bits) + 1) + i // (1 << bits))


def principal_axis(P: FloatArray) -> FloatArray:
    """``(3,)`` unit direction of the largest spread of the finite points of ``P (P, 3)`` (z for
    fewer than 2)."""
    P = P[np.isfinite(P).all(axis=1)]
    if P.shape[0] < 2:
        return np.array([0.0, 0.0, 1.0])
    _, v = np.linalg.eigh(np.cov(P.T))
    return v[:, -1]


def largest_coordinate(P: FloatArray) -> float:
    """The largest finite absolute coordinate of points ``P (P, 3)`` (m), 0 for none."""
    return float(np.abs(P[np.isfinite(P)]).max(initial=0.0))


def sorted_points(P: FloatArray, axis: FloatArray) -> tuple[NDArray[np.int64], FloatArray]:
    """The order of points ``P (P, 3)`` along ``axis (3,)`` and their sorted projections."""
    s = P @ axis
    order = np.argsort(s, kind="stable")
    return order, s[order]


def point_tensor(P: FloatArray) -> torch.Tensor:
    """Points ``(P, 3)`` as a ``(3, P)`` float32 tensor, one contiguous row per axis."""
    import torch

    return torch.from_numpy(np.ascontiguousarray(P.T, dtype=np.float32))


class HandCloud:
    """A cloud ``(P, 3)`` (float64, m) with what the collision tests derive from it alone, each
    part computed on first use and kept. The points must not change afterwards.

    Parameters
    ----------
    points : (P, 3) array_like
    """

    def __init__(self, points: ArrayLike) -> None:
        self.points: FloatArray = np.asarray(points, dtype=np.float64).reshape(-1, 3)

    @cached_property
    def axis(self) -> FloatArray:
        """``(3,)`` the principal axis the points are sorted along."""
        return principal_axis(self.points)

    @cached_property
    def scale(self) -> float:
        """The largest absolute coordinate (m)."""
        return largest_coordinate(self.points)

    @cached_property
    def by_axis(self) -> tuple[NDArray[np.int64], FloatArray, torch.Tensor]:
        """All points along :attr:`axis`: their order ``(P,)``, sorted projections ``(P,)`` and
        the sorted points as a ``(3, P)`` float32 tensor."""
        order, s = sorted_points(self.points, self.axis)
        return order, s, point_tensor(self.points[order])

    @cached_property
    def rounds(self) -> list[tuple[FloatArray, torch.Tensor] | None]:
        """For ``k = ROUNDS, ..., 0`` the points added to the nested subset of one in ``4**k``
        (:func:`nested_order`), sorted along :attr:`axis`: projections and ``(3, c)`` float32
        tensor; None for a round that adds none."""
        n = self.points.shape[0]
        nested = self.points[nested_order(n, ROUNDS)]
        out: list[tuple[FloatArray, torch.Tensor] | None] = []
        start = 0
        for k in range(ROUNDS, -1, -1):
            stop = -(-n // 4**k)  # the first ceil(n / 4**k) points of the nested order
            if stop > start:
                order, s = sorted_points(nested[start:stop], self.axis)
                out.append((s, point_tensor(nested[start:stop][order])))
            else:
                out.append(None)
            start = max(start, stop)
        return out


def as_hand_cloud(points: ArrayLike | HandCloud) -> HandCloud:
    """``points`` as a :class:`HandCloud` (itself when it is one)."""
    return points if isinstance(points, HandCloud) else HandCloud(points)
