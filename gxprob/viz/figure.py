""":func:`show`: one call that draws clouds, grasps, objects of a knowledge base, decompositions and
trial results, and :class:`Shown`, what it returns: inline in Jupyter (plotly), ``save("x.html")``
(plotly.js inside the file: it opens offline), ``save("x.png")`` (matplotlib, from the same
geometry), or an open3d window.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gxprob.errors import DependencyError, ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.grasp import Grasp, GraspSet
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.viz import items as draw
from gxprob.viz.backends import to_matplotlib, to_open3d, to_plotly
from gxprob.viz.layers import Layer

__all__ = ["Shown", "show"]

logger = logging.getLogger(__name__)
_PLOTLYJS_SENT = False  # the first inline figure of a process carries plotly.js for the others


def _loaded(module: str, name: str) -> type | None:
    """The class ``module.name`` if its module is imported, else None (an object of a class whose
    module was never imported cannot be an instance of it; nothing heavy is imported to check)."""
    mod = sys.modules.get(module)
    return getattr(mod, name, None) if mod is not None else None


def _is(item: object, module: str, name: str) -> bool:
    cls = _loaded(module, name)
    return cls is not None and isinstance(item, cls)


class Shown:
    """A figure of :func:`show`: displays itself inline in Jupyter, saves to HTML or PNG.

    Attributes
    ----------
    layers : tuple of Layer
        The geometry drawn (points, hand meshes, lines), the same for every backend.
    title : str or None
    """

    def __init__(self, layers: Sequence[Layer], title: str | None = None) -> None:
        self.layers = tuple(layers)
        self.title = title
        self._figure: Any = None

    @property
    def figure(self) -> Any:
        """The ``plotly.graph_objects.Figure`` (built on first use)."""
        if self._figure is None:
            self._figure = to_plotly(self.layers, self.title)
        return self._figure

    def to_html(self, *, include_plotlyjs: bool = True, full_html: bool = True) -> str:
        """The figure as HTML; with ``include_plotlyjs`` plotly.js is inside (no network needed)."""
        return self.figure.to_html(include_plotlyjs=include_plotlyjs, full_html=full_html)

    def to_matplotlib(self) -> Any:
        """The same geometry as a matplotlib figure (its own Agg canvas, no window)."""
        return to_matplotlib(self.layers, self.title)

    def to_open3d(self) -> list[Any]:
        """The same geometry as open3d point clouds, triangle meshes and line sets."""
        return to_open3d(self.layers)

    def save(self, path: str | os.PathLike[str], *, dpi: int = 150) -> Path:
        """Write the figure: ``.html`` (interactive, plotly.js inline, opens offline) or ``.png``
        / ``.svg`` / ``.pdf`` (matplotlib).

        The static formats are drawn by matplotlib from the same layers rather than by plotly's
        kaleido exporter, which needs a Chrome or Chromium this package cannot count on; the
        picture is matplotlib's 3D view of the same points, hands and lines, with the legend and
        colour bars.
        """
        out = Path(path)
        suffix = out.suffix.lower()
        if suffix not in (".html", ".htm", ".png", ".svg", ".pdf"):
            raise ValidationError(
                f"save() writes .html, .png, .svg or .pdf, got {out.name!r}; give one of those"
            )
        out.parent.mkdir(parents=True, exist_ok=True)
        if suffix in (".html", ".htm"):
            out.write_text(self.to_html(include_plotlyjs=True), encoding="utf-8")
        else:
            self.to_matplotlib().savefig(out, dpi=dpi)
        logger.info("wrote %s", out)
        return out

    def _repr_mimebundle_(self, include: Any = None, exclude: Any = None) -> dict[str, Any]:
        """Jupyter's display: plotly's own mime type (JupyterLab) and HTML for everything else
        (classic notebooks, nbconvert, the docs); the first HTML of a process carries plotly.js."""
        import json

        global _PLOTLYJS_SENT
        first = not _PLOTLYJS_SENT
        _PLOTLYJS_SENT = True
        html = self.to_html(include_plotlyjs=first, full_html=False)
        return {
            "application/vnd.plotly.v1+json": json.loads(self.figure.to_json()),
            "text/html": html,
            "text/plain": repr(self),
        }

    def __repr__(self) -> str:
        names = ", ".join(layer.name for layer in self.layers if layer.legend)
        return f"Shown({len(self.layers)} layers: {names})"


def _plan(
    items: Sequence[Any],
    kb: Any,
    task: str | None,
    gripper: GripperSpec | None,
    opts: dict[str, int],
    max_grasps: int,
) -> tuple[list[Callable[[bool], list[Layer]]], bool]:
    """One builder a drawable item (called with whether clouds take a colour bar), and whether
    any item has a colour bar of its own."""
    builders: list[Callable[[bool], list[Layer]]] = []
    coloured = False
    current = kb
    for item in items:
        hand = gripper or (current.gripper if current is not None else DEFAULT_GRIPPER)
        if _is(item, "gxprob.knowledge.base", "KnowledgeBase"):
            current = item
        elif isinstance(item, str | int) or _is(item, "gxprob.knowledge.records", "ObjectRecord"):
            if current is None:
                raise ValidationError(
                    f"{item!r} names an object of a knowledge base: pass the knowledge base "
                    "first, show(kb, obj), or show(obj, kb=kb)"
                )
            builders.append(
                lambda _, k=current, o=item: draw.object_layers(k, o, task=task, **opts)
            )
            coloured = True
        elif isinstance(item, PointCloud):
            builders.append(lambda c, it=item: draw.cloud_layers(it, by_height=c, **opts))
        elif isinstance(item, GraspSet):
            builders.append(
                lambda _, it=item, h=hand: draw.grasp_set_layers(it, h, max_grasps=max_grasps)
            )
            coloured = True
        elif isinstance(item, Grasp):
            builders.append(lambda _, it=item, h=hand: draw.grasp_layers(it, h))
        elif _is(item, "gxprob.decomposition.result", "Decomposition"):
            builders.append(lambda _, it=item: draw.decomposition_layers(it, gripper, **opts))
        elif _is(item, "gxprob.sim.result", "TrialResult"):
            builders.append(lambda _, it=item, h=hand: draw.trial_layers(it, h))
        else:
            raise ValidationError(
                f"show() draws a PointCloud, a GraspSet, a Grasp, a Decomposition, a TrialResult "
                f"or an object of a knowledge base (show(kb, name)); got {type(item).__name__}"
            )
    return builders, coloured


def show(
    *items: Any,
    kb: Any = None,
    task: str | None = None,
    gripper: GripperSpec | None = None,
    title: str | None = None,
    backend: str = "plotly",
    max_points: int = 20000,
    max_grasps: int = 20,
    seed: int = 0,
) -> Shown | list[Any]:
    """Draw any mix of clouds, grasps, knowledge-base objects, decompositions and trial results.

    ``show(cloud, plans)`` draws a cloud with its planned grasps; ``show(kb, "salt cylinder",
    task="pour")`` an object's latest view with its main axis, admissible range and t(y) as colour;
    ``show(decomposition)`` the regions; ``show(result)`` a trial. In Jupyter the result displays
    itself (plotly, interactive, offline); ``.save("x.html")`` / ``.save("x.png")`` write it.

    Parameters
    ----------
    *items
        :class:`~gxprob.geometry.pointcloud.PointCloud` (coloured by height, or grey beside
        something with a colour scale of its own), :class:`~gxprob.grasp.GraspSet` (the hand
        at the best ``max_grasps``, coloured by score; prototype and fraction on hover),
        :class:`~gxprob.grasp.Grasp`, :class:`~gxprob.decomposition.result.Decomposition`
        (regions in distinct colours, ``p(g|c)`` in the legend), :class:`gxprob.sim.TrialResult`
        (the executed pose, green on success, red on failure), a
        :class:`~gxprob.knowledge.base.KnowledgeBase` followed by objects of it (names, ids or
        records).
    kb : KnowledgeBase, optional
        The knowledge base of objects given without one before them.
    task : str, optional
        Colour knowledge-base objects by this task's constraint t(y) along the main axis (else by
        the main-axis fraction) and mark the inferred grasp height.
    gripper : GripperSpec, optional
        The hand drawn at grasps: the knowledge base's when one is given, else
        :data:`gxprob.hand.DEFAULT_GRIPPER`; a decomposition draws its own.
    title : str, optional
    backend : {"plotly", "open3d"}
        ``"open3d"`` opens an open3d window (needs a display) and returns its geometries.
    max_points : int
        Points drawn per cloud (a seeded subset beyond: ``seed``).
    max_grasps : int
        Best grasps drawn of a grasp set.
    seed : int
        Seed of the point subsets.

    Returns
    -------
    Shown, or list of open3d geometries for ``backend="open3d"``

    Raises
    ------
    ValidationError
        An item of no drawable kind, an object name without a knowledge base, a bad option.
    DependencyError
        ``backend="open3d"`` without a display.
    """
    if not items:
        raise ValidationError("show() needs something to draw: a cloud, grasps, an object, ...")
    if backend not in ("plotly", "open3d"):
        raise ValidationError(f"backend is 'plotly' or 'open3d', got {backend!r}")
    for name, value in (("max_points", max_points), ("max_grasps", max_grasps)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ValidationError(f"{name} must be a positive integer, got {value!r}")
    opts = {"max_points": int(max_points), "seed": int(seed)}
    builders, coloured = _plan(items, kb, task, gripper, opts, int(max_grasps))
    if not builders:
        raise ValidationError("show() got a knowledge base but no object of it: show(kb, name)")
    layers = [layer for build in builders for layer in build(not coloured)]
    shown = Shown(layers, title)
    if backend == "plotly":
        return shown
    if not os.environ.get("DISPLAY") and sys.platform.startswith("linux"):
        raise DependencyError(
            "backend='open3d' opens a window, and there is no display (DISPLAY is unset); use "
            "the default plotly backend, .save('x.html'), or Shown.to_open3d() for the geometries"
        )
    from gxprob import _lazy

    geometries = shown.to_open3d()
    _lazy.open3d().visualization.draw_geometries(geometries, window_name=title or "gxprob")
    return geometries
