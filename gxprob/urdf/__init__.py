"""Robot descriptions: a parallel-jaw hand read from a URDF or SDF file
(:func:`hand_fields`, behind :meth:`gxprob.GripperSpec.from_urdf`), and the parser and geometry
it reads them with (:mod:`gxprob.urdf.parse`)."""

from __future__ import annotations

from gxprob.urdf.hand import hand_fields
from gxprob.urdf.parse import load_description

__all__ = ["hand_fields", "load_description"]
