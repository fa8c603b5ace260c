"""Antipodal grasp candidates on a (completed) surface: a second source of planner centres.

The paper's proposal pairs an object point with a prototype kernel; on a box most of those poses
put the hand into the object, since only approaches near an edge clear it. This sampler draws
candidates the way grasp pose detection does (ten Pas et al., IJRR 2017; Dex-Net's antipodal
sampler, Mahler et al. 2017): a surface point ``p`` with outward normal ``n``; the opposite wall
along ``-n``, found by marching a ray through the cloud, with an outward normal within the friction
cone of the ray; the grasp centre midway between the two, the closing axis along the ray, and an
approach drawn uniformly about it. The planner scores them with ``f1 f2`` like any centre: its
deterministic-mixture weights stay unbiased for any choice of centres.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from gxprob.errors import ShapeError
from gxprob.hand import GripperSpec

__all__ = ["WallIndex", "antipodal_poses"]

FloatArray = NDArray[np.float64]

_MAX_GRID_CELLS = 1 << 22
"""The occupancy grid of :class:`WallIndex` never exceeds this many cells (4 MiB; coarser cells
for a larger cloud)."""


class WallIndex:
    """The neighbour queries of the ray marching on one fixed cloud: its k-d tree and an
    occupancy grid that rules most probes out before the tree is asked.

    A cell of the grid is at least ``1.01 radius`` wide and marked when it or one of its 26
    neighbours holds a cloud point; a point within ``radius`` of a probe lies within one cell of
    the probe's cell along every axis (the 1 % covers the rounding of the cell coordinates), so
    a probe in an unmarked cell has no point within ``radius``. The grid has a border of
    unmarked cells, into which probes beyond it are clamped. Only the other probes are queried:
    the answers are the tree's, to the bit.

    Parameters
    ----------
    points : (P, 3) array
        The cloud (m).
    radius : float
        The largest distance (m) the queries ask about.
    """

    def __init__(self, points: FloatArray, radius: float) -> None:
        self.points = np.asarray(points, dtype=np.float64)
        self.radius = float(radius)
        self.tree = cKDTree(self.points)
        self.grid: NDArray[np.bool_] | None = None
        if self.points.shape[0] == 0 or not np.all(np.isfinite(self.points)):
            return  # every probe goes to the tree
        lo, hi = self.points.min(axis=0), self.points.max(axis=0)
        cell = 1.01 * self.radius
        while True:  # coarsen until the grid fits (a few rounds at most)
            dims = np.floor((hi - lo) / cell).astype(np.int64) + 5
            if int(np.prod(dims)) <= _MAX_GRID_CELLS:
                break
            cell *= 1.05 * (int(np.prod(dims)) / _MAX_GRID_CELLS) ** (1.0 / 3.0)
        # the points fall in cells 2 .. dims - 3: their neighbours are inside, the border free
        self.lo, self.cell, self.top = lo - 2.0 * cell, cell, (dims - 1).astype(np.float64)
        self.strides = np.array([dims[1] * dims[2], dims[2], 1], dtype=np.float64)
        keys = np.unique(self._keys(self.points))
        o = np.stack(np.meshgrid(*[(-1.0, 0.0, 1.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
        grid = np.zeros(int(np.prod(dims)), dtype=bool)
        grid[(keys[:, None] + (o @ self.strides).astype(np.int64)[None, :]).ravel()] = True
        self.grid = grid

    def _keys(self, x: FloatArray) -> NDArray[np.int64]:
        """Flat cell numbers ``(Q,)`` of points ``x (Q, 3)``, clamped into the border."""
        c = np.clip(np.floor((x - self.lo) / self.cell), 0.0, self.top)
        return (c @ self.strides).astype(np.int64)  # exact: integers far below 2**53

    def query(self, probes: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
        """``cKDTree.query(probes (Q, 3), distance_upper_bound=radius)``: distances ``(Q,)``
        (``inf`` where no point is within ``radius``) and indices ``(Q,)`` (``P`` there)."""
        if self.grid is None or not np.all(np.isfinite(probes)):
            return self.tree.query(probes, distance_upper_bound=self.radius)
        near = np.flatnonzero(self.grid[self._keys(probes)])
        dist = np.full(probes.shape[0], np.inf)
        idx = np.full(probes.shape[0], self.points.shape[0], dtype=np.int64)
        if near.shape[0]:
            dist[near], idx[near] = self.tree.query(probes[near], distance_upper_bound=self.radius)
        return dist, idx


def antipodal_poses(
    points: FloatArray,
    normals: FloatArray,
    n: int,
    rng: np.random.Generator,
    *,
    weights: FloatArray | None = None,
    gripper: GripperSpec,
    friction: float = 0.5,
    clearance: float = 0.003,
    step: float = 0.002,
    radius: float = 0.003,
    index: WallIndex | None = None,
) -> FloatArray:
    """Up to ``n`` grasp poses ``(K, 4, 4)``, ``K <= n``, closing across antipodal point pairs.

    Parameters
    ----------
    points, normals : (P, 3) arrays
        The surface with outward unit normals (the planner passes the view and its symmetric
        completion).
    n : int
        Seed points drawn; those without an opposite wall within the stroke are dropped.
    rng : numpy.random.Generator
    weights : (P,) array, optional
        Probabilities of the seed points (for instance tilted towards the task's fraction).
    gripper : GripperSpec
        Pairs wider than ``stroke - 2 clearance`` are dropped.
    friction : float
        The opposite wall's outward normal lies within ``atan(friction)`` of the ray.
    step, radius : float
        The ray is marched in steps of ``step`` (m); a cloud point within ``radius`` of a step
        counts as a wall there.
    index : WallIndex, optional
        The neighbour queries of ``points`` for ``radius``, built on that same float64 array (a
        caller that marches the same cloud again keeps one); built here when not given or built
        on another array or radius.

    Returns
    -------
    (K, 4, 4) array
        Grasp frames: origin at the pair's midpoint, +x from ``p`` to its opposite wall
        (the closing axis), +z the approach, drawn uniformly about x.
    """
    P = np.asarray(points, dtype=np.float64)
    N = np.asarray(normals, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or N.shape != P.shape:
        raise ShapeError(f"expected points and normals of shape (P, 3), got {P.shape}, {N.shape}")
    if P.shape[0] == 0 or n <= 0:
        return np.zeros((0, 4, 4))
    p_w = None if weights is None else np.asarray(weights, dtype=np.float64) / np.sum(weights)
    seed = rng.choice(P.shape[0], int(n), p=p_w)
    p, d = P[seed], -N[seed]  # rays go inwards
    reach = gripper.stroke - 2.0 * clearance
    s = np.arange(1, int(reach / step) + 1) * step  # (S,) distances along each ray
    probe = p[:, None, :] + s[None, :, None] * d[:, None, :]  # (n, S, 3)
    if index is None or index.points is not P or index.radius != float(radius):
        index = WallIndex(P, radius)
    dist, idx = index.query(probe.reshape(-1, 3))
    hit = np.isfinite(dist).reshape(probe.shape[:2])
    idx = np.where(hit.reshape(-1), idx, 0).reshape(hit.shape)
    cos = math.cos(math.atan(friction))
    wall = hit & (np.einsum("nsj,nj->ns", N[idx], d) >= cos)  # outward normal along the ray
    ok = wall.any(axis=1)
    last = wall.shape[1] - 1 - np.argmax(wall[:, ::-1], axis=1)  # the farthest wall: far side
    width = s[last]
    p, d, width = p[ok], d[ok], width[ok]
    k = p.shape[0]
    x = d / np.linalg.norm(d, axis=1, keepdims=True)
    helper = np.where(np.abs(x[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(x, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(x, u)
    theta = rng.uniform(0.0, 2.0 * math.pi, k)[:, None]
    z = np.cos(theta) * u + np.sin(theta) * v
    T = np.zeros((k, 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = x, np.cross(z, x), z
    T[:, :3, 3] = p + 0.5 * width[:, None] * x
    T[:, 3, 3] = 1.0
    return T
