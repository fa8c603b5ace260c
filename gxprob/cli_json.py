"""The ``--json`` output of the ``gxprob`` query commands: one JSON document on stdout.

Printed with ``sys.stdout.write`` (not rich, which wraps long lines and colours them), so that
``gxprob ... --json | jq`` and ``json.loads`` read it. Poses are a position (m) and an xyzw
quaternion in the frame ``frame_id`` (``"world"``: the knowledge base's frame, the frame of its
views), as in ``gxprob plan --json`` (:func:`gxprob.cli_planning.plans_json`). JSON has no
``inf`` or ``NaN``: they become ``null``.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Annotated, Any

import typer

__all__ = ["FRAME_ID", "JsonOption", "plain", "pose_json", "print_json"]

FRAME_ID = "world"
"""The frame of every pose the CLI prints: the knowledge base's world frame (its views')."""

JsonOption = Annotated[
    bool, typer.Option("--json", help="print one JSON document instead of tables")
]


def plain(value: Any) -> Any:
    """``value`` as plain JSON: numpy scalars and arrays to numbers and lists, non-finite floats
    to None, tuples to lists (recursively through dicts and lists)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    np = sys.modules.get("numpy")  # no numpy value without numpy imported: import it lazily
    if np is not None and isinstance(value, np.ndarray):
        return plain(value.tolist())
    if np is not None and isinstance(value, np.generic):
        return plain(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def pose_json(T: Any, frame_id: str = FRAME_ID) -> dict[str, Any] | None:
    """A (4, 4) pose as ``{"position": [x, y, z] (m), "quaternion_xyzw": [...], "frame_id"}``;
    None for None."""
    if T is None:
        return None
    import numpy as np

    from gxprob.geometry import se3

    p, q = se3.pos_quat_from_matrix(np.asarray(T, dtype=np.float64), check=False)
    return {"position": plain(p), "quaternion_xyzw": plain(q), "frame_id": frame_id}


def print_json(value: Any) -> None:
    """Write ``value`` (made :func:`plain`) as one line of JSON to stdout."""
    sys.stdout.write(json.dumps(plain(value)) + "\n")
    sys.stdout.flush()
