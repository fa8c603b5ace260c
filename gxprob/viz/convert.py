"""Grasps as the geometry of other tools: a list of open3d triangle meshes, one a grasp (like
graspnetAPI's ``GraspGroup.to_open3d_geometry_list()``), and a ``trimesh.Scene`` with a mesh a
grasp (like ACRONYM's scenes). Both draw the one hand model, :func:`gxprob.hand.hand_boxes`, and
colour each grasp by its score. :meth:`GraspSet.to_open3d` and :meth:`GraspSet.to_trimesh`
delegate here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import DependencyError, ValidationError
from gxprob.grasp import GraspSet
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.viz.layers import hand_mesh

__all__ = ["grasps_to_open3d", "grasps_to_trimesh", "score_colours"]


def _checked(grasps: object, gripper: object) -> tuple[GraspSet, GripperSpec]:
    if not isinstance(grasps, GraspSet):
        raise ValidationError(f"expected a GraspSet, got {type(grasps).__name__}")
    hand = DEFAULT_GRIPPER if gripper is None else gripper
    if not isinstance(hand, GripperSpec):
        raise ValidationError(f"gripper must be a GripperSpec, got {type(hand).__name__}")
    return grasps, hand


def score_colours(scores: NDArray[np.float64], cmap: str = "viridis") -> NDArray[np.float64]:
    """``(k, 3)`` RGB in [0, 1] of each score on ``cmap``, scaled over the scores' range (the
    middle of the map when they are all equal or not finite)."""
    from matplotlib import colormaps

    s = np.asarray(scores, dtype=np.float64)
    ok = np.isfinite(s)
    lo, hi = (float(s[ok].min()), float(s[ok].max())) if ok.any() else (0.0, 0.0)
    t = np.where(ok, (s - lo) / (hi - lo), 0.5) if hi > lo else np.full(len(s), 0.5)
    return np.asarray(colormaps[cmap](t), dtype=np.float64)[:, :3]


def grasps_to_open3d(
    grasps: GraspSet, gripper: GripperSpec | None = None, cmap: str = "viridis"
) -> list[Any]:
    """One ``open3d.geometry.TriangleMesh`` a grasp (palm and two fingers), best first.

    Parameters
    ----------
    grasps : GraspSet
    gripper : GripperSpec, optional
        The hand the grasps were planned for (:data:`gxprob.hand.DEFAULT_GRIPPER` when None).
    cmap : str
        matplotlib colormap of the scores (``viridis``: yellow is the best).

    Returns
    -------
    list of open3d.geometry.TriangleMesh
        ``len(grasps)`` meshes of 24 vertices and 36 triangles, painted uniformly; show them with
        ``open3d.visualization.draw_geometries([cloud.to_open3d(), *meshes])``.
    """
    from gxprob import _lazy

    g, hand = _checked(grasps, gripper)
    o3d = _lazy.open3d()
    vertices, faces = hand_mesh(g.poses, np.full(len(g), g.width), hand)
    colours = score_colours(g.scores, cmap)
    out = []
    for i in range(len(g)):  # one mesh a grasp, as graspnetAPI returns them
        mesh = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(vertices[24 * i : 24 * (i + 1)]),
            o3d.utility.Vector3iVector(faces[:36] % 24),
        )
        mesh.paint_uniform_color(colours[i])
        mesh.compute_vertex_normals()
        out.append(mesh)
    return out


def grasps_to_trimesh(
    grasps: GraspSet, gripper: GripperSpec | None = None, cmap: str = "viridis"
) -> Any:
    """A ``trimesh.Scene`` with a mesh a grasp, named ``grasp_000``, ``grasp_001``, ... (best
    first), each coloured by its score and holding its score, prototype and fraction in
    ``metadata``. ``scene.export("grasps.glb")`` writes it for any 3D viewer.

    Parameters
    ----------
    grasps : GraspSet
    gripper : GripperSpec, optional
        The hand the grasps were planned for (:data:`gxprob.hand.DEFAULT_GRIPPER` when None).
    cmap : str
        matplotlib colormap of the scores.
    """
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise DependencyError(
            f"trimesh could not be imported ({exc}); pip install 'gxprob[viz]'"
        ) from exc
    g, hand = _checked(grasps, gripper)
    vertices, faces = hand_mesh(g.poses, np.full(len(g), g.width), hand)
    colours = np.round(255 * score_colours(g.scores, cmap)).astype(np.uint8)
    scene = trimesh.Scene()
    for i in range(len(g)):
        mesh = trimesh.Trimesh(
            vertices[24 * i : 24 * (i + 1)], faces[:36] % 24, process=False,
            face_colors=np.tile(np.append(colours[i], 255), (36, 1)),
            metadata={"score": float(g.scores[i]), "prototype": int(g.prototypes[i]),
                      "fraction": float(g.fractions[i])},
        )  # fmt: skip
        scene.add_geometry(mesh, geom_name=f"grasp_{i:03d}", node_name=f"grasp_{i:03d}")
    return scene
