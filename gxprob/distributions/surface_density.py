"""SurfaceDensity: a kernel density on R^3 x S^2 over a cloud with normals (Hjelm et al. 2014 sec. IV-C).

The density of a surface point ``(x, n)`` is the weighted kernel sum

    q(x, n) = sum_j w_j N(x; p_j, loc_h**2 I) * [0.5 vMF(n; n_j, kappa) + 0.5 vMF(n; -n_j, kappa)],

with weights normalised to one, a shared position bandwidth ``loc_h`` (m) and orientation bandwidth
``ori_h`` (rad, ``kappa = 1 / ori_h**2``), so that ``q`` integrates to one over R^3 x S^2.

Evaluation is *truncated at a cut point*: only kernels within ``cut * loc_h`` of the query position
contribute (nuklei's truncated kernels). For a query on a densely sampled surface, with the
surface's normal, the relative error is about ``exp(-cut**2 / 2)`` (1.1% at the default cut of 3,
2e-4 at 4). A normal tilted away from the surface's prefers kernels further round a curved surface,
which the cut may drop: on a 3 cm cylinder with loc_h 4 mm and ori_h 0.3 rad, 4% at the 99th
percentile and 11% at worst at cut 3, 0.5% at worst at cut 4. A query further than ``cut * loc_h``
from every kernel gets ``-inf``. :meth:`SurfaceDensity.log_prob_dense` is the exact, untruncated
brute-force sum.

The density has an explicit *prepared state* (as nuklei densities do), a cell list built by
:meth:`SurfaceDensity.prepare` and dropped by every change: see :mod:`gxprob.distributions.cell_list`.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from pyro.distributions import Categorical, MixtureSameFamily

from gxprob.distributions._inputs import as_rows, as_weights, check_unit, positive, query_rows
from gxprob.distributions.cell_list import (
    CellIndex,
    build_cell_index,
    dense_log_sums,
    indexed_log_sums,
)
from gxprob.distributions.kernels import R3xS2PKernel
from gxprob.errors import CloudError, DensityNotPreparedError, ShapeError, ValidationError
from gxprob.geometry import se3, sphere
from gxprob.geometry.pointcloud import PointCloud

__all__ = ["DEFAULT_CELLS_PER_RADIUS", "DEFAULT_CUT", "DensityNotPreparedError", "SurfaceDensity"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

DEFAULT_CUT = 3.0
"""Default cut point, in units of ``loc_h``: kernels further than ``3 * loc_h`` are ignored."""

DEFAULT_CELLS_PER_RADIUS = 2.0
"""Default grid resolution of the prepared state: cell side ``cut * loc_h / 2``."""

_LOG_2PI = math.log(2.0 * math.pi)


class SurfaceDensity:
    """Weighted kernel density on R^3 x S^2 (position and axial surface normal).

    Parameters
    ----------
    locations : (N, 3) array_like
        Kernel positions (m), finite.
    normals : (N, 3) array_like
        Kernel normals (unit vectors; the sign does not matter, the kernels are axial).
    loc_h : float
        Position bandwidth (m): the standard deviation of each Gaussian position kernel.
    ori_h : float
        Orientation bandwidth (rad); the vMF concentration is ``kappa = 1 / ori_h**2``.
    weights : (N,) array_like, optional
        Non-negative kernel weights (any scale; normalised to sum to one). Default: uniform.
    cut : float
        Cut point in units of ``loc_h`` for :meth:`log_prob` (default :data:`DEFAULT_CUT`).
    dtype : torch.dtype
        Precision of the evaluation: ``torch.float32`` (default, fast; about 1e-5 relative error
        for ``ori_h >= 0.05``) or ``torch.float64`` (reference accuracy, about twice as slow).

    Notes
    -----
    A new density is *unprepared*: call :meth:`prepare` (it returns the density) before
    :meth:`log_prob`. Locations, normals and weights are read-only views; change them with
    :meth:`set_weights` and :meth:`append`, which invalidate the prepared state.
    """

    __slots__ = (
        "_cut",
        "_dtype",
        "_index",
        "_loc_h",
        "_locations",
        "_normals",
        "_ori_h",
        "_prepared_version",
        "_raw_weights",
        "_version",
    )

    def __init__(
        self,
        locations: ArrayLike | torch.Tensor,
        normals: ArrayLike | torch.Tensor,
        loc_h: float,
        ori_h: float,
        weights: ArrayLike | torch.Tensor | None = None,
        *,
        cut: float = DEFAULT_CUT,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        p = as_rows(locations, "locations")
        n = as_rows(normals, "normals")
        if n.shape != p.shape:
            raise ShapeError(f"normals must match locations: got {n.shape} for {p.shape}")
        if p.shape[0] == 0:
            raise CloudError("a SurfaceDensity needs at least one kernel; the cloud is empty")
        check_unit(n, "normals")
        self._loc_h = positive(loc_h, "loc_h", "metres")
        self._ori_h = positive(ori_h, "ori_h", "radians")
        self._cut = positive(cut, "cut", "a multiple of loc_h")
        if dtype not in (torch.float32, torch.float64):
            raise ValidationError(f"dtype must be torch.float32 or torch.float64, got {dtype}")
        self._dtype = dtype
        self._locations, self._normals = p, n
        self._raw_weights = self._checked_total(as_weights(weights, p.shape[0]))
        for a in (self._locations, self._normals, self._raw_weights):
            a.setflags(write=False)
        self._version = 0
        self._index: CellIndex | None = None
        self._prepared_version: int | None = None

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def from_cloud(
        cls,
        cloud: PointCloud,
        loc_h: float,
        ori_h: float,
        weights: ArrayLike | torch.Tensor | None = None,
        *,
        cut: float = DEFAULT_CUT,
        dtype: torch.dtype = torch.float32,
    ) -> SurfaceDensity:
        """One kernel per point of ``cloud`` (which must carry normals); unprepared.

        Raises
        ------
        CloudError
            The cloud has no normals (estimate them first, oriented towards the viewpoint) or no
            points.
        """
        if not isinstance(cloud, PointCloud):
            raise ValidationError(f"from_cloud needs a PointCloud, got {type(cloud).__name__}")
        if not cloud.has_normals:
            raise CloudError(
                f"the cloud ({len(cloud)} points) has no normals, and a surface density needs one per "
                "point: estimate normals first (oriented towards cloud.viewpoint), then build it"
            )
        return cls(cloud.points, cloud.normals, loc_h, ori_h, weights, cut=cut, dtype=dtype)

    # -- views ----------------------------------------------------------------------------------
    @property
    def locations(self) -> FloatArray:
        """(N, 3) float64 kernel positions (m), read-only."""
        return self._locations

    @property
    def normals(self) -> FloatArray:
        """(N, 3) float64 kernel normals, read-only."""
        return self._normals

    @property
    def weights(self) -> FloatArray:
        """(N,) float64 kernel weights, normalised to sum to one."""
        return self._raw_weights / self._raw_weights.sum()

    @property
    def loc_h(self) -> float:
        """Position bandwidth (m)."""
        return self._loc_h

    @property
    def ori_h(self) -> float:
        """Orientation bandwidth (rad)."""
        return self._ori_h

    @property
    def concentration(self) -> float:
        """vMF concentration ``kappa = 1 / ori_h**2``."""
        return 1.0 / (self._ori_h * self._ori_h)

    @property
    def cut(self) -> float:
        """Cut point in units of ``loc_h``."""
        return self._cut

    @property
    def radius(self) -> float:
        """Truncation radius ``cut * loc_h`` (m)."""
        return self._cut * self._loc_h

    @property
    def dtype(self) -> torch.dtype:
        return self._dtype

    @property
    def version(self) -> int:
        """Incremented by every mutation; the prepared state remembers the version it was built for."""
        return self._version

    @property
    def is_prepared(self) -> bool:
        """True when :meth:`prepare` ran after the last mutation."""
        return self._index is not None and self._index.version == self._version

    def __len__(self) -> int:
        return int(self._locations.shape[0])

    def __repr__(self) -> str:
        return (
            f"SurfaceDensity(n={len(self)}, loc_h={self._loc_h:g}, ori_h={self._ori_h:g}, "
            f"cut={self._cut:g}, prepared={self.is_prepared}, version={self._version})"
        )

    # -- mutation -------------------------------------------------------------------------------
    @staticmethod
    def _checked_total(w: FloatArray) -> FloatArray:
        if not w.sum() > 0.0:
            raise ValidationError("weights sum to zero; give at least one positive weight")
        return w

    def _bump(self) -> None:
        self._version += 1
        self._index = None  # free the stale index; _prepared_version remembers it existed

    def set_weights(self, weights: ArrayLike | torch.Tensor) -> None:
        """Replace the kernel weights ``(N,)`` (non-negative, any scale); invalidates the prepared state."""
        w = self._checked_total(as_weights(weights, len(self)))
        w.setflags(write=False)
        self._raw_weights = w
        self._bump()

    def append(
        self,
        locations: ArrayLike | torch.Tensor,
        normals: ArrayLike | torch.Tensor,
        weights: ArrayLike | torch.Tensor | None = None,
    ) -> None:
        """Add kernels ``(K, 3)`` with raw weights ``(K,)`` (default 1 each, as the constructor's
        default); invalidates the prepared state."""
        p = as_rows(locations, "locations")
        n = as_rows(normals, "normals")
        if n.shape != p.shape:
            raise ShapeError(f"normals must match locations: got {n.shape} for {p.shape}")
        check_unit(n, "normals")
        w = as_weights(weights, p.shape[0])
        self._locations = np.concatenate([self._locations, p])
        self._normals = np.concatenate([self._normals, n])
        self._raw_weights = np.concatenate([self._raw_weights, w])
        for a in (self._locations, self._normals, self._raw_weights):
            a.setflags(write=False)
        self._bump()

    # -- derived densities ----------------------------------------------------------------------
    def transformed(self, pose: ArrayLike) -> SurfaceDensity:
        """The density moved by a rigid transform ``pose`` (4, 4): ``q'(x, n) = q(T^-1 x, R^T n)``.

        Kernel positions become ``R p + t`` and normals ``R n``; weights, bandwidths, cut and dtype
        are kept. The result is prepared when this density is.
        """
        T = se3.validate_pose(pose)
        if T.shape != (4, 4):
            raise ShapeError(f"transformed() takes one (4, 4) pose, actual shape = {T.shape}")
        out = SurfaceDensity(
            se3.apply(T, self._locations, check=False),
            se3.rotate(T, self._normals, check=False),
            self._loc_h,
            self._ori_h,
            self._raw_weights,
            cut=self._cut,
            dtype=self._dtype,
        )
        if self.is_prepared and self._index is not None:
            out.prepare(cells_per_radius=self._index.cells_per_radius)
        return out

    def kernels(self) -> R3xS2PKernel:
        """All kernels as one :class:`R3xS2PKernel` with ``batch_shape (N,)`` (float64)."""
        return R3xS2PKernel(
            torch.tensor(self._locations),
            torch.tensor(self._normals),
            torch.tensor(self._loc_h, dtype=torch.float64),
            torch.tensor(self._ori_h, dtype=torch.float64),
            validate_args=False,
        )

    def as_distribution(self) -> MixtureSameFamily:
        """The untruncated density as a Pyro ``MixtureSameFamily`` over values ``(..., 6)``."""
        probs = torch.from_numpy(self.weights)
        return MixtureSameFamily(Categorical(probs=probs), self.kernels(), validate_args=False)

    # -- prepared state -------------------------------------------------------------------------
    def prepare(self, *, cells_per_radius: float = DEFAULT_CELLS_PER_RADIUS) -> SurfaceDensity:
        """Build the neighbour index for the current version; returns ``self``.

        Idempotent: a density prepared since its last change is returned as it is (whatever its
        resolution).

        Parameters
        ----------
        cells_per_radius : float
            Grid cells per truncation radius ``cut * loc_h``. Finer cells give tighter candidate
            lists (about 2.2, 1.9 and 1.6 times the kernels actually within the cut at 1.5, 2 and
            3 cells per radius), hence a faster :meth:`log_prob`, at a cost in preparation time and
            memory that grows like its cube.
        """
        if self.is_prepared:
            return self
        resolution = positive(cells_per_radius, "cells_per_radius", "cells per cut radius")
        t0 = time.perf_counter()
        lw, offset = self._shifted_log_weights()
        self._index = build_cell_index(
            self._locations,
            self._normals,
            lw,
            offset,
            self.radius,
            self._cut,
            self._dtype,
            self._version,
            resolution,
        )
        self._prepared_version = self._version
        logger.debug(
            "prepared %r: %d cells, %d candidate pairs in %.1f ms",
            self,
            int(self._index.row_count.shape[0] - 1),
            int(self._index.flat.shape[0] - 1),
            1e3 * (time.perf_counter() - t0),
        )
        return self

    def _shifted_log_weights(self) -> tuple[FloatArray, float]:
        """``log w_j - offset`` (N,) with ``offset = max_j log w_j + kappa``, and the offset."""
        with np.errstate(divide="ignore"):
            lw = np.log(self.weights)
        offset = float(lw.max()) + self.concentration
        return lw - offset, offset

    def _require_index(self) -> CellIndex:
        if self._index is None or self._index.version != self._version:
            if self._prepared_version is None:
                state = f"was never prepared (version {self._version})"
            else:
                state = (
                    f"changed since prepare() (prepared at version {self._prepared_version}, "
                    f"now {self._version})"
                )
            raise DensityNotPreparedError(
                f"this SurfaceDensity {state}; call density.prepare() after building or changing "
                "it, then evaluate"
            )
        return self._index

    # -- evaluation -----------------------------------------------------------------------------
    def _constant(self) -> float:
        """Log normalising constant shared by every kernel: Gaussian times axial vMF.

        The kernel sums use ``log w_j - d^2 / (2 h^2) + kappa |t|``; this adds the rest,
        ``-1.5 log(2 pi h^2) + log(2 kappa / (1 - exp(-2 kappa))) - log(8 pi) - kappa``.
        """
        h, k = self._loc_h, self.concentration
        log_x = float(sphere._log_x_over_one_minus_exp(torch.tensor(2.0 * k, dtype=torch.float64)))
        return -1.5 * (_LOG_2PI + 2.0 * math.log(h)) + log_x - math.log(8.0 * math.pi) - k

    def log_prob(
        self,
        points: ArrayLike | torch.Tensor,
        normals: ArrayLike | torch.Tensor,
        *,
        validate: bool = True,
    ) -> FloatArray:
        """Truncated log density at surface points.

        Parameters
        ----------
        points : (M, 3) array_like
            Query positions (m); any leading shape ``(..., 3)`` works.
        normals : (M, 3) array_like
            Query unit normals, same shape as ``points`` (sign irrelevant).
        validate : bool
            Check for NaN and unit normals (skip on trusted hot paths).

        Returns
        -------
        (M,) float64 ndarray
            ``log q(x, n)`` from the kernels within ``cut * loc_h`` of each point; ``-inf`` where
            there are none.

        Raises
        ------
        DensityNotPreparedError
            :meth:`prepare` was not called after the last change.
        ShapeError, ValidationError
            Bad query arrays.
        """
        index = self._require_index()
        q, n, shape = query_rows(points, normals, validate)
        M = q.shape[0]
        out = np.full(M, -np.inf)
        if M == 0:
            return out.reshape(shape)
        dims = np.asarray(index.dims)
        u = (q - index.lo) / index.cell
        inside = np.all((u >= 0.0) & (u < dims), axis=1)  # False for NaN too
        cq = np.floor(np.where(inside[:, None], u, 0.0)).astype(np.int64)
        key = (cq[:, 0] * dims[1] + cq[:, 1]) * dims[2] + cq[:, 2]
        # numpy's take below: the same entries as fancy indexing, faster
        row = np.where(inside, index.row_of_cell.take(key), -1)
        row = np.where(row < 0, index.row_count.shape[0] - 1, row)  # the empty row
        count = index.row_count.take(row)
        order = np.argsort(count)
        counts = count.take(order)
        first = int(np.searchsorted(counts, 1))
        order = order[first:]
        if order.shape[0] == 0:
            return out.reshape(shape)
        res = indexed_log_sums(
            index,
            q.take(order, 0),
            n.take(order, 0),
            row.take(order),
            counts[first:],
            self._loc_h,
            self.radius,
            self.concentration,
            self._dtype,
        )
        out[order] = res.double().numpy() + (self._constant() + index.offset)
        return out.reshape(shape)

    def log_prob_dense(
        self,
        points: ArrayLike | torch.Tensor,
        normals: ArrayLike | torch.Tensor,
        *,
        validate: bool = True,
    ) -> FloatArray:
        """Exact, untruncated log density by brute force over all ``(M, N)`` pairs (the reference).

        Same arguments and result as :meth:`log_prob`; needs no prepared state. Costs ``O(M N)``.
        """
        q, n, shape = query_rows(points, normals, validate)
        lw, offset = self._shifted_log_weights()
        res = dense_log_sums(
            self._locations, self._normals, lw, q, n, self._loc_h, self.concentration, self._dtype
        )
        return (res.double().numpy() + (self._constant() + offset)).reshape(shape)

    # -- sampling -------------------------------------------------------------------------------
    def sample(
        self, n: int, seed: int | None = None, *, return_index: bool = False
    ) -> tuple[FloatArray, FloatArray] | tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        """Draw ``n`` surface points from the (untruncated) density.

        A kernel is picked with probability equal to its weight, then its position is drawn from the
        Gaussian and its normal from the axial vMF. Needs no prepared state.

        Returns
        -------
        points : (n, 3) float64 ndarray
        normals : (n, 3) float64 ndarray
            Unit vectors.
        index : (n,) int64 ndarray
            Only with ``return_index=True``: the kernel each draw came from.
        """
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise ValidationError(f"n must be a non-negative integer, got {n!r}")
        g = sphere.make_generator(seed)
        cdf = torch.from_numpy(np.cumsum(self._raw_weights))
        u = torch.rand(int(n), generator=g, dtype=torch.float64) * cdf[-1]
        idx = torch.searchsorted(cdf, u, right=True).clamp_(max=len(self) - 1)
        pick = idx.numpy()
        loc = torch.from_numpy(self._locations[pick])  # fancy indexing copies: writable
        pts = loc + self._loc_h * torch.randn(loc.shape, generator=g, dtype=torch.float64)
        nrm = sphere.sample_axial_vmf(
            torch.from_numpy(self._normals[pick]), self.concentration, generator=g
        )
        if return_index:
            return pts.numpy(), nrm.numpy(), idx.numpy()
        return pts.numpy(), nrm.numpy()
