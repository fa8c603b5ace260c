"""Drawing the handlers' data in a viser scene: the view, its main axis, the planned hands and the
hand the teacher moves. Each function takes a viser ``SceneApi`` (one browser tab's scene) and a
:class:`~gxprob.studio.handlers.Reply`'s data."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from gxprob.studio.handlers import gizmo_from_pose

__all__ = ["draw_hand", "draw_object", "draw_plans", "hand_color", "score_colors"]

#: Names of the hand's boxes (:func:`gxprob.hand.hand_boxes`' order).
BOX_NAMES = ("palm", "right finger", "left finger")
#: Colour of the hand the teacher moves.
TEACH_COLOR = (240, 120, 30)
#: Radius (m) of the points of a view on the page.
POINT_SIZE = 0.0035


def hand_color(score: float) -> tuple[int, int, int]:
    """A planned hand's colour from its score relative to the best, in [0, 1]."""
    from matplotlib import colormaps

    r, g, b, _ = colormaps["plasma"](float(np.clip(score, 0.0, 1.0)))
    return int(255 * r), int(255 * g), int(255 * b)


def score_colors(scores: NDArray[np.float64]) -> list[tuple[int, int, int]]:
    """Colours of ``(k,)`` plans by score (the best bright, the others by their share of it)."""
    top = float(np.max(scores)) if len(scores) else 1.0
    return [hand_color(float(s) / top if top > 0 else 0.0) for s in scores]


def _boxes(scene: Any, parent: str, boxes: NDArray[np.float64], color: Any, opacity: float) -> None:
    """The hand's ``(3, 2, 3)`` boxes (grasp frame) as children of the node ``parent``."""
    for name, (lo, hi) in zip(BOX_NAMES, boxes, strict=True):
        scene.add_box(
            f"{parent}/{name.replace(' ', '_')}",
            color=color,
            dimensions=tuple(float(v) for v in hi - lo),
            position=tuple(float(v) for v in (lo + hi) / 2.0),
            opacity=opacity,
            cast_shadow=False,
            receive_shadow=False,
        )


def draw_object(scene: Any, data: dict[str, Any]) -> None:
    """The view (points coloured by the fraction of the main axis) and the main axis."""
    scene.add_point_cloud(
        "/object/view", data["points"], data["colors"], point_size=POINT_SIZE, point_shape="circle"
    )
    axis = np.asarray(data["axis"], dtype=np.float32)[None]  # (1, 2, 3)
    scene.add_line_segments("/object/axis", axis, (230, 40, 40), thickness=0.004)
    scene.add_icosphere("/object/bottom", radius=0.008, color=(230, 40, 40), position=axis[0, 0])


def draw_plans(scene: Any, data: dict[str, Any] | None, selected: int = 0) -> list[Any]:
    """The planned hands at their poses, coloured by score, the selected one opaque; returns
    their frames' handles (remove them before drawing other plans)."""
    if not data:
        return []
    handles = []
    for i, (pose, color) in enumerate(
        zip(data["poses"], score_colors(data["scores"]), strict=True)
    ):
        wxyz, position = gizmo_from_pose(pose)
        handles.append(
            scene.add_frame(f"/plans/g{i}", show_axes=False, wxyz=wxyz, position=position)
        )
        _boxes(scene, f"/plans/g{i}", data["boxes"], color, 0.9 if i == selected else 0.3)
    return handles


def draw_hand(scene: Any, boxes: NDArray[np.float64], pose: NDArray[np.float64]) -> Any:
    """The teacher's hand under a transform gizmo at ``pose`` (4, 4); returns the gizmo."""
    wxyz, position = gizmo_from_pose(pose)
    gizmo = scene.add_transform_controls(
        "/teach", scale=0.12, wxyz=wxyz, position=position, depth_test=False
    )
    _boxes(scene, "/teach", boxes, TEACH_COLOR, 0.8)
    return gizmo
