"""Seeing what gxprob computes: :func:`show` draws point clouds, grasp sets (the hand of
:func:`gxprob.hand.hand_boxes`, coloured by score), objects of a knowledge base (view, main axis,
admissible range, task constraint t(y)), decompositions and trial results, interactively with
plotly (inline in Jupyter, offline HTML), as PNG through matplotlib, or in an open3d window.
:func:`grasps_to_open3d` and :func:`grasps_to_trimesh` hand grasps to other tools.

plotly, matplotlib, open3d and trimesh are imported when a figure is built, never on import.
"""

from gxprob.viz.convert import grasps_to_open3d, grasps_to_trimesh
from gxprob.viz.figure import Shown, show
from gxprob.viz.layers import Layer, hand_mesh

__all__ = ["Layer", "Shown", "grasps_to_open3d", "grasps_to_trimesh", "hand_mesh", "show"]
