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
    """Every figure's numbers, ours beside the paper's, and how they were made (``meta``)."""

    #: The package version, seeds, date (UTC) and units of the numbers (:func:`gxprob.demo.run_demo`).
    meta: dict[str, Any] = field(default_factory=dict)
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
            "meta": self.meta,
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
    """Fig. 3-4: (b/a, c/a) of each object, gxprob's beside the paper's, joined by a line, with a
    legend."""
    fig = _figure(5.5, 4.2)
    ax = fig.add_subplot()
    for k, (name, row) in enumerate(report.fig3.items()):
        ours, paper = row["elongation"], row["paper"]["elongation"]
        ax.plot(*np.stack([ours, paper]).T, color="0.6", lw=0.8, zorder=1)
        ax.scatter(
            *ours, c="tab:blue", zorder=2, label="gxprob (one simulated view)" if k == 0 else None
        )
        ax.scatter(
            *paper, c="tab:gray", marker="x", zorder=2, label="paper (Fig. 3)" if k == 0 else None
        )
        right = ours[0] > 0.6  # labels of the right-most points go to their left: none is clipped
        ax.annotate(
            name,
            ours,
            xytext=(-6 if right else 6, 4),
            textcoords="offset points",
            ha="right" if right else "left",
            fontsize=7,
        )
    ax.set(
        xlabel="b/a (second / main extent)",
        ylabel="c/a (third / main extent)",
        xlim=(0, 1),
        ylim=(0, 0.5),
        title="Fig. 3-4: elongation of the four objects",
    )
    ax.legend(loc="upper left", fontsize=8)
    return _save(fig, path)


def task_constraint_figure(report: DemoReport, path: Path) -> Path:
    """Fig. 5: the task constraints t(y) on the main axis."""
    from gxprob.models.task_constraint import TaskConstraint

    y = np.linspace(0.0, 1.0, 501)
    fig = _figure(8, 3.5)
    ax = fig.add_subplot()
    for task, row in report.fig5.items():
        w = np.array([c[0] for c in row["components"]])
        m = np.array([c[1] for c in row["components"]])
        tc = TaskConstraint(w, m, 0.10 / 1.96, task=task)
        (line,) = ax.plot(y, np.exp(tc.log_prob(y)), label=f"{task}: mode {row['mode']:.2f}")
        demos = np.array(list(row.get("paper_demonstrations", {}).values()), dtype=float)
        ax.plot(demos, np.zeros_like(demos), "|", color=line.get_color(), ms=14, mew=2)
    ax.plot([], [], "|", color="0.3", ms=10, mew=2, label="the paper's demonstrations")
    ax.set(xlabel="fraction of the main axis (0 = bottom)", ylabel="t(y) (density per unit fraction)",
           title="Fig. 5: task constraints")  # fmt: skip
    fig.legend(title="task", fontsize=8, loc="outside right upper")
    return _save(fig, path)


def _cells(report: DemoReport) -> tuple[list[str], dict[tuple[str, str], dict[str, Any]]]:
    """Objects (rows) and, per (object, task), the cell: its kind, its main number or word, a
    line under it and the trial of its plan (with its outcome)."""
    cells: dict[tuple[str, str], dict[str, Any]] = {}
    for d in report.fig6_observed:
        if d["afforded"]:
            main = "afforded" if d["fraction"] is None else f"{d['fraction']:.2f}"
            cells[(d["object"], d["task"])] = {"kind": "observed", "main": main, "sub": "taught"}
        else:
            cells[(d["object"], d["task"])] = {"kind": "negative", "main": "does not afford",
                                               "sub": "taught"}  # fmt: skip
    executed = {(r["object"], r["task"]): r for r in report.executed}
    for r in report.fig6:
        key = (r["object"], r["task"])
        cell = {"kind": "inferred", "main": f"{r['gxprob']:.2f}", "sub": f"paper {r['paper']:.2f}"}
        run = executed.get(key)
        if run is not None:
            where = "" if run.get("planned") is None else f" at {run['planned']:.2f}"
            cell["trial"] = (f"\u2713 executed{where}" if run["success"]
                             else f"\u2717 failed ({run['stage']})")  # fmt: skip
            cell["ok"] = bool(run["success"])
        cells[key] = cell
    objects = list(dict.fromkeys([k[0] for k in cells]))
    return objects, cells


def fig6_matrix(report: DemoReport, path: Path) -> Path:
    """Fig. 6 as a matrix, objects x tasks: the fraction of the main axis each cell grasps at,
    taught (blue) or inferred by gxprob (orange, the paper's value under it), and the PyBullet
    trial of the inferred cell's plan (green tick: success, red cross: failure); a legend below
    says so."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    objects, cells = _cells(report)
    empty = {"kind": "none", "main": "", "sub": ""}
    colours = np.array(
        [[COLOURS[cells.get((o, t), empty)["kind"]] for t in TASKS] for o in objects]
    )
    fig = _figure(1.9 * len(TASKS) + 2.4, 1.25 * len(objects) + 1.6)
    ax = fig.add_subplot()
    ax.imshow(colours, aspect="auto")
    for i, obj in enumerate(objects):
        for j, task in enumerate(TASKS):
            cell = cells.get((obj, task), empty)
            big = cell["kind"] in ("observed", "inferred")
            ax.text(
                j,
                i - 0.12,
                cell["main"],
                ha="center",
                va="center",
                fontsize=13 if big else 9,
                weight="bold" if big else "normal",
            )
            ax.text(j, i + 0.14, cell["sub"], ha="center", va="center", fontsize=7, color="0.3")
            if "trial" in cell:
                ax.text(
                    j,
                    i + 0.32,
                    cell["trial"],
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="darkgreen" if cell["ok"] else "darkred",
                )
    ax.set_xticks(range(len(TASKS)), TASKS)
    ax.set_yticks(range(len(objects)), objects, fontsize=8)
    ax.set_xticks(np.arange(len(TASKS) + 1) - 0.5, minor=True)
    ax.set_yticks(np.arange(len(objects) + 1) - 0.5, minor=True)
    ax.grid(which="minor", color="white", lw=3)
    ax.tick_params(which="minor", length=0)
    ax.xaxis.tick_top()
    ax.set_title("Fig. 6: where to grasp, as a fraction of the main axis (0 = bottom)", fontsize=9)
    handles = [
        Patch(color=COLOURS["observed"], label="taught (a demonstration)"),
        Patch(color=COLOURS["inferred"], label="inferred by gxprob (paper's value under it)"),
        Patch(color=COLOURS["negative"], label="taught: does not afford"),
        Line2D([], [], ls="", marker="$\u2713$", color="darkgreen", label="plan executed in PyBullet: success"),
        Line2D([], [], ls="", marker="$\u2717$", color="darkred", label="plan executed: failed (stage)"),
    ]  # fmt: skip
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=7, frameon=False)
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


def _cloud_panel(
    ax: Any, row: dict[str, Any], gripper: GripperSpec, zlim: tuple[float, float]
) -> Any:
    """The observed view coloured by height (over ``zlim``, shared by the panels) with the hand
    at the grasp; returns the scatter (for the colour bar)."""
    pts = np.asarray(row["points"])
    if len(pts) > _MAX_POINTS:
        pts = pts[np.random.default_rng(0).choice(len(pts), _MAX_POINTS, replace=False)]
    pose = np.asarray(row["pose"])
    sc = ax.scatter(*pts.T, s=1, c=pts[:, 2], cmap="viridis", vmin=zlim[0], vmax=zlim[1],
                    depthshade=False)  # fmt: skip
    _draw_gripper(ax, pose, row["width"], gripper)
    v = _view_direction(pose)
    ax.view_init(elev=math.degrees(math.asin(v[2])), azim=math.degrees(math.atan2(v[1], v[0])))
    lo, hi = pts.min(0), pts.max(0)
    c, r = (lo + hi) / 2.0, float((hi - lo).max()) / 2.0 + 0.03
    ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r))
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()
    return sc


def fig7_grasps(report: DemoReport, path: Path, gripper: GripperSpec) -> Path | None:
    """Fig. 7: each inferred grasp, rendered in PyBullet (top) and on the observed cloud (bottom).

    Returns None when no grasp was planned (the demo ran without ``execute``).
    """
    rows = [r for r in report.grasps if r.get("pose") is not None]
    if not rows:
        return None
    from matplotlib.lines import Line2D

    fig = _figure(2.6 * len(rows) + 1.0, 5.8)
    z = np.concatenate([np.asarray(r["points"])[:, 2] for r in rows])
    zlim = (float(z.min()), float(z.max()))
    bottom = []
    for k, row in enumerate(rows):
        outcome = "success" if row["success"] else f"failed ({row['stage']})"
        top = fig.add_subplot(2, len(rows), k + 1)
        top.imshow(row["image"])
        top.set_axis_off()
        top.set_title(f"{row['object']}\n{row['task']} at {row['planned']:.2f}: {outcome}",
                      fontsize=7)  # fmt: skip
        ax = fig.add_subplot(2, len(rows), len(rows) + k + 1, projection="3d")
        bottom.append(ax)
        sc = _cloud_panel(ax, row, gripper, zlim)
    fig.colorbar(sc, ax=bottom, label="height z (m)", shrink=0.8, pad=0.02)
    fig.legend(
        handles=[
            Line2D([], [], color="black", lw=3, label="hand: fingers and palm (open)"),
            Line2D([], [], color="black", lw=1, label="approach"),
            Line2D([], [], ls="", marker="o", color="tab:red", label="grasp centre"),
        ],
        loc="outside lower center", ncols=3, fontsize=7, frameon=False,
    )  # fmt: skip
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
