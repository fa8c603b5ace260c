"""The demo's PNG figures: Fig. 3-4 (elongation), Fig. 5 (task constraints), the Fig. 6 matrix and
pictures of the inferred grasps like Fig. 7.

Figures are drawn on their own Agg canvas (``matplotlib.figure.Figure``): no global backend is
switched and no window opens. :func:`render_grasp` takes the picture of a grasp with PyBullet's
CPU renderer: the hand put at the grasp pose, open, around the simulated object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gxprob.hand import GripperSpec

if TYPE_CHECKING:
    from gxprob.grasp import Grasp
    from gxprob.sim.scene import Scene

__all__ = [
    "DemoReport",
    "elongation_figure",
    "fig6_matrix",
    "fig7_grasps",
    "render_grasp",
    "task_constraint_figure",
    "write_figures",
]

TASKS = ("store", "pour", "shake")
#: Cell colours of the Fig. 6 matrix.
COLOURS = {
    "observed": (0.75, 0.85, 0.95),
    "inferred": (0.99, 0.85, 0.65),
    "negative": (0.85, 0.85, 0.85),
    "none": (1.0, 1.0, 1.0),
}
_MAX_POINTS = 3000  # points drawn per cloud panel (a seeded subset beyond)


@dataclass
class DemoReport:
    """Every figure's numbers, ours beside the paper's."""

    fig3: dict[str, Any] = field(default_factory=dict)
    fig4: dict[str, Any] = field(default_factory=dict)
    fig5: dict[str, Any] = field(default_factory=dict)
    fig6: list[dict[str, Any]] = field(default_factory=list)
    #: Fig. 6's teaching: the demonstrations (object, task, fraction, afforded) it starts from.
    fig6_observed: list[dict[str, Any]] = field(default_factory=list)
    executed: list[dict[str, Any]] = field(default_factory=list)
    #: Per executed entry: the observed view's points, the grasp and its picture (not in the JSON).
    grasps: list[dict[str, Any]] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "fig3": self.fig3,
            "fig4": self.fig4,
            "fig5": self.fig5,
            "fig6": self.fig6,
            "fig6_observed": self.fig6_observed,
            "executed": self.executed,
        }


def _figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=120)
    return path


def elongation_figure(report: DemoReport, path: Path) -> Path:
    """Fig. 3-4: (b/a, c/a) of each object, gxprob's beside the paper's."""
    fig = _figure(5, 4)
    ax = fig.add_subplot()
    for name, row in report.fig3.items():
        ax.scatter(*row["elongation"], c="tab:blue")
        ax.scatter(*row["paper"]["elongation"], c="tab:gray", marker="x")
        ax.annotate(name, row["elongation"], fontsize=7)
    ax.set(xlabel="b/a", ylabel="c/a", xlim=(0, 1), ylim=(0, 0.5),
           title="Fig. 3-4: elongation (o gxprob, x paper)")  # fmt: skip
    return _save(fig, path)


def task_constraint_figure(report: DemoReport, path: Path) -> Path:
    """Fig. 5: the task constraints t(y) on the main axis."""
    from gxprob.models.task_constraint import TaskConstraint

    y = np.linspace(0.0, 1.0, 501)
    fig = _figure(6, 3.5)
    ax = fig.add_subplot()
    for task, row in report.fig5.items():
        w = np.array([c[0] for c in row["components"]])
        m = np.array([c[1] for c in row["components"]])
        tc = TaskConstraint(w, m, 0.10 / 1.96, task=task)
        ax.plot(y, np.exp(tc.log_prob(y)), label=f"{task}: mode {row['mode']:.2f}")
    ax.set(xlabel="fraction of the main axis (0 = bottom)", ylabel="t(y)",
           title="Fig. 5: task constraints")  # fmt: skip
    ax.legend()
    return _save(fig, path)


def _cells(report: DemoReport) -> tuple[list[str], dict[tuple[str, str], tuple[str, str]]]:
    """Objects (rows) and, per (object, task), the cell kind and its text."""
    cells: dict[tuple[str, str], tuple[str, str]] = {}
    for d in report.fig6_observed:
        if d["afforded"]:
            text = "observed" if d["fraction"] is None else f"observed\n{d['fraction']:.2f}"
            cells[(d["object"], d["task"])] = ("observed", text)
        else:
            cells[(d["object"], d["task"])] = ("negative", "does not\nafford")
    executed = {(r["object"], r["task"]): r for r in report.executed}
    for r in report.fig6:
        key = (r["object"], r["task"])
        text = f"inferred {r['gxprob']:.2f}\npaper {r['paper']:.2f}"
        run = executed.get(key)
        if run is not None:
            outcome = "success" if run["success"] else f"failed ({run['stage']})"
            planned = "" if run.get("planned") is None else f" {run['planned']:.2f}"
            text += f"\nexecuted{planned}:\n{outcome}"
        cells[key] = ("inferred", text)
    objects = list(dict.fromkeys([k[0] for k in cells]))
    return objects, cells


def fig6_matrix(report: DemoReport, path: Path) -> Path:
    """Fig. 6 as an annotated matrix: objects x tasks, each cell the demonstrated (observed)
    fraction, or the inferred one beside the paper's and the PyBullet trial of its plan."""
    objects, cells = _cells(report)
    colours = np.array(
        [[COLOURS[cells.get((o, t), ("none", ""))[0]] for t in TASKS] for o in objects]
    )
    fig = _figure(1.9 * len(TASKS) + 2.4, 1.25 * len(objects) + 1.0)
    ax = fig.add_subplot()
    ax.imshow(colours, aspect="auto")
    for i, obj in enumerate(objects):
        for j, task in enumerate(TASKS):
            kind, text = cells.get((obj, task), ("none", ""))
            colour = "black"
            if kind == "inferred" and "failed" in text:
                colour = "darkred"
            elif kind == "inferred" and "success" in text:
                colour = "darkgreen"
            ax.text(j, i, text, ha="center", va="center", fontsize=7, color=colour)
    ax.set_xticks(range(len(TASKS)), TASKS)
    ax.set_yticks(range(len(objects)), objects, fontsize=8)
    ax.set_xticks(np.arange(len(TASKS) + 1) - 0.5, minor=True)
    ax.set_yticks(np.arange(len(objects) + 1) - 0.5, minor=True)
    ax.grid(which="minor", color="white", lw=3)
    ax.tick_params(which="minor", length=0)
    ax.xaxis.tick_top()
    ax.set_title("Fig. 6: observed (blue), inferred (orange) and executed grasps", fontsize=9)
    return _save(fig, path)


def _view_direction(pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """A direction to look at a grasp from: along its y axis (both fingers in sight), raised."""
    v = pose[:3, 1].copy()
    if abs(v[2]) > 0.9:  # y vertical: look along the closing direction instead
        v = pose[:3, 0].copy()
    v[2] = 0.0
    v = v / (np.linalg.norm(v) + 1e-12) + np.array([0.0, 0.0, 0.6])
    return v / np.linalg.norm(v)


def render_grasp(
    scene: Scene, grasp: Grasp, body: int, size: tuple[int, int] = (320, 240)
) -> NDArray[np.uint8]:
    """A (H, W, 3) RGB picture of the hand at ``grasp``, open, around ``body`` (TinyRenderer).

    The scene is restored to its saved state before and after (the next trial is unaffected).
    """
    from gxprob.geometry import se3
    from gxprob.geometry.camera import Intrinsics
    from gxprob.sim.camera import opengl_projection, opengl_view

    width, height = size
    f = (width / 2.0) / math.tan(math.radians(22.0))
    intrinsics = Intrinsics(width, height, f, f, width / 2.0, height / 2.0)
    pose = np.asarray(grasp.pose, dtype=np.float64)
    scene.reset()  # the object back where it stood before the trial
    lo, hi = (np.asarray(v, dtype=np.float64) for v in scene.aabb(body))
    centre = scene.pose(body)[:3, 3]  # the AABB's extent is current, its place may be stale
    eye = centre + (0.2 + 1.2 * float(np.linalg.norm(hi - lo))) * _view_direction(pose)
    scene.gripper.teleport(pose, grasp.width)
    c = scene.client
    _, _, rgba, _, _ = c.call(
        "getCameraImage",
        width,
        height,
        viewMatrix=opengl_view(se3.look_at(eye, centre)),
        projectionMatrix=opengl_projection(intrinsics, 0.05, 5.0),
        renderer=c.p.ER_TINY_RENDERER,
        shadow=0,
    )
    scene.reset()
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()


def _draw_gripper(ax: Any, pose: NDArray[np.float64], width: float, gripper: GripperSpec) -> None:
    """The two fingers and the palm as thick lines, the approach as a thin one."""
    o, x, z = pose[:3, 3], pose[:3, 0], pose[:3, 2]
    tip, back = gripper.pad_depth / 2.0, gripper.pad_depth / 2.0 - gripper.finger_length
    ends = []
    for side in (-1.0, 1.0):
        base = o + side * width / 2.0 * x
        a, b = base + back * z, base + tip * z
        ax.plot(*np.stack([a, b]).T, color="black", lw=3)
        ends.append(a)
    ax.plot(*np.stack(ends).T, color="black", lw=3)
    mid = (ends[0] + ends[1]) / 2.0
    ax.plot(*np.stack([mid, mid - 0.05 * z]).T, color="black", lw=1)
    ax.scatter(*o, color="tab:red", s=20, depthshade=False)


def _cloud_panel(ax: Any, row: dict[str, Any], gripper: GripperSpec) -> None:
    pts = np.asarray(row["points"])
    if len(pts) > _MAX_POINTS:
        pts = pts[np.random.default_rng(0).choice(len(pts), _MAX_POINTS, replace=False)]
    pose = np.asarray(row["pose"])
    ax.scatter(*pts.T, s=1, c=pts[:, 2], cmap="viridis", depthshade=False)
    _draw_gripper(ax, pose, row["width"], gripper)
    v = _view_direction(pose)
    ax.view_init(elev=math.degrees(math.asin(v[2])), azim=math.degrees(math.atan2(v[1], v[0])))
    lo, hi = pts.min(0), pts.max(0)
    c, r = (lo + hi) / 2.0, float((hi - lo).max()) / 2.0 + 0.03
    ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r))
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()


def fig7_grasps(report: DemoReport, path: Path, gripper: GripperSpec) -> Path | None:
    """Fig. 7: each inferred grasp, rendered in PyBullet (top) and on the observed cloud (bottom).

    Returns None when no grasp was planned (the demo ran without ``execute``).
    """
    rows = [r for r in report.grasps if r.get("pose") is not None]
    if not rows:
        return None
    fig = _figure(2.6 * len(rows), 5.4)
    for k, row in enumerate(rows):
        outcome = "success" if row["success"] else f"failed ({row['stage']})"
        top = fig.add_subplot(2, len(rows), k + 1)
        top.imshow(row["image"])
        top.set_axis_off()
        top.set_title(f"{row['object']}\n{row['task']} at {row['planned']:.2f}: {outcome}",
                      fontsize=7)  # fmt: skip
        _cloud_panel(fig.add_subplot(2, len(rows), len(rows) + k + 1, projection="3d"), row,
                     gripper)  # fmt: skip
    fig.suptitle("Fig. 7: the inferred grasps, rendered (top) and on the observed view (bottom)",
                 fontsize=9)  # fmt: skip
    return _save(fig, path)


def write_figures(report: DemoReport, out: Path, gripper: GripperSpec) -> list[Path]:
    """Every figure of the report into ``out``, the grasps drawn with ``gripper``'s hand; returns
    the files written."""
    paths = [
        elongation_figure(report, out / "fig3_4_elongation.png"),
        task_constraint_figure(report, out / "fig5_task_constraints.png"),
        fig6_matrix(report, out / "fig6_matrix.png"),
    ]
    fig7 = fig7_grasps(report, out / "fig7_grasps.png", gripper)
    return paths + ([fig7] if fig7 is not None else [])
