"""What :func:`gxprob.viz.show` draws of each kind of input, as :class:`~gxprob.viz.layers.Layer`.

One function a kind: a point cloud, a grasp set (the hand of :func:`gxprob.hand.hand_boxes` at
each grasp, coloured by score), a single grasp, an object of a knowledge base (its latest view, its
main axis, the admissible range and the task constraint t(y) along the axis), a decomposition
(regions in distinct colours, ``p(g | c)`` in the legend) and a trial result (the executed pose and
its outcome).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.grasp import Grasp, GraspSet
from gxprob.hand import GripperSpec
from gxprob.viz.layers import REGION_COLOURS, Layer, hand_mesh, polylines

__all__ = [
    "cloud_layers",
    "decomposition_layers",
    "grasp_layers",
    "grasp_set_layers",
    "object_layers",
    "subset",
    "trial_layers",
]

FloatArray = NDArray[np.float64]
SUCCESS, FAILURE = "#2ca02c", "#d62728"


def subset(n: int, max_points: int, seed: int = 0) -> NDArray[np.int64]:
    """Indices of at most ``max_points`` of ``n`` points: all of them, or a seeded sorted subset."""
    if n <= max_points:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, max_points, replace=False))


def cloud_layers(
    cloud: PointCloud,
    *,
    by_height: bool,
    max_points: int,
    seed: int = 0,
    name: str = "point cloud",
) -> list[Layer]:
    """The cloud's points: coloured by height z with a colour bar (``by_height``), else grey."""
    pts = cloud.points[subset(len(cloud), max_points, seed)]
    if not by_height:
        return [Layer("points", f"{name} ({len(cloud)} points)", pts, colour="#9a9a9a", size=2)]
    return [
        Layer(
            "points",
            f"{name} ({len(cloud)} points)",
            pts,
            values=pts[:, 2],
            cmap="viridis",
            colorbar="height z (m)",
            size=2,
        )
    ]


def grasp_set_layers(
    grasps: GraspSet, gripper: GripperSpec, *, max_grasps: int, name: str = "planned grasps"
) -> list[Layer]:
    """The best ``max_grasps`` grasps: the hand at each, coloured by score (a colour bar), and
    each grasp centre as a marker; hovering names the rank, score, prototype and fraction."""
    if len(grasps) == 0:
        raise ValidationError("the grasp set is empty: there is no grasp to draw")
    shown = grasps[: max(1, int(max_grasps))]
    k = len(shown)
    vertices, faces = hand_mesh(shown.poses, np.full(k, shown.width), gripper)
    text = tuple(
        f"grasp {i + 1}: score {shown.scores[i]:.3g} (f1 {shown.f1[i]:.3g}, f2 "
        f"{shown.f2[i]:.3g})<br>prototype {int(shown.prototypes[i])}, fraction "
        f"{shown.fractions[i]:.2f}"
        for i in range(k)
    )
    finite = shown.scores[np.isfinite(shown.scores)]
    clim = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    label = f"{name} (best {k} of {len(grasps)})" if k < len(grasps) else f"{name} ({k})"
    return [
        Layer(
            "mesh",
            label,
            vertices,
            faces=faces,
            values=np.repeat(shown.scores, 24),
            cmap="viridis",
            clim=clim if clim[1] > clim[0] else None,
            colorbar="score f1·f2",
            hover=tuple(t for t in text for _ in range(24)),
            opacity=0.6,
            group=name,
        ),
        Layer(
            "points",
            f"{name}: centres",
            shown.positions,
            values=shown.scores,
            cmap="viridis",
            clim=clim if clim[1] > clim[0] else None,
            hover=text,
            size=5,
            legend=False,
            group=name,
        ),
    ]


def grasp_layers(grasp: Grasp, gripper: GripperSpec, *, name: str = "grasp") -> list[Layer]:
    """One grasp: the hand at its pose, in one colour."""
    vertices, faces = hand_mesh(grasp.pose[None], [grasp.width], gripper)
    score = "" if np.isnan(grasp.score) else f", score {grasp.score:.3g}"
    text = (
        f"{name}{score}<br>width {gripper.stroke if np.isnan(grasp.width) else grasp.width:.3f} m"
    )
    return [
        Layer(
            "mesh",
            name,
            vertices,
            faces=faces,
            colour="#404040",
            opacity=0.7,
            hover=(text,) * len(vertices),
        )
    ]


def _object_colour(kb: Any, record: Any, task: str | None, fractions: FloatArray) -> dict:
    """Values, colour map and colour-bar title of the points and axis of ``record``."""
    if task is None:
        return {"values": fractions, "cmap": "viridis", "clim": (0.0, 1.0),
                "colorbar": "fraction of the main axis"}  # fmt: skip
    tc = kb.task_constraint(task)
    t = np.exp(tc.log_prob(fractions))
    return {"values": t, "cmap": "plasma", "clim": (0.0, float(np.max(t)) or 1.0),
            "colorbar": f"t(y) for {task}"}  # fmt: skip


def object_layers(
    kb: Any, obj: Any, *, task: str | None, max_points: int, seed: int = 0
) -> list[Layer]:
    """An object of a knowledge base: its latest view (coloured by t(y) of each point's fraction
    for ``task``, else by the fraction), the main axis coloured the same way, the ends of the
    admissible range and, with a task, the inferred grasp height."""
    record = kb.object(obj)
    view = kb.view(record)
    frame = record.frame
    pts = view.points[subset(len(view), max_points, seed)]
    frac = frame.fraction(pts)
    y = np.linspace(0.0, 1.0, 101)
    axis = frame.position_at(y)
    point_colour = _object_colour(kb, record, task, frac)
    axis_colour = _object_colour(kb, record, task, y)
    axis_colour["clim"] = point_colour["clim"]
    what = point_colour["colorbar"]
    hover = tuple(
        f"fraction {f:.2f}, {what} {v:.3g}" for f, v in zip(y, axis_colour["values"], strict=True)
    )
    lo, hi = record.admissible_fractions(kb.gripper)
    layers = [
        Layer("points", f"{record.name}: latest view ({len(view)} points)", pts, size=2,
              **point_colour),
        Layer("lines", f"main axis ({frame.length:.3f} m), 0 = bottom", axis, size=8,
              hover=hover, **{**axis_colour, "colorbar": None}),
        Layer("points", f"admissible range [{lo:.2f}, {hi:.2f}]", frame.position_at([lo, hi]),
              colour="#000000", size=7,
              hover=(f"admissible from {lo:.2f}", f"admissible to {hi:.2f}")),
    ]  # fmt: skip
    if task is not None:
        f = kb.infer_fraction(record, task)
        layers.append(
            Layer("points", f"inferred grasp height for {task}: {f:.2f}",
                  frame.position_at([f]), colour="#00c0ff", size=10,
                  hover=(f"{task}: fraction {f:.2f}",))
        )  # fmt: skip
    return layers


def decomposition_layers(
    d: Any, gripper: GripperSpec | None, *, max_points: int, seed: int = 0
) -> list[Layer]:
    """A decomposition: the cloud in grey, each region's points and ellipses in a colour of its
    own with ``p(g | c)`` in the legend, and the hand at the best region's grasp."""
    from gxprob.decomposition.plot import ellipse_curves

    layers = cloud_layers(d.cloud, by_height=False, max_points=max_points, seed=seed,
                          name="cloud")  # fmt: skip
    for i, region in enumerate(d.regions):
        colour = REGION_COLOURS[i % len(REGION_COLOURS)]
        name = f"region {i + 1}: p(g|c) = {region.probability:.2f}"
        pts = region.points[subset(len(region.points), max_points, seed)]
        layers.append(Layer("points", name, pts, colour=colour, size=3, group=name,
                            hover=(f"{name}, cluster {region.cluster}",) * len(pts)))  # fmt: skip
        if len(region.ellipses):
            curves = polylines(ellipse_curves(region.ellipses))
            layers.append(Layer("lines", f"{name}: ellipses", curves, colour=colour, size=3,
                                legend=False, group=name))  # fmt: skip
    hand = gripper if gripper is not None else d.gripper
    if d.grasp is not None and hand is not None:
        layers += grasp_layers(d.grasp, hand, name="grasp of region 1")
    return layers


def trial_layers(result: Any, gripper: GripperSpec) -> list[Layer]:
    """A trial: the hand at the executed pose, green on success and red on failure (the stage in
    the legend), and, when execution noise moved it, the requested pose as a faint ghost."""
    executed = result.grasp_pose if result.executed is None else np.asarray(result.executed)
    outcome = "success" if result.success else f"failed at {result.stage}"
    what = " ".join(v for v in (result.object_name, result.task) if v)
    name = f"trial{' of ' + what if what else ''}: {outcome}"
    facts = [outcome, f"width {result.width:.3f} m"]
    if result.lift_height is not None:
        facts.append(f"lifted {result.lift_height:.3f} m")
    if result.slip is not None:
        facts.append(f"slip {result.slip:.3f} m")
    text = "<br>".join(facts)
    vertices, faces = hand_mesh(executed[None], [result.width], gripper)
    layers = [
        Layer("mesh", f"{name} (executed pose)", vertices, faces=faces,
              colour=SUCCESS if result.success else FAILURE, opacity=0.8,
              hover=(text,) * len(vertices))
    ]  # fmt: skip
    if result.executed is not None and not np.allclose(executed, result.grasp_pose):
        ghost, faces = hand_mesh(result.grasp_pose[None], [result.width], gripper)
        layers.append(Layer("mesh", "requested pose", ghost, faces=faces, colour="#7f7f7f",
                            opacity=0.3, hover=("requested pose",) * len(ghost)))  # fmt: skip
    return layers
