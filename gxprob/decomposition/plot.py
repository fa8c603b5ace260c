"""Figures of a decomposition, like the paper's Fig. 2 and Fig. 8 (matplotlib, Agg canvas).

:func:`plot_decomposition` draws the cloud with each region (its points and ellipses) in a colour
of its own, a legend naming each region's ``p(g | c)``, and the gripper pose of the best region.
:func:`plot_stages` draws the stages of Fig. 8 side by side: the input cloud, the supervoxel
normals, the candidate contact lines (colour bar: their score), every fitted ellipse (colour bar:
``p(g | c)`` of its cluster) and the regions after overlap removal (legend).
Figures are built on their own Agg canvas (``matplotlib.figure.Figure``), so no global backend is
switched and no window opens; :func:`save` writes one to a file.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gxprob.decomposition.decompose import Decomposition
from gxprob.decomposition.ellipses import Ellipses
from gxprob.errors import ValidationError
from gxprob.grasp import Grasp
from gxprob.hand import GripperSpec

__all__ = ["ellipse_curves", "plot_decomposition", "plot_stages", "save"]

FloatArray = NDArray[np.float64]
_MAX_POINTS = 6000  # points drawn per panel (a seeded subset beyond)
_ELLIPSE_SAMPLES = 48


def _figure(n_panels: int, size: float = 4.0) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size * n_panels, size), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _subset(n: int, seed: int = 0) -> NDArray[np.int64]:
    if n <= _MAX_POINTS:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, _MAX_POINTS, replace=False))


def _equal_axes(ax: Any, pts: FloatArray) -> None:
    if len(pts) == 0:
        return
    lo, hi = pts.min(0), pts.max(0)
    c, r = (lo + hi) / 2.0, max(float((hi - lo).max()) / 2.0, 1e-3)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")


def ellipse_curves(el: Ellipses) -> FloatArray:
    """``(M, K, 3)`` points on each ellipse's outline (``K`` = 49, closed)."""
    t = 2.0 * math.pi * np.arange(_ELLIPSE_SAMPLES + 1) / _ELLIPSE_SAMPLES
    u, v = el.axes[:, 0], el.axes[:, 1]
    return (
        el.centre[:, None]
        + (el.a[:, None] * np.cos(t))[..., None] * u[:, None]
        + (el.b[:, None] * np.sin(t))[..., None] * v[:, None]
    )


def _draw_ellipses(ax: Any, el: Ellipses, colours: Any, width: float = 1.5) -> None:
    for curve, colour in zip(ellipse_curves(el), colours, strict=True):  # a few dozen curves
        ax.plot(curve[:, 0], curve[:, 1], curve[:, 2], color=colour, lw=width)


def _draw_gripper(ax: Any, grasp: Grasp, gripper: GripperSpec) -> None:
    """The grasp frame (x red, y green, z blue) and the two fingers as lines."""
    T = grasp.pose
    o = T[:3, 3]
    length = gripper.finger_length
    for k, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
        e = o + length * T[:3, k]
        ax.plot([o[0], e[0]], [o[1], e[1]], [o[2], e[2]], color=colour, lw=2.5)
    tip, back = gripper.pad_depth / 2.0, gripper.pad_depth / 2.0 - gripper.finger_length
    for side in (-1.0, 1.0):
        base = o + side * grasp.width / 2.0 * T[:3, 0]
        a, b = base + back * T[:3, 2], base + tip * T[:3, 2]
        ax.plot([a[0], b[0]], [a[1], b[1]], [a[2], b[2]], color="black", lw=4)
    palm = np.stack([o + s * grasp.width / 2.0 * T[:3, 0] + back * T[:3, 2] for s in (-1.0, 1.0)])
    ax.plot(palm[:, 0], palm[:, 1], palm[:, 2], color="black", lw=4)


def _check(decomposition: object) -> Decomposition:
    if not isinstance(decomposition, Decomposition):
        raise ValidationError(
            f"expected a Decomposition (from decompose()), got {type(decomposition).__name__}"
        )
    return decomposition


def _region_colours(n: int, cmap: str = "tab10") -> list[Any]:
    """``n`` distinct colours of a qualitative colormap (cycled past its size)."""
    from matplotlib import colormaps

    m = colormaps[cmap]
    size = getattr(m, "N", 10)
    return [m(i % size) for i in range(n)]


def _legend_handle(colour: Any, kind: str = "o") -> Any:
    from matplotlib.lines import Line2D

    if kind == "-":
        return Line2D([], [], color=colour, lw=3)
    return Line2D([], [], marker=kind, ls="", color=colour, markersize=6)


def _draw_regions(
    ax: Any, d: Decomposition, colours: list[Any], size: float
) -> tuple[list[Any], list[str]]:
    """Each region's points and ellipses in its colour; returns the legend handles and labels."""
    handles, labels = [], []
    for i, (region, c) in enumerate(zip(d.regions, colours, strict=True)):
        sub = region.points[_subset(len(region.points))]
        ax.scatter(*sub.T, s=size, color=c, depthshade=False)
        _draw_ellipses(ax, region.ellipses, [c] * len(region.ellipses))
        handles.append(_legend_handle(c))
        labels.append(f"region {i + 1}: p(g|c) = {region.probability:.2f}")
    return handles, labels


def _colourbar(fig: Any, ax: Any, cmap: str, label: str, lim: tuple[float, float]) -> None:
    """A horizontal colour bar under a 3D panel, inside its axes (the figure keeps its panels)."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    cax = ax.inset_axes((0.15, -0.2, 0.7, 0.035))
    sm = ScalarMappable(Normalize(*lim), colormaps[cmap])
    fig.colorbar(sm, cax=cax, orientation="horizontal", label=label)


def plot_decomposition(
    decomposition: Decomposition,
    *,
    gripper: GripperSpec | None = None,
    title: str | None = None,
    cmap: str = "tab10",
) -> Any:
    """Fig. 2: the cloud, each region in a colour of its own (``cmap``, a qualitative colormap)
    with its ellipses, a legend of the regions' ``p(g | c)``, and the best grasp.

    ``gripper`` is the hand drawn at the grasp: the one the decomposition was made for
    (``decomposition.gripper``) when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    d = _check(decomposition)
    fig = _figure(1, 6.0)
    ax = fig.add_subplot(projection="3d")
    pts = d.cloud.points
    idx = _subset(len(pts))
    ax.scatter(*pts[idx].T, s=1, color="0.75", depthshade=False)
    handles, labels = _draw_regions(ax, d, _region_colours(len(d.regions), cmap), 3)
    hand = gripper if gripper is not None else d.gripper
    if d.grasp is not None and hand is not None:
        _draw_gripper(ax, d.grasp, hand)
        handles.append(_legend_handle("black", "-"))
        labels.append("gripper at region 1 (frame: x red, y green, z blue)")
    handles.insert(0, _legend_handle("0.75"))
    labels.insert(0, f"cloud ({len(pts)} points)")
    _equal_axes(ax, pts)
    ax.legend(handles, labels, loc="upper left", fontsize=7, framealpha=0.8)
    label = f"{len(d)} regions" if d.regions else f"no region: {d.reason[:60]}"
    ax.set_title(title or label)
    return fig


def plot_stages(decomposition: Decomposition, *, cmap: str = "viridis") -> Any:
    """Fig. 8: input cloud, supervoxel normals, candidate contact lines by their score, fitted
    ellipses by ``p(g | c)`` of their cluster (grey: not graspable; ``cmap`` with a colour bar
    each), regions after overlap removal (a colour and a legend entry each).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib import colormaps

    d = _check(decomposition)
    fig = _figure(5)
    pts = d.cloud.points
    idx = _subset(len(pts))
    axes = [fig.add_subplot(1, 5, k + 1, projection="3d") for k in range(5)]
    titles = ("input", "supervoxel normals", "contact pairs", "grasp ellipses", "regions")
    for ax, title in zip(axes, titles, strict=True):
        ax.scatter(*pts[idx].T, s=0.5, color="0.7", depthshade=False)
        ax.set_title(title)
        _equal_axes(ax, pts)
    colours = colormaps[cmap]
    cand = d.candidates
    if cand is not None and not cand.supervoxels.is_empty:
        sv = cand.supervoxels
        ax, n = axes[1], 0.6 * sv.seed_size
        ax.quiver(*sv.centroids.T, *(n * sv.normals).T, color="tab:blue", lw=0.8)
    if cand is not None and not cand.pairs.is_empty:
        segs = cand.pairs.points
        for seg, s in zip(segs, cand.pairs.score, strict=True):  # one line per contact pair
            axes[2].plot(*seg.T, color=colours(float(s)), lw=1.0)
        _colourbar(fig, axes[2], cmap, "contact-pair score", (0.0, 1.0))
    if cand is not None and not cand.ellipses.is_empty:
        p = np.full(len(cand.ellipses), np.nan)
        probs = {r.cluster: r.probability for r in d.regions}
        ok = d.cluster >= 0
        p[ok] = [probs.get(int(c), np.nan) for c in d.cluster[ok]]
        cols = [colours(float(v)) if np.isfinite(v) else "0.4" for v in p]
        _draw_ellipses(axes[3], cand.ellipses, cols, width=1.0)
        _colourbar(fig, axes[3], cmap, "p(g|c) of the cluster (grey: not graspable)", (0.0, 1.0))
    handles, labels = _draw_regions(axes[4], d, _region_colours(len(d.regions)), 2)
    if d.grasp is not None and d.gripper is not None:
        _draw_gripper(axes[4], d.grasp, d.gripper)
        handles.append(_legend_handle("black", "-"))
        labels.append("gripper at region 1")
    if handles:
        axes[4].legend(handles, labels, loc="upper left", fontsize=6, framealpha=0.8)
    return fig


def save(fig: Any, path: str | Path, dpi: int = 120) -> Path:
    """Write a figure of this module to ``path`` (PNG, SVG or PDF by the suffix)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out
