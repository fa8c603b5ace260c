"""gxprob: a probabilistic knowledge base for task-oriented grasp transfer.

Teach it a few demonstrations, then ask, for any object seen by a depth camera, whether it affords a
task and where to grasp it for that task. ``import gxprob`` is light: the public names below are
imported on first use, and open3d / pybullet only when a function needs them. Torch runs one
intra-op thread unless ``GXPROB_THREADS`` or :func:`set_threads` says otherwise (see
:mod:`gxprob._threads`).
"""

from __future__ import annotations

import logging

from gxprob import _compat, _threads
from gxprob._lazy import lazy_exports

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "AffordanceBelief": "gxprob.models.affordance",
    "DEFAULT_GRIPPER": "gxprob.hand",
    "Demonstration": "gxprob.knowledge.records",
    "GripperSpec": "gxprob.hand",
    "Grasp": "gxprob.grasp",
    "GraspSet": "gxprob.grasp",
    "KnowledgeBase": "gxprob.knowledge.base",
    "ObjectFrame": "gxprob.geometry.frame",
    "ObjectRecord": "gxprob.knowledge.records",
    "PointCloud": "gxprob.geometry.pointcloud",
    "TaskConstraint": "gxprob.models.task_constraint",
    "errors": "gxprob.errors",
    "se3": "gxprob.geometry.se3",
    "set_threads": "gxprob._threads",
    "show": "gxprob.viz",
    "tol": "gxprob.constants",
    "viz": "gxprob.viz",
}

__all__ = sorted([*_EXPORTS, "__version__"])

logging.getLogger(__name__).addHandler(logging.NullHandler())
_compat.install()
_threads.install()  # torch's intra-op threads: 1 unless GXPROB_THREADS says otherwise


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
