"""Plain records that cross the knowledge-base API: demonstrations in, objects and history out."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob._validate import json_shape
from gxprob.errors import ValidationError
from gxprob.geometry import se3
from gxprob.geometry.frame import ObjectFrame
from gxprob.grasp import Grasp
from gxprob.hand import GripperSpec
from gxprob.knowledge.assets import check_spec_fields

__all__ = ["Demonstration", "Event", "ObjectRecord", "validate_name", "validate_simulated"]

#: Longest object or task name accepted (characters).
MAX_NAME_LENGTH = 256
#: Largest simulated-counterpart description accepted (bytes of JSON); a spec is a few fields.
MAX_SIMULATED_JSON = 1 << 16


def validate_name(name: object, what: str) -> str:
    """Check an object or task name: a non-empty printable string of at most 256 characters."""
    if not isinstance(name, str):
        raise ValidationError(f"{what} name must be a string, got {type(name).__name__}")
    stripped = name.strip()
    if not stripped:
        raise ValidationError(f"{what} name must not be empty or blank")
    if len(stripped) > MAX_NAME_LENGTH:
        raise ValidationError(
            f"{what} name is {len(stripped)} characters long; at most {MAX_NAME_LENGTH}"
        )
    if not stripped.isprintable():
        raise ValidationError(
            f"{what} name {stripped!r} holds control characters; use printable text"
        )
    return stripped


def validate_simulated(spec: object) -> dict[str, Any]:
    """An object's simulated counterpart as a plain JSON object.

    Takes a mapping, anything with ``to_dict()``, or a dataclass instance (a
    :class:`gxprob.sim.jobs.ObjectSpec`: its fields); the result must be JSON (text keys, finite
    numbers) of at most 64 KiB with a non-empty text ``kind``. Tuples become lists.
    """
    if hasattr(spec, "to_dict") and not isinstance(spec, Mapping):
        spec = spec.to_dict()
    elif dataclasses.is_dataclass(spec) and not isinstance(spec, type):
        spec = dataclasses.asdict(spec)
    if not isinstance(spec, Mapping):
        raise ValidationError(
            "a simulated counterpart is a mapping (a JSON object) or a gxprob.sim ObjectSpec, "
            f"got {type(spec).__name__}"
        )
    json_shape(dict(spec), "the simulated counterpart")
    try:
        text = json.dumps(dict(spec), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValidationError(
            "the simulated counterpart is not JSON (text keys; text, finite numbers, booleans, "
            f"null, lists and objects as values): {exc}"
        ) from exc
    if len(text) > MAX_SIMULATED_JSON:
        raise ValidationError(
            f"the simulated counterpart is {len(text)} bytes of JSON; at most {MAX_SIMULATED_JSON} "
            "(it describes an object for the simulator, it does not hold one)"
        )
    data = json.loads(text)
    kind = data.get("kind")
    if not isinstance(kind, str) or not kind.strip():
        raise ValidationError(
            "a simulated counterpart needs a 'kind' naming what the simulator builds (e.g. 'box'), "
            f"got {kind!r}"
        )
    check_spec_fields(data)
    return data


@dataclass(frozen=True)
class ObjectRecord:
    """An object the knowledge base has observed.

    Attributes
    ----------
    id : int
        Database id.
    name : str
        Unique name.
    n_views : int
        Number of views observed.
    frame : ObjectFrame
        PCA frame of the most recent view (world frame of that view).
    attributes : dict of str to (d,) ndarray
        Posterior mean of each attribute (the attribute belief).
    attribute_std : dict of str to (d,) ndarray
        Posterior standard deviation of each attribute.
    """

    id: int
    name: str
    n_views: int
    frame: ObjectFrame
    attributes: dict[str, NDArray[np.float64]] = field(repr=False)
    attribute_std: dict[str, NDArray[np.float64]] = field(repr=False)

    @property
    def length(self) -> float:
        """Main-axis length a of the latest view (m)."""
        return float(self.frame.extents[0])

    def admissible_fractions(self, gripper: GripperSpec) -> tuple[float, float]:
        """Fractions of the main axis where a palm of height ``l_g`` stays on the object.

        The palm's centre must sit at least ``l_g / 2`` from either end: ``[l_g / (2 a), 1 - l_g / (2 a)]``;
        an object shorter than the palm admits only its middle, ``(0.5, 0.5)``.
        """
        half = 0.5 * gripper.palm_height / self.length
        if half >= 0.5:
            return (0.5, 0.5)
        return (half, 1.0 - half)


def _fraction_or_pose(grasp: object) -> tuple[float | None, NDArray[np.float64] | None]:
    if grasp is None:
        return None, None
    if isinstance(grasp, Grasp):
        return None, grasp.pose
    if isinstance(grasp, bool):
        raise ValidationError(
            "grasp must be a fraction in [0, 1], a (4, 4) pose or a Grasp, not a bool"
        )
    if isinstance(grasp, int | float | np.floating | np.integer):
        value = float(grasp)
        if not math.isfinite(value) or not 0.0 <= value <= 1.0:
            raise ValidationError(
                f"a grasp fraction must lie in [0, 1] (0 at the bottom of the main axis), got {value}"
            )
        return value, None
    if isinstance(grasp, str | bytes):
        raise ValidationError(
            f"grasp must be a fraction in [0, 1], a (4, 4) pose or a Grasp, got the text {grasp!r}"
        )
    pose = se3.validate_pose(grasp)
    if pose.shape != (4, 4):
        raise ValidationError(
            f"a demonstrated grasp is one (4, 4) pose, actual shape = {pose.shape}"
        )
    return None, pose


@dataclass(frozen=True, init=False)
class Demonstration:
    """One thing the teacher shows: an object used (or not) for a task, maybe with its grasp.

    Parameters
    ----------
    task : str
        Task name, e.g. ``"pour"``.
    object : ObjectRecord, str or int
        The object (a record, its name or its id).
    grasp : float, (4, 4) array_like, Grasp or None
        Where it was grasped: a fraction of the main axis in [0, 1] (0 at the bottom), or a grasp
        pose in the world frame of the object's latest view (its fraction is computed with g(x, O)),
        or None for a label without a grasp.
    afforded : bool
        False for a negative example (the object does not afford the task); a negative example
        carries no grasp.
    source : str, optional
        A unique key for idempotent imports (packs use it); teaching a key twice is a no-op.
    part : SurfaceDensity, optional
        The surface under the hand at ``grasp`` (a pose), in the grasp frame, when it was cut out
        already (an exported pack carries it); by default ``teach`` cuts it from the object's
        latest view.
    """

    task: str
    object: ObjectRecord | str | int
    fraction: float | None
    pose: NDArray[np.float64] | None
    afforded: bool
    source: str | None
    part: Any

    def __init__(
        self,
        task: str,
        object: ObjectRecord | str | int,
        grasp: float | ArrayLike | Grasp | None = None,
        afforded: bool = True,
        source: str | None = None,
        part: Any = None,
    ) -> None:
        if not isinstance(afforded, bool | np.bool_):
            raise ValidationError(f"afforded must be True or False, got {afforded!r}")
        fraction, pose = _fraction_or_pose(grasp)
        if not afforded and (fraction is not None or pose is not None):
            raise ValidationError(
                "a negative example (afforded=False) cannot carry a grasp; drop the grasp or set "
                "afforded=True"
            )
        if not isinstance(object, ObjectRecord | str | int) or isinstance(object, bool):
            raise ValidationError(
                f"object must be an ObjectRecord, an object name or an id, got {type(object).__name__}"
            )
        if source is not None and (
            not isinstance(source, str)
            or not source
            or len(source) > 512
            or not source.isprintable()
        ):
            raise ValidationError("source must be None or printable text of 1 to 512 characters")
        _set = super().__setattr__  # frozen dataclass; `object` is shadowed by the parameter
        _set("task", validate_name(task, "task"))
        _set("object", object)
        _set("fraction", fraction)
        _set("pose", pose)
        _set("afforded", bool(afforded))
        _set("source", source)
        if part is not None:
            if pose is None:
                raise ValidationError("a part belongs to a grasp pose; give grasp= a (4, 4) pose")
            if not (hasattr(part, "locations") and hasattr(part, "normals")):
                raise ValidationError(
                    f"part must be a SurfaceDensity (models.prototypes.extract_part), got "
                    f"{type(part).__name__}"
                )
        _set("part", part)


@dataclass(frozen=True)
class Event:
    """One row of the append-only event log, as :meth:`KnowledgeBase.history` returns it."""

    id: int
    kind: str
    payload: dict[str, Any]
    created_at: float
