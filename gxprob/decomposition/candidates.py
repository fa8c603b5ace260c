"""The geometric front half of the decomposition (the graspability paper, sec. 3-4): supervoxels -> contact
pairs (eq. 6-7) -> grasp ellipses (eq. 8-9) of one cloud, with the untrained thresholds or the
learned ones.
"""

from __future__ import annotations

from dataclasses import dataclass

from numpy.typing import ArrayLike

from gxprob.decomposition.contact_pairs import ContactPairs, contact_pairs
from gxprob.decomposition.elevation import UP, PriorLike
from gxprob.decomposition.ellipses import Ellipses, empty_ellipses, fit_ellipses
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.supervoxels import Supervoxels, supervoxels

__all__ = ["Candidates", "candidate_ellipses"]


@dataclass(frozen=True, eq=False)
class Candidates:
    """Supervoxels, contact pairs and ellipses of one cloud; ``reason`` says why it is empty."""

    supervoxels: Supervoxels
    pairs: ContactPairs
    ellipses: Ellipses

    @property
    def reason(self) -> str:
        return self.ellipses.reason


def candidate_ellipses(
    cloud: PointCloud,
    *,
    voxel_size: float = 0.004,
    seed_size: float = 0.02,
    t_colli: float | None = None,
    t_theta: float | None = None,
    elevation_prior: PriorLike = None,
    n_planes: int = 12,
    max_width: float,
    reach: float,
    up: ArrayLike = UP,
    all_planes: bool = False,
) -> Candidates:
    """Supervoxels -> contact pairs (eq. 6-7) -> best ellipse per pair (eq. 8-9) of one cloud.

    ``t_colli``, ``t_theta`` default to the untrained values of :mod:`.contact_pairs`. The
    sections are cut from the supervoxels' voxel cloud. ``all_planes`` keeps every candidate plane
    of each pair (:func:`fit_ellipses`).
    """
    sv = supervoxels(cloud, voxel_size, seed_size)
    kw = {}
    if t_colli is not None:
        kw["t_colli"] = t_colli
    if t_theta is not None:
        kw["t_theta"] = t_theta
    cp = contact_pairs(sv, max_width=max_width, **kw)
    if cp.is_empty:
        return Candidates(sv, cp, empty_ellipses(cp.reason))
    el = fit_ellipses(
        sv.voxel_points, cp, elevation_prior=elevation_prior, n_planes=n_planes,
        reach=reach, viewpoint=cloud.viewpoint, up=up, all_planes=all_planes,
    )  # fmt: skip
    return Candidates(sv, cp, el)
