"""Typed errors: every public failure of gxprob is a :class:`GxprobError` subclass.

Each message says what was wrong and what to do about it. Subclasses also derive from the matching
built-in (``ValueError``, ``KeyError``, ...) so generic handlers keep working.
"""

from __future__ import annotations

__all__ = [
    "CloudError",
    "DegenerateGeometryError",
    "DensityNotPreparedError",
    "DependencyError",
    "FileFormatError",
    "GxprobError",
    "KnowledgeBaseError",
    "PackError",
    "PoseError",
    "ShapeError",
    "SimulationError",
    "UnknownObjectError",
    "UnknownTaskError",
    "ValidationError",
]


class GxprobError(Exception):
    """Base class of every error gxprob raises on purpose."""


class ValidationError(GxprobError, ValueError):
    """An argument has the wrong value (out of range, not finite, wrong type)."""


class ShapeError(ValidationError):
    """An array has the wrong shape or dtype; the message names the shape it got."""


class CloudError(ValidationError):
    """A point cloud is empty, not finite, or too small for the requested operation."""


class DegenerateGeometryError(CloudError):
    """The geometry is degenerate for the operation (collinear, planar, a single point)."""


class PoseError(ValidationError):
    """A pose is not a rigid transform (NaN, not a rotation, bad shape)."""


class FileFormatError(GxprobError, OSError):
    """A file is missing, truncated, of a foreign format or a wrong extension."""


class KnowledgeBaseError(GxprobError):
    """The knowledge base cannot be opened or written (corrupt file, foreign schema, locked)."""


class UnknownObjectError(KnowledgeBaseError, KeyError):
    """An object name or id that the knowledge base does not hold."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


class UnknownTaskError(KnowledgeBaseError, KeyError):
    """A task the knowledge base has never been taught."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class PackError(GxprobError, ValueError):
    """A knowledge pack is malformed, unsafe (a path leaving the pack) or missing."""


class SimulationError(GxprobError, RuntimeError):
    """The physics simulation failed or was given an impossible request."""


class DependencyError(GxprobError, ImportError):
    """An optional dependency (open3d, pybullet, ray, ...) is missing or broken."""


class DensityNotPreparedError(GxprobError, RuntimeError):
    """A density was evaluated before :meth:`prepare`, or after a change invalidated it."""
