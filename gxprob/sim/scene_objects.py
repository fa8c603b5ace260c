"""The objects of a :class:`~gxprob.sim.scene.Scene`: boxes, cylinders, meshes and URDFs added,
named and placed on the support, with their mass, friction and density defaults. A mixin of
``Scene``; the world itself (client, plane, table, shelf, reset, trials) is in
:mod:`gxprob.sim.scene`.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import FileFormatError, PoseError, ValidationError
from gxprob.geometry import se3
from gxprob.sim import mesh as _mesh
from gxprob.sim.client import Client
from gxprob.sim.config import (
    DEFAULT_DENSITY,
    DEFAULT_FRICTION,
    DEFAULT_SPINNING_FRICTION,
)

log = logging.getLogger(__name__)

__all__ = ["SceneObject", "SceneObjectsMixin"]


@dataclass(frozen=True)
class SceneObject:
    """One body of the scene.

    Attributes
    ----------
    name : str
    body : int
        PyBullet body id.
    kind : str
        ``"box"``, ``"cylinder"``, ``"mesh"``, ``"urdf"`` or ``"fixture"`` (plane, table, shelf).
    mass : float
        Mass (kg); 0 for static bodies.
    """

    name: str
    body: int
    kind: str
    mass: float


def _check_path(path: Any, what: str) -> Path:
    """``path`` as a Path, or a FileFormatError saying what was expected."""
    if not isinstance(path, str | os.PathLike) or not str(path) or "\x00" in str(path):
        raise FileFormatError(f"{what} takes a file path (str or Path), got {path!r}")
    return Path(path)


def _floats(value: Any, what: str) -> NDArray[np.float64]:
    """``value`` as a float64 array, or a ValidationError naming ``what``."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{what} must be numbers (SI units), got {value!r}") from exc


def _check_positive(value: Any, name: str) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} must be a positive number, got {value!r}") from exc
    if not np.isfinite(f) or f <= 0.0:
        raise ValidationError(f"{name} must be a positive finite number (SI units), got {value!r}")
    return f


def _orientation(orientation: ArrayLike | None) -> NDArray[np.float64]:
    """xyzw quaternion from None, a quaternion (4,) or a rotation matrix (3, 3)."""
    if orientation is None:
        return np.array([0.0, 0.0, 0.0, 1.0])
    arr = _floats(orientation, "orientation")
    if arr.shape == (4,):
        se3.rotation_from_quat(arr)  # validates
        return arr / np.linalg.norm(arr)
    if arr.shape == (3, 3):
        se3.matrix_from_rotation_translation(arr, np.zeros(3))  # validates
        return se3.quat_from_rotation(arr)
    raise PoseError(
        f"orientation must be an xyzw quaternion (4,) or a rotation (3, 3), actual shape = {arr.shape}"
    )


class SceneObjectsMixin:
    """``add_box``, ``add_cylinder``, ``add_mesh``, ``add_urdf`` and their placement."""

    # set by Scene.__init__
    client: Client
    objects: dict[str, SceneObject]
    fixtures: dict[str, SceneObject]
    cache: Path
    support_height: float
    _counter: int
    _state: int | None

    def _name(self, name: str | None, kind: str, stem: str | None = None) -> str:
        """``name``, or a fresh default: the file stem for meshes and URDFs, ``box1``, ... otherwise."""
        if name is None:
            taken = set(self.objects) | set(self.fixtures)
            name = stem if stem and stem not in taken else None
            while name is None or name in taken:
                self._counter += 1
                name = f"{stem or kind}{self._counter}"
        if not isinstance(name, str) or not name:
            raise ValidationError(f"object name must be a non-empty string, got {name!r}")
        if name in self.objects or name in self.fixtures:
            raise ValidationError(
                f"the scene already holds an object named {name!r}; choose another name"
            )
        return name

    def _place(self, body: int, position: ArrayLike | None, quat: NDArray[np.float64]) -> None:
        """Put ``body`` at ``position`` (3,) or rest it on the support at xy (2,) / the centre (None).

        ``body`` must still be where it was created: at the origin, with orientation ``quat``.
        """
        c = self.client
        pos = np.zeros(2) if position is None else _floats(position, "position").reshape(-1)
        if pos.shape not in ((2,), (3,)) or not np.all(np.isfinite(pos)):
            raise PoseError(
                f"position must be a finite (3,) point or (2,) xy, got {np.shape(position)}"
            )
        if pos.shape == (3,):
            c.call("resetBasePositionAndOrientation", body, pos.tolist(), quat.tolist())
            return
        # the body is still where it was created, so its AABB is current (PyBullet refreshes AABBs only
        # when it steps); its base frame (the centre of mass) may sit off the link origin
        lo, _ = c.call("getAABB", body)
        base, _ = c.call("getBasePositionAndOrientation", body)
        z = base[2] + self.support_height - lo[2]
        c.call("resetBasePositionAndOrientation", body, [pos[0], pos[1], z], quat.tolist())
        # AABBs carry the collision margin: lower the body onto the support by the remaining gap
        support = self.fixtures["table" if "table" in self.fixtures else "plane"].body
        gaps = [pt[8] for pt in c.call("getClosestPoints", body, support, 0.05)]
        if gaps and min(gaps) > 0.0:
            z -= min(gaps)
            c.call("resetBasePositionAndOrientation", body, [pos[0], pos[1], z], quat.tolist())

    def _finish(self, name: str, body: int, kind: str, friction: float) -> int:
        c = self.client
        friction = _check_positive(friction, "friction")
        c.call(
            "changeDynamics",
            body,
            -1,
            lateralFriction=friction,
            spinningFriction=DEFAULT_SPINNING_FRICTION,
            rollingFriction=0.0,
        )
        mass = float(c.call("getDynamicsInfo", body, -1)[0])
        self.objects[name] = SceneObject(name, body, kind, mass)
        if (
            self._state is not None
        ):  # the saved world lacks this object: save anew at the next trial
            c.call("removeState", self._state)
            self._state = None
        log.debug("added %s %r (body %d, %.3f kg)", kind, name, body, mass)
        return body

    def _primitive(
        self,
        kind: str,
        shape: dict[str, Any],
        volume: float,
        position: ArrayLike | None,
        orientation: ArrayLike | None,
        mass: float | None,
        friction: float,
        name: str | None,
        color: ArrayLike,
    ) -> int:
        c = self.client
        name = self._name(name, kind)
        quat = _orientation(orientation)
        m = DEFAULT_DENSITY * volume if mass is None else _check_positive(mass, "mass")
        geom = c.p.GEOM_BOX if kind == "box" else c.p.GEOM_CYLINDER
        col = c.call("createCollisionShape", geom, **shape)
        vis_shape = dict(shape)
        if kind == "cylinder":  # the visual cylinder calls its height "length"
            vis_shape["length"] = vis_shape.pop("height")
        vis = c.call("createVisualShape", geom, rgbaColor=list(color), **vis_shape)
        body = c.call("createMultiBody", m, col, vis, [0.0, 0.0, 0.0], quat.tolist())
        self._place(body, position, quat)
        return self._finish(name, body, kind, friction)

    def add_box(
        self,
        size: ArrayLike,
        *,
        position: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
        mass: float | None = None,
        friction: float = DEFAULT_FRICTION,
        name: str | None = None,
        color: ArrayLike = (0.8, 0.3, 0.2, 1.0),
    ) -> int:
        """Add a box of full extents ``size`` (3,) (m); its frame is its centre.

        Parameters
        ----------
        size : (3,) array_like
            Extents along the box's x, y, z (m).
        position : (3,) or (2,) array_like, optional
            Where the body frame goes (3,) (for a URDF, PyBullet's base frame: its centre of mass),
            or an xy (2,) where it rests on the support; resting at the workspace centre by default.
        orientation : (4,) xyzw quaternion or (3, 3) rotation, optional
        mass : float, optional
            Mass (kg); :data:`DEFAULT_DENSITY` x volume by default.
        friction : float
            Lateral friction coefficient.
        name : str, optional
            Unique name (``box1``, ``box2``, ... by default).

        Returns
        -------
        int
            PyBullet body id.
        """
        s = _floats(size, "box size").reshape(-1)
        if s.shape != (3,):
            raise ValidationError(f"box size must be 3 extents (m), got shape {s.shape}")
        for k, v in enumerate(s):
            _check_positive(v, f"box size[{k}]")
        shape = {"halfExtents": (s / 2.0).tolist()}
        return self._primitive(
            "box", shape, float(np.prod(s)), position, orientation, mass, friction, name, color
        )

    def add_cylinder(
        self,
        radius: float,
        height: float,
        *,
        position: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
        mass: float | None = None,
        friction: float = DEFAULT_FRICTION,
        name: str | None = None,
        color: ArrayLike = (0.2, 0.5, 0.8, 1.0),
    ) -> int:
        """Add a cylinder along its z axis, frame at its centre; arguments as :meth:`add_box`."""
        r = _check_positive(radius, "cylinder radius")
        h = _check_positive(height, "cylinder height")
        shape = {"radius": r, "height": h}
        return self._primitive(
            "cylinder", shape, np.pi * r * r * h, position, orientation, mass, friction, name, color
        )

    def add_mesh(
        self,
        path: str | os.PathLike[str],
        scale: float = 1.0,
        *,
        position: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
        mass: float | None = None,
        friction: float = DEFAULT_FRICTION,
        name: str | None = None,
        color: ArrayLike = (0.7, 0.7, 0.3, 1.0),
    ) -> int:
        """Add an OBJ/STL mesh (m, times ``scale``): VHACD hulls for physics, the mesh for rendering.

        The default mass is :data:`DEFAULT_DENSITY` times the volume of the hulls. Other arguments
        as :meth:`add_box`; the body frame is the mesh's own origin.

        Raises
        ------
        FileFormatError
            Missing file, foreign extension, no triangles.
        DegenerateGeometryError
            A mesh without volume (a :class:`~gxprob.errors.ValidationError`).
        """
        s = _check_positive(scale, "mesh scale")
        src = _check_path(path, "add_mesh")
        hulls = _mesh.convex_decomposition(src, self.cache)
        c = self.client
        name = self._name(name, "mesh", src.stem)
        quat = _orientation(orientation)
        if mass is None:
            volume = sum(_mesh.hull_volume(v) for v in _mesh.vhacd_parts(hulls)) * s**3
            m = DEFAULT_DENSITY * volume
        else:
            m = _check_positive(mass, "mass")
        col = c.call(
            "createCollisionShape", c.p.GEOM_MESH, fileName=str(hulls), meshScale=[s, s, s]
        )
        with _mesh.quiet_stdout():  # PyBullet reports missing textures on the C stdout
            vis = c.call(
                "createVisualShape",
                c.p.GEOM_MESH,
                fileName=str(src),
                meshScale=[s, s, s],
                rgbaColor=list(color),
            )
        body = c.call("createMultiBody", m, col, vis, [0.0, 0.0, 0.0], quat.tolist())
        self._place(body, position, quat)
        return self._finish(name, body, "mesh", friction)

    def add_urdf(
        self,
        path: str | os.PathLike[str],
        scale: float = 1.0,
        *,
        position: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
        mass: float | None = None,
        friction: float | None = None,
        name: str | None = None,
    ) -> int:
        """Add a URDF model; its mass and friction come from the file unless given.

        ``mass`` (kg) sets the base link's mass; other arguments as :meth:`add_box`.

        Raises
        ------
        FileFormatError
            Missing file, not a ``.urdf``, or PyBullet cannot parse it.
        """
        src = _check_path(path, "add_urdf")
        if not src.is_file():
            raise FileFormatError(f"URDF file {str(src)!r} does not exist")
        if src.suffix.lower() != ".urdf":
            raise FileFormatError(f"{src.name!r} is not a .urdf file; load meshes with add_mesh")
        s = _check_positive(scale, "URDF scale")
        c = self.client
        name = self._name(name, "urdf", src.parent.name if src.stem == "model" else src.stem)
        quat = _orientation(orientation)
        try:
            with _mesh.quiet_stdout():
                body = c.p.loadURDF(
                    str(src), [0, 0, 0], quat.tolist(), globalScaling=s, physicsClientId=c.id
                )
        except c.p.error as exc:
            raise FileFormatError(f"PyBullet could not load URDF {str(src)!r}: {exc}") from exc
        self._place(body, position, quat)
        if mass is not None:
            c.call("changeDynamics", body, -1, mass=_check_positive(mass, "mass"))
        if friction is None:
            friction = float(c.call("getDynamicsInfo", body, -1)[1])
        return self._finish(name, body, "urdf", friction)

    # -- queries ------------------------------------------------------------------------------------
