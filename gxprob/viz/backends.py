"""The backends of :func:`gxprob.viz.show`: layers to a plotly figure (interactive, HTML), to a
matplotlib figure (the PNG, drawn from the same layers) and to open3d geometries (a window).

plotly, matplotlib and open3d are imported inside the functions: ``import gxprob`` stays light.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from gxprob.viz.layers import Layer, colorscale, colour_of

__all__ = ["to_matplotlib", "to_open3d", "to_plotly"]

_BAR_X0, _BAR_STEP = 1.0, 0.12
"""Where the first colour bar stands (paper x) and how far each next one moves right."""


def _colour_args(layer: Layer, bar: int | None) -> dict[str, Any]:
    """The marker / mesh colour arguments of a layer: one colour, or values on a colour scale
    (with a colour bar at slot ``bar`` when it has one)."""
    if layer.values is None:
        return {"color": layer.colour}
    lo, hi = layer.limits
    out: dict[str, Any] = {
        "colorscale": colorscale(layer.cmap),
        "cmin": lo,
        "cmax": hi,
        "showscale": bar is not None,
    }
    if bar is not None:
        out["colorbar"] = {
            "title": {"text": layer.colorbar, "side": "top"},
            "x": _BAR_X0 + _BAR_STEP * bar,
            "xanchor": "left",
            "len": 0.75,
            "thickness": 14,
        }
    return out


def _trace(layer: Layer, bar: int | None) -> Any:
    import plotly.graph_objects as go

    x, y, z = layer.xyz.T
    common = {
        "name": layer.name,
        "showlegend": layer.legend,
        "legendgroup": layer.group or layer.name,
        "opacity": layer.opacity,
    }
    if layer.hover is not None:
        common.update(hovertext=list(layer.hover), hoverinfo="text")
    colour = _colour_args(layer, bar)
    if layer.kind == "mesh":
        i, j, k = layer.faces.T
        if layer.values is not None:
            colour = {**colour, "intensity": layer.values, "intensitymode": "vertex"}
        return go.Mesh3d(x=x, y=y, z=z, i=i, j=j, k=k, flatshading=True, **colour, **common)
    if layer.kind == "lines":
        line = {"width": layer.size, **colour}
        if layer.values is not None:
            line["color"] = layer.values
        return go.Scatter3d(x=x, y=y, z=z, mode="lines", line=line, **common)
    marker = {"size": layer.size, **colour}
    if layer.values is not None:
        marker["color"] = layer.values
    return go.Scatter3d(x=x, y=y, z=z, mode="markers", marker=marker, **common)


def _cube(pts: np.ndarray) -> dict[str, Any]:
    """A 3D scene of equal scale on the three axes: one cube around every finite point (so that
    plotly's default camera shows all of it, whatever the object's proportions)."""
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = (pts.min(0), pts.max(0)) if len(pts) else (np.zeros(3), np.ones(3))
    c, r = (lo + hi) / 2.0, max(float((hi - lo).max()) / 2.0, 1e-3) * 1.05
    scene: dict[str, Any] = {"aspectmode": "cube"}
    for k, axis in enumerate("xyz"):
        scene[f"{axis}axis"] = {"range": [c[k] - r, c[k] + r], "title": {"text": f"{axis} (m)"}}
    return scene


def to_plotly(layers: Sequence[Layer], title: str | None = None) -> Any:
    """A ``plotly.graph_objects.Figure`` of the layers: equal axes in metres, a legend, and one
    colour bar for each layer that names one (side by side on the right)."""
    import plotly.graph_objects as go

    traces, bars = [], 0
    for layer in layers:
        bar = None
        if layer.colorbar is not None and layer.values is not None:
            bar, bars = bars, bars + 1
        traces.append(_trace(layer, bar))
    fig = go.Figure(traces)
    fig.update_layout(
        title={"text": title} if title else None,
        scene=_cube(np.concatenate([layer.xyz for layer in layers])),
        legend={"x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.7)", "itemsizing": "constant"},
        margin={"l": 0, "r": 40 + 70 * bars, "t": 40 if title else 10, "b": 0},
        height=650,
    )
    return fig


def _equal_axes(ax: Any, pts: np.ndarray) -> None:
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return
    lo, hi = pts.min(0), pts.max(0)
    c, r = (lo + hi) / 2.0, max(float((hi - lo).max()) / 2.0, 1e-3)
    ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r))
    ax.set_box_aspect((1, 1, 1))
    ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")


def _draw(ax: Any, layer: Layer) -> Any:
    """Draw one layer on a 3D axes; returns a legend handle (or None)."""
    from matplotlib.lines import Line2D
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    rgba = colour_of(layer)
    if layer.kind == "mesh":
        tri = layer.xyz[layer.faces]
        face_rgba = rgba[layer.faces].mean(axis=1)
        ax.add_collection3d(Poly3DCollection(tri, facecolors=face_rgba, edgecolors="none"))
        proxy = Line2D([], [], marker="s", ls="", color=face_rgba[0], markersize=8)
    elif layer.kind == "lines":
        breaks = np.flatnonzero(~np.all(np.isfinite(layer.xyz), axis=1))
        for seg, c in zip(np.split(layer.xyz, breaks), np.split(rgba, breaks), strict=True):
            ok = np.all(np.isfinite(seg), axis=1)
            if ok.sum() >= 2:  # a polyline, coloured by its first point
                ax.plot(*seg[ok].T, color=c[ok][len(c[ok]) // 2], lw=layer.size / 2.0)
        proxy = Line2D([], [], color=rgba[len(rgba) // 2], lw=2)
    else:
        ax.scatter(*layer.xyz.T, c=rgba, s=layer.size**2 / 2.0, depthshade=False, lw=0)
        proxy = Line2D([], [], marker="o", ls="", color=rgba[len(rgba) // 2], markersize=6)
    return proxy if layer.legend else None


def to_matplotlib(layers: Sequence[Layer], title: str | None = None) -> Any:
    """A matplotlib figure (its own Agg canvas) of the same layers: a 3D axes, the legend and a
    colour bar for each layer that names one."""
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    handles, labels = [], []
    for layer in layers:
        proxy = _draw(ax, layer)
        if proxy is not None:
            handles.append(proxy)
            labels.append(layer.name)
        if layer.colorbar is not None and layer.values is not None:
            lo, hi = layer.limits
            sm = ScalarMappable(Normalize(lo, hi), colormaps[layer.cmap])
            fig.colorbar(sm, ax=ax, label=layer.colorbar, shrink=0.7)
    _equal_axes(ax, np.concatenate([layer.xyz for layer in layers]))
    if handles:
        fig.legend(handles, labels, loc="outside lower center", fontsize=8, ncols=2)
    if title:
        ax.set_title(title)
    return fig


def to_open3d(layers: Sequence[Layer]) -> list[Any]:
    """open3d geometries of the layers: point clouds, triangle meshes and line sets, coloured."""
    from gxprob import _lazy

    o3d = _lazy.open3d()
    out: list[Any] = []
    for layer in layers:
        rgb = colour_of(layer)[:, :3]
        if layer.kind == "mesh":
            mesh = o3d.geometry.TriangleMesh(
                o3d.utility.Vector3dVector(layer.xyz), o3d.utility.Vector3iVector(layer.faces)
            )
            mesh.vertex_colors = o3d.utility.Vector3dVector(rgb)
            mesh.compute_vertex_normals()
            out.append(mesh)
        elif layer.kind == "lines":
            ok = np.all(np.isfinite(layer.xyz), axis=1)
            idx = np.flatnonzero(ok[:-1] & ok[1:])
            ls = o3d.geometry.LineSet(
                o3d.utility.Vector3dVector(np.nan_to_num(layer.xyz)),
                o3d.utility.Vector2iVector(np.stack([idx, idx + 1], axis=1)),
            )
            ls.colors = o3d.utility.Vector3dVector(rgb[idx])
            out.append(ls)
        else:
            pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(layer.xyz))
            pcd.colors = o3d.utility.Vector3dVector(rgb)
            out.append(pcd)
    return out
