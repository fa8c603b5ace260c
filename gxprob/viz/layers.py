"""The geometry every backend of :func:`gxprob.viz.show` draws: :class:`Layer`, a set of points,
triangles or polylines with its colours, legend entry and hover text, and the hand as triangles.

A layer holds only numbers and text: the plotly, matplotlib and open3d backends each turn the same
layers into their own objects, so a PNG and the interactive HTML show the same geometry.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ValidationError
from gxprob.hand import GripperSpec, hand_boxes

__all__ = [
    "BOX_FACES",
    "REGION_COLOURS",
    "Layer",
    "colorscale",
    "colour_of",
    "hand_mesh",
    "polylines",
]

FloatArray = NDArray[np.float64]

REGION_COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#17becf",
    "#bcbd22",
    "#7f7f7f",
)
"""Distinct colours, one a region (matplotlib's tab10; the grey one last): a region past the tenth
takes the colours again, in the same order."""

_CORNER_BITS = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], float)
"""(8, 3): corner ``i`` of a box has x, y, z from bits 0, 1, 2 of ``i`` (0: lower, 1: upper)."""

BOX_FACES = np.array(
    [
        [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5], [0, 1, 5], [0, 5, 4],
        [2, 6, 7], [2, 7, 3], [0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6],
    ],
    dtype=np.int64,
)  # fmt: skip
"""(12, 3): the triangles of a box on its corners (:data:`_CORNER_BITS`), normals outwards."""


@dataclass(frozen=True, eq=False)
class Layer:
    """One drawable of a figure.

    Attributes
    ----------
    kind : {"points", "mesh", "lines"}
        Markers at ``xyz``; triangles ``faces`` on the vertices ``xyz``; polylines through ``xyz``,
        broken at rows of NaN.
    name : str
        Legend entry (shown when ``legend``).
    xyz : (N, 3) float64
        Points, vertices or polyline points (m, world frame).
    faces : (F, 3) int64 or None
        Triangles of a mesh.
    colour : str or None
        One colour (``"#rrggbb"``) for the whole layer, when ``values`` is None.
    values : (N,) float64 or None
        A scalar per point or vertex, coloured through ``cmap`` over ``clim``.
    cmap : str
        A matplotlib colormap name (the plotly colour scale is built from it).
    clim : (float, float) or None
        The values at the two ends of the colour scale (the values' range when None).
    colorbar : str or None
        Title of the layer's colour bar; None: no colour bar.
    hover : tuple of str or None
        Text per point or vertex, shown on hover.
    size : float
        Marker size (points) or line width (lines), in pixels.
    opacity : float
        In (0, 1].
    legend : bool
        Whether the layer has a legend entry.
    group : str or None
        Layers of one group share their legend entry (plotly's legend group).
    """

    kind: Literal["points", "mesh", "lines"]
    name: str
    xyz: FloatArray
    faces: NDArray[np.int64] | None = None
    colour: str | None = None
    values: FloatArray | None = None
    cmap: str = "viridis"
    clim: tuple[float, float] | None = None
    colorbar: str | None = None
    hover: tuple[str, ...] | None = None
    size: float = 2.0
    opacity: float = 1.0
    legend: bool = True
    group: str | None = None

    def __post_init__(self) -> None:
        xyz = np.asarray(self.xyz, dtype=np.float64).reshape(-1, 3)
        object.__setattr__(self, "xyz", xyz)
        if self.values is not None:
            v = np.asarray(self.values, dtype=np.float64).reshape(-1)
            if v.shape != (len(xyz),):
                raise ValidationError(f"a layer needs one value a point: {v.shape} for {len(xyz)}")
            object.__setattr__(self, "values", v)
        if self.colour is None and self.values is None:
            object.__setattr__(self, "colour", "#808080")

    @property
    def limits(self) -> tuple[float, float]:
        """The colour scale's ends: ``clim``, else the finite values' range."""
        if self.clim is not None:
            return float(self.clim[0]), float(self.clim[1])
        v = self.values[np.isfinite(self.values)] if self.values is not None else np.zeros(1)
        lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
        return (lo, hi) if hi > lo else (lo - 0.5, lo + 0.5)


def hand_mesh(
    poses: ArrayLike, widths: ArrayLike, gripper: GripperSpec
) -> tuple[FloatArray, NDArray[np.int64]]:
    """The hand of :func:`gxprob.hand.hand_boxes` at each pose, as triangles.

    Parameters
    ----------
    poses : (k, 4, 4) array_like
        Grasp frames in the world frame.
    widths : (k,) array_like
        Openings (m); NaN opens to the gripper's stroke.
    gripper : GripperSpec

    Returns
    -------
    vertices : (k * 24, 3) float64
        Grasp ``i``'s vertices are rows ``24 i`` to ``24 i + 23``: 8 corners of the palm, of the
        right finger and of the left finger, corner ``c`` of box ``b`` at row ``24 i + 8 b + c``.
    faces : (k * 36, 3) int64
        12 triangles a box.
    """
    T = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    w = np.asarray(widths, dtype=np.float64).reshape(-1)
    w = np.where(np.isnan(w), gripper.stroke, w)
    boxes = hand_boxes(gripper, w)  # (k, 3, 2, 3)
    lo, hi = boxes[:, :, 0, None, :], boxes[:, :, 1, None, :]
    local = lo + (hi - lo) * _CORNER_BITS  # (k, 3, 8, 3)
    world = np.einsum("kij,kbcj->kbci", T[:, :3, :3], local) + T[:, None, None, :3, 3]
    k = len(T)
    faces = BOX_FACES[None, :, :] + 8 * np.arange(3 * k)[:, None, None]
    return world.reshape(-1, 3), faces.reshape(-1, 3)


def polylines(curves: ArrayLike) -> FloatArray:
    """``(M, K, 3)`` curves as one ``(M * (K + 1), 3)`` polyline broken by NaN rows."""
    c = np.asarray(curves, dtype=np.float64).reshape(-1, np.shape(curves)[-2], 3)
    gap = np.full((len(c), 1, 3), np.nan)
    return np.concatenate([c, gap], axis=1).reshape(-1, 3)


def colorscale(cmap: str, n: int = 11) -> list[list[float | str]]:
    """A plotly colour scale sampled from the matplotlib colormap ``cmap`` at ``n`` stops."""
    from matplotlib import colormaps

    m = colormaps[cmap]
    stops = np.linspace(0.0, 1.0, n)
    return [
        [float(s), "rgb({:.0f},{:.0f},{:.0f})".format(*(255 * np.asarray(m(s)[:3])))] for s in stops
    ]


def colour_of(layer: Layer) -> NDArray[np.float64]:
    """``(N, 4)`` RGBA in [0, 1] of every point of ``layer`` (its colour, or its values mapped)."""
    from matplotlib import colormaps
    from matplotlib.colors import to_rgba

    n = len(layer.xyz)
    if layer.values is None:
        return np.tile(np.asarray(to_rgba(layer.colour, layer.opacity)), (n, 1))
    lo, hi = layer.limits
    t = np.clip((layer.values - lo) / (hi - lo), 0.0, 1.0)
    rgba = np.asarray(colormaps[layer.cmap](np.nan_to_num(t)), dtype=np.float64)
    rgba[:, 3] = layer.opacity
    return rgba
