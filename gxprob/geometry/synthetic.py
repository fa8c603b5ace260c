"""Synthetic single views of primitive objects on a table, as a depth camera would give them.

An object (a box or an upright cylinder) stands on the plane z = 0 at the origin; a Kinect-like
camera on an orbit around it (distance, elevation, azimuth) looks at its centre. The view is
ray-cast (:mod:`gxprob.geometry.raycast`), so only the visible surface appears, with the depth noise
of :class:`~gxprob.geometry.camera.DepthNoise`.

A cylinder is given by its radius, everywhere in gxprob (issue 19): ``Primitive.cylinder(radius,
height)``, as ``sim.ObjectSpec.cylinder`` and a pack's ``{kind: cylinder, radius: R, height: H}``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import ValidationError
from gxprob.geometry import se3
from gxprob.geometry.camera import DepthNoise, Intrinsics
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.raycast import Mesh, box_mesh, capture, cylinder_mesh, plane_mesh

__all__ = ["SHAPE_FORMS", "Primitive", "orbit_pose", "primitive_view"]

SHAPE_FORMS = (
    "{'kind': 'box', 'size': [x, y, z]} (extents) or {'kind': 'cylinder', 'radius': R, "
    "'height': H}, in metres"
)
"""How a shape mapping (a pack's ``shape``, :meth:`Primitive.from_shape`) names a primitive."""


def _positive(value: object, what: str) -> float:
    """``value`` as a float, if it is a finite number > 0 (m)."""
    number = isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )
    if not number or not math.isfinite(value) or value <= 0:  # type: ignore[arg-type]
        raise ValidationError(f"{what} must be a positive number of metres, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def _items(value: object, n: int) -> tuple[object, ...] | None:
    """The ``n`` items of a list, tuple or 1-d array ``value``; None for anything else."""
    if isinstance(value, np.ndarray):
        value = value.tolist() if value.ndim == 1 else None
    if isinstance(value, Sequence) and not isinstance(value, str | bytes) and len(value) == n:
        return tuple(value)
    return None


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


@dataclass(frozen=True)
class Primitive:
    """A box or an upright cylinder standing on z = 0, in metres.

    Build one with :meth:`box` (``size`` = x, y, z extents) or :meth:`cylinder` (``radius``,
    ``height``); ``Primitive("cylinder", radius=R, height=H)`` is the same. A cylinder has no
    ``size``: earlier releases read a cylinder's ``size`` as (diameter, height), and such a call
    is refused with the radius to write rather than read either way. A box's ``height`` is its
    ``size[2]``. ``yaw`` (rad) turns the object about the vertical axis.
    """

    kind: Literal["box", "cylinder"]
    size: tuple[float, ...] = ()
    yaw: float = 0.0
    radius: float | None = None
    height: float | None = None

    def __post_init__(self) -> None:
        if self.kind == "box":
            if self.radius is not None:
                raise ValidationError("a box has no radius; give its size (x, y, z extents, m)")
            items = _items(self.size, 3)
            if items is None:
                raise ValidationError(
                    f"a box needs 3 sizes (x, y, z extents, m), got {_short(self.size)}"
                )
            size = tuple(_positive(s, "a box's size") for s in items)
            if self.height is not None and self.height != size[2]:
                raise ValidationError(
                    f"a box's height is its size[2] ({size[2]}), got height={self.height}; "
                    "give the size only"
                )
            object.__setattr__(self, "size", size)
            object.__setattr__(self, "height", size[2])
        elif self.kind == "cylinder":
            if self.size is not None and _items(self.size, 0) is None:
                raise ValidationError(_cylinder_size_refused(self.size, "Primitive"))
            object.__setattr__(self, "size", ())
            object.__setattr__(self, "radius", _positive(self.radius, "a cylinder's radius"))
            object.__setattr__(self, "height", _positive(self.height, "a cylinder's height"))
        else:
            raise ValidationError(f"a primitive is a 'box' or a 'cylinder', got {self.kind!r}")

    @classmethod
    def box(cls, size: Sequence[float], yaw: float = 0.0) -> Primitive:
        """A box of extents ``size`` (3,) (m)."""
        return cls("box", size, yaw)  # type: ignore[arg-type]

    @classmethod
    def cylinder(cls, radius: float, height: float, yaw: float = 0.0) -> Primitive:
        """An upright cylinder of ``radius`` and ``height`` (m)."""
        return cls("cylinder", yaw=yaw, radius=radius, height=height)

    @classmethod
    def from_shape(cls, shape: Mapping[str, Any], yaw: float = 0.0) -> Primitive:
        """The primitive of a shape mapping, :data:`SHAPE_FORMS` (a pack's ``shape`` as
        :func:`gxprob.knowledge.packs.read_pack` gives it); other keys are ignored.

        Raises
        ------
        ValidationError
            Another kind, a missing or non-positive dimension, or a cylinder's ``size`` or
            ``diameter`` (saying the radius to write instead).
        """
        if not isinstance(shape, Mapping):
            raise ValidationError(f"a shape is {SHAPE_FORMS}, got {_short(shape)}")
        kind = shape.get("kind")
        if kind == "box":
            if "radius" in shape:
                raise ValidationError(f"a box has no radius; a shape is {SHAPE_FORMS}")
            size = _items(shape.get("size"), 3)
            if size is None:
                raise ValidationError(
                    f"a box's size is [x, y, z] (m), got {_short(shape.get('size'))}"
                )
            return cls.box(size, yaw)  # type: ignore[arg-type]
        if kind == "cylinder":
            if "size" in shape or "diameter" in shape:
                given = shape.get("size", shape.get("diameter"))
                raise ValidationError(_cylinder_size_refused(given, "shape"))
            return cls.cylinder(shape.get("radius"), shape.get("height"), yaw)  # type: ignore[arg-type]
        raise ValidationError(f"a shape is {SHAPE_FORMS}, got {_short(dict(shape))}")

    def to_shape(self) -> dict[str, object]:
        """The shape mapping of :meth:`from_shape` (without ``yaw``)."""
        if self.kind == "box":
            return {"kind": "box", "size": list(self.size)}
        return {"kind": "cylinder", "radius": self.radius, "height": self.height}

    def mesh(self) -> Mesh:
        """Triangle mesh standing on z = 0."""
        pose = se3.matrix_from_rotation_translation(
            se3.rotation_about_axis([0.0, 0.0, 1.0], self.yaw), np.zeros(3), check=False
        )
        if self.kind == "box":
            return box_mesh(self.size, pose)
        return cylinder_mesh(self.radius, self.height, pose, resolution=96)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, object]:
        return {**self.to_shape(), "yaw": self.yaw}


def _cylinder_size_refused(given: object, where: str) -> str:
    """What to write instead of a cylinder's ``size`` (or ``diameter``)."""
    form = "radius={r}, height={h}" if where == "Primitive" else "'radius': {r}, 'height': {h}"
    example = ""
    pair = _items(given, 2)
    if pair is not None:
        try:
            d, h = (float(v) for v in pair)  # type: ignore[arg-type]
            example = f"; if {list(pair)} is [diameter, height], write {form.format(r=f'{d / 2:g}', h=f'{h:g}')}"
        except (TypeError, ValueError):
            pass
    return (
        f"a cylinder is given by its radius and height ({form.format(r='R', h='H')}, m), never "
        f"by a size or a diameter (earlier releases read a cylinder's size as [diameter, "
        f"height]){example}"
    )


def orbit_pose(
    target: NDArray[np.float64] | tuple[float, float, float],
    distance: float,
    elevation: float,
    azimuth: float,
) -> NDArray[np.float64]:
    """Camera-to-world pose on a sphere around ``target`` looking at it (OpenCV convention).

    Parameters
    ----------
    target : (3,) point looked at (m)
    distance : float
        Distance from the target (m).
    elevation : float
        Angle above the horizontal plane of the target (rad).
    azimuth : float
        Angle about +z from the +x axis (rad): 0 puts the camera on the +x side.
    """
    t = np.asarray(target, dtype=np.float64)
    eye = t + distance * np.array(
        [
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            math.sin(elevation),
        ]
    )
    return se3.look_at(eye, t, up=(0.0, 0.0, 1.0))


def primitive_view(
    primitive: Primitive,
    *,
    distance: float = 0.8,
    elevation: float = math.radians(20.0),
    azimuth: float = 0.0,
    intrinsics: Intrinsics | None = None,
    noise: DepthNoise | None = None,
    seed: int | None = 0,
) -> PointCloud:
    """The object's points seen from one camera on its orbit, table excluded.

    Parameters
    ----------
    primitive : Primitive
    distance, elevation, azimuth : float
        Camera orbit (m, rad, rad) around the object's centre; see :func:`orbit_pose`.
    intrinsics : Intrinsics, optional
        Default: a Kinect v1 (640 x 480).
    noise : DepthNoise, optional
        Default: the Kinect-like model; ``DepthNoise.off()`` for exact depth.
    seed : int, optional
        Seed of the noise.

    Returns
    -------
    PointCloud
        World-frame points of the object only, viewpoint set, no normals.
    """
    intrinsics = intrinsics or Intrinsics.kinect()
    noise = DepthNoise() if noise is None else noise
    pose = orbit_pose((0.0, 0.0, primitive.height / 2.0), distance, elevation, azimuth)
    meshes = [primitive.mesh(), plane_mesh((3.0, 3.0))]
    return capture(meshes, intrinsics, pose, noise, seed, target=0)
