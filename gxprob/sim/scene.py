"""Scene: a PyBullet world of its own with a plane, an optional table and shelf, objects and the hand.

Defaults (all SI): gravity 9.81 m/s^2 along -z; a 240 Hz time step with 50 solver iterations (the
PyBullet defaults, which keep a friction grip from creeping); objects of density
:data:`DEFAULT_DENSITY` unless a mass is given, lateral friction :data:`DEFAULT_FRICTION`, spinning
friction :data:`DEFAULT_SPINNING_FRICTION`; the plane, table and shelf are static with friction
:data:`SURFACE_FRICTION`. A trial restores the world saved before the first trial
(``saveState`` / ``restoreState``, the bodies first parted so that no contact point of the last trial
survives), so trials do not reload anything and do not disturb each other.

Objects are single-link multibodies: rigid bodies in maximal coordinates step a fifth faster, but
after ``restoreState`` their trials still depend on the trials run before, and a campaign's results
must not depend on how its jobs were scheduled.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import DependencyError, FileFormatError, PoseError, ValidationError
from gxprob.geometry import se3
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.sim import mesh as _mesh
from gxprob.sim.client import Client
from gxprob.sim.config import TrialConfig
from gxprob.sim.gripper import Gripper, urdf_path_for

if TYPE_CHECKING:
    from gxprob.grasp import Grasp
    from gxprob.sim.camera import Camera
    from gxprob.sim.config import GraspNoise
    from gxprob.sim.result import TrialResult

__all__ = [
    "DEFAULT_DENSITY",
    "DEFAULT_FRICTION",
    "DEFAULT_SPINNING_FRICTION",
    "SHELF_HEIGHT",
    "SURFACE_FRICTION",
    "TABLE_HEIGHT",
    "Scene",
    "SceneObject",
]

log = logging.getLogger(__name__)

DEFAULT_DENSITY = 500.0
"""Density of objects without an explicit mass (kg/m^3): a household container, part full."""
DEFAULT_FRICTION = 0.5
"""Lateral friction of objects (cardboard or plastic on rubber pads gives 0.5 after PyBullet's product)."""
DEFAULT_SPINNING_FRICTION = 0.001
"""Spinning (torsional) friction of objects, the YCB URDFs' value."""
SURFACE_FRICTION = 0.5
"""Lateral friction of the plane, the table and the shelf."""
TABLE_HEIGHT = 0.40
"""Height of the table top above the plane (m)."""
TABLE_SIZE = (0.8, 1.2)
"""Table top extent along x and y (m); centred at (0, 0.15) so the shelf fits on it too."""
SHELF_HEIGHT = 0.10
"""Height of the shelf board above the support surface (m)."""
SHELF_CENTRE = (0.0, 0.45)
"""Centre of the shelf board in x, y (m), beside the workspace centre (0, 0)."""
SHELF_SIZE = (0.30, 0.30)
"""Shelf board extent along x and y (m)."""
PARK_HEIGHT = 3.0
"""Height (m) at which the hand waits between trials, far from everything."""
PART_DISTANCE = 1e3
"""Distance (m) from the origin, along each axis, where :meth:`Scene.reset` parts the bodies (10 m
from each other) to drop their contacts before restoring the saved world."""
TIME_STEP = 1.0 / 240.0
SOLVER_ITERATIONS = 50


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
    arr = np.asarray(orientation, dtype=np.float64)
    if arr.shape == (4,):
        se3.rotation_from_quat(arr)  # validates
        return arr / np.linalg.norm(arr)
    if arr.shape == (3, 3):
        se3.matrix_from_rotation_translation(arr, np.zeros(3))  # validates
        return se3.quat_from_rotation(arr)
    raise PoseError(
        f"orientation must be an xyzw quaternion (4,) or a rotation (3, 3), actual shape = {arr.shape}"
    )


class Scene:
    """A simulated world with its own PyBullet client; use it as a context manager.

    Parameters
    ----------
    seed : int
        Default seed of trials and camera noise: the same seed gives the same results.
    gui : bool
        Show the PyBullet GUI (one per process).
    table : bool
        Add a table (top at :data:`TABLE_HEIGHT`); objects then stand on it.
    shelf : bool
        Add a shelf (a board :data:`SHELF_HEIGHT` above the support, centred at :data:`SHELF_CENTRE`),
        needed by the tasks whose :attr:`~gxprob.sim.tasks.SimTask.needs_shelf` is set (``"store"``;
        ``Scene(shelf=gxprob.sim.tasks.needs_shelf(task))`` builds the scene a task needs).
    gripper : GripperSpec
        The hand; the shipped URDF for the default, a generated one otherwise.
    config : TrialConfig, optional
        Timings and thresholds of trials (:class:`~gxprob.sim.config.TrialConfig` defaults).
    cache : path-like, optional
        Cache folder for convex decompositions and generated URDFs (:func:`~gxprob.sim.mesh.cache_dir`).
    egl : bool
        Render camera images with PyBullet's EGL plugin (OpenGL through EGL, on a GPU where a driver
        exists) instead of the CPU TinyRenderer; raises DependencyError when the plugin cannot load.

    Examples
    --------
    >>> with Scene(seed=0) as scene:                        # doctest: +SKIP
    ...     box = scene.add_box((0.06, 0.06, 0.12))
    ...     result = scene.trial(pose, task="shake")
    """

    def __init__(
        self,
        seed: int = 0,
        *,
        gui: bool = False,
        table: bool = False,
        shelf: bool = False,
        gripper: GripperSpec = DEFAULT_GRIPPER,
        config: TrialConfig | None = None,
        cache: str | os.PathLike[str] | None = None,
        egl: bool = False,
    ) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise ValidationError(f"Scene seed must be an integer, got {seed!r}")
        if not isinstance(gripper, GripperSpec):
            raise ValidationError(f"gripper must be a GripperSpec, got {type(gripper).__name__}")
        self.seed = int(seed)
        self.spec = gripper
        self.config = config if config is not None else TrialConfig()
        self.cache = Path(cache) if cache is not None else _mesh.cache_dir()
        self.client = Client(gui=gui)
        self.objects: dict[str, SceneObject] = {}
        self.fixtures: dict[str, SceneObject] = {}
        self._state: int | None = None
        self._camera: Camera | None = None
        self._counter = 0
        self.egl = bool(egl)
        try:
            self._build(table, shelf)
        except BaseException:
            self.close()
            raise

    def _build(self, table: bool, shelf: bool) -> None:
        c = self.client
        if self.egl:
            self._load_egl()
        c.call("setGravity", 0.0, 0.0, -9.81)
        c.call(
            "setPhysicsEngineParameter",
            fixedTimeStep=TIME_STEP,
            numSolverIterations=SOLVER_ITERATIONS,
            deterministicOverlappingPairs=1,
        )
        # the plane is seen through a thin 10 m box (PyBullet has no renderable plane; EGL needs one)
        plane_vis = c.call(
            "createVisualShape",
            c.p.GEOM_BOX,
            halfExtents=[5.0, 5.0, 0.001],
            visualFramePosition=[0.0, 0.0, -0.001],
            rgbaColor=[0.85, 0.85, 0.85, 1.0],
        )
        plane = c.call(
            "createMultiBody", 0, c.call("createCollisionShape", c.p.GEOM_PLANE), plane_vis
        )
        self._add_fixture("plane", plane)
        self.support_height = 0.0
        if table:
            sx, sy = TABLE_SIZE
            self._static_box("table", (sx, sy, TABLE_HEIGHT), (0.0, 0.15, TABLE_HEIGHT / 2.0))
            self.support_height = TABLE_HEIGHT
        self.shelf_top: float | None = None
        if shelf:
            sx, sy = SHELF_SIZE
            z = self.support_height + SHELF_HEIGHT / 2.0
            self._static_box("shelf", (sx, sy, SHELF_HEIGHT), (*SHELF_CENTRE, z))
            self.shelf_top = self.support_height + SHELF_HEIGHT
        park = se3.identity()
        park[:3, 3] = (0.0, 0.0, PARK_HEIGHT)
        self.park_pose = park
        self.gripper = Gripper.load(c, self.spec, urdf_path_for(self.spec, self.cache), park)

    # -- context manager ----------------------------------------------------------------------------
    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        self.client.disconnect()

    def __repr__(self) -> str:
        return f"Scene(seed={self.seed}, objects={sorted(self.objects)}, support={self.support_height})"

    def _load_egl(self) -> None:
        from importlib.util import find_spec

        spec = find_spec("eglRenderer")  # the plugin pybullet ships as a module of its own
        c = self.client
        plugin = -1
        if spec is not None and spec.origin:
            with _mesh.quiet_stdout():
                plugin = c.p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=c.id)
        if plugin < 0:
            raise DependencyError(
                "PyBullet's EGL renderer plugin could not be loaded; use Scene(egl=False)"
            )

    # -- fixtures -----------------------------------------------------------------------------------
    def _add_fixture(self, name: str, body: int) -> None:
        self.client.call("changeDynamics", body, -1, lateralFriction=SURFACE_FRICTION)
        self.fixtures[name] = SceneObject(name, body, "fixture", 0.0)

    def _static_box(
        self, name: str, size: tuple[float, float, float], centre: tuple[float, ...]
    ) -> None:
        c = self.client
        half = [s / 2.0 for s in size]
        col = c.call("createCollisionShape", c.p.GEOM_BOX, halfExtents=half)
        vis = c.call(
            "createVisualShape", c.p.GEOM_BOX, halfExtents=half, rgbaColor=[0.6, 0.45, 0.3, 1.0]
        )
        self._add_fixture(name, c.call("createMultiBody", 0, col, vis, list(centre)))

    # -- objects ------------------------------------------------------------------------------------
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
        pos = (
            np.zeros(2) if position is None else np.asarray(position, dtype=np.float64).reshape(-1)
        )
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
        s = np.asarray(size, dtype=np.float64).reshape(-1)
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
        src = Path(path)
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
        src = Path(path)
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
    def body(self, name: str) -> int:
        """Body id of the object or fixture called ``name``."""
        found = self.objects.get(name) or self.fixtures.get(name)
        if found is None:
            raise ValidationError(
                f"no object named {name!r}; the scene holds {sorted(self.objects)}"
            )
        return found.body

    def name_of(self, body: int) -> str | None:
        """Name of the object with body id ``body`` (None when it is not an object)."""
        for obj in self.objects.values():
            if obj.body == body:
                return obj.name
        return None

    def pose(self, body: int) -> NDArray[np.float64]:
        """(4, 4) world pose of a body's base frame (its centre of mass frame in PyBullet)."""
        pos, quat = self.client.call("getBasePositionAndOrientation", body)
        return self.client.matrix(pos, quat)

    def aabb(self, body: int) -> NDArray[np.float64]:
        """(2, 3) axis-aligned bounds (min, max) of a body (m)."""
        lo, hi = self.client.call("getAABB", body)
        return np.array([lo, hi], dtype=np.float64)

    @property
    def static_bodies(self) -> list[int]:
        """Body ids of the plane, table and shelf."""
        return [f.body for f in self.fixtures.values()]

    # -- state --------------------------------------------------------------------------------------
    def base_state(self) -> int:
        """Id of the saved world (objects as placed, hand parked); saved on first use."""
        if self._state is None:
            self.gripper.teleport(self.park_pose, self.spec.stroke)
            self._state = int(self.client.call("saveState"))
        return self._state

    def reset(self) -> None:
        """Restore the world saved before the first trial (``restoreState``), contacts cleared.

        ``restoreState`` restores the bodies but keeps the contact manifolds of the pairs that
        touch both before and after it (an object resting on its support), and the cached points
        of a mesh object's hulls (friction anchors, warm-start impulses) change the next trial.
        So the objects and the hand are first parted, far from everything and from each other,
        and a collision pass drops those points; every trial then starts from the same contacts
        whatever ran before it, and the same job gives the same result in any order.
        """
        state = self.base_state()
        c = self.client
        bodies = [self.gripper.body, *(o.body for o in self.objects.values())]
        for k, body in enumerate(bodies):  # PyBullet moves one body a call
            far = [PART_DISTANCE + 10.0 * k, PART_DISTANCE, PART_DISTANCE]
            c.call("resetBasePositionAndOrientation", body, far, [0.0, 0.0, 0.0, 1.0])
        c.call("performCollisionDetection")
        c.call("restoreState", state)
        self.gripper.drive(self.park_pose)

    # -- camera and trials --------------------------------------------------------------------------
    @property
    def camera(self) -> Camera:
        """The scene's default depth camera (a Kinect-like view of the workspace)."""
        if self._camera is None:
            from gxprob.sim.camera import Camera

            self._camera = Camera.default(self)
        return self._camera

    def trial(
        self,
        grasp: Grasp | ArrayLike,
        task: str | None = None,
        *,
        target: str | int | None = None,
        seed: int | None = None,
        noise: GraspNoise | None = None,
    ) -> TrialResult:
        """Run one grasp trial; see :func:`gxprob.sim.trial.run_trial`."""
        from gxprob.sim.trial import run_trial

        return run_trial(self, grasp, task, target=target, seed=seed, noise=noise)
