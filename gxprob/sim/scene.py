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
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import DependencyError, ValidationError
from gxprob.geometry import se3
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.sim import mesh as _mesh
from gxprob.sim.client import Client
from gxprob.sim.config import (  # the world's constants, also read from here
    DEFAULT_DENSITY,
    DEFAULT_FRICTION,
    DEFAULT_SPINNING_FRICTION,
    PARK_HEIGHT,
    PART_DISTANCE,
    SHELF_CENTRE,
    SHELF_HEIGHT,
    SHELF_SIZE,
    SOLVER_ITERATIONS,
    SURFACE_FRICTION,
    TABLE_HEIGHT,
    TABLE_SIZE,
    TIME_STEP,
    TrialConfig,
)
from gxprob.sim.gripper import Gripper, urdf_path_for
from gxprob.sim.scene_objects import SceneObject, SceneObjectsMixin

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
    "TIME_STEP",
    "Scene",
    "SceneObject",
    "body_id",
]

log = logging.getLogger(__name__)


def body_id(body: object) -> int:
    """``body`` as a PyBullet body id, or a ValidationError (ids are integers >= 0)."""
    if isinstance(body, bool) or not isinstance(body, int | np.integer) or not 0 <= body < 2**31:
        raise ValidationError(f"a body id is an integer >= 0 (see Scene.body(name)), got {body!r}")
    return int(body)


class Scene(SceneObjectsMixin):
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
    client : Client, optional
        The emptied physics server of a closed scene (:meth:`release`) to build this one in,
        instead of connecting a new one; the scene then owns it.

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
        client: Client | None = None,
    ) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise ValidationError(f"Scene seed must be an integer, got {seed!r}")
        if not isinstance(gripper, GripperSpec):
            raise ValidationError(f"gripper must be a GripperSpec, got {type(gripper).__name__}")
        self.seed = int(seed)
        self.spec = gripper
        self.config = config if config is not None else TrialConfig()
        self.cache = Path(cache) if cache is not None else _mesh.cache_dir()
        if client is not None and (
            gui or not isinstance(client, Client) or client.gui or not client.connected
        ):
            raise ValidationError(
                "Scene(client=...) takes a connected headless Client (Scene.release() of a "
                "closed scene's), and not with gui=True"
            )
        self.client = Client(gui=gui) if client is None else client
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

    def release(self) -> Client:
        """Close the scene and return its physics server, emptied, for another scene to be built
        in (``Scene(client=...)``, :meth:`Client.handover <gxprob.sim.client.Client.handover>`);
        a scene with the EGL plugin or the GUI is closed and a new headless client returned."""
        if self.egl or self.client.gui or not self.client.connected:
            self.close()
            return Client()
        return self.client.handover()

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
    def body(self, name: str) -> int:
        """Body id of the object or fixture called ``name``."""
        if not isinstance(name, str):
            raise ValidationError(f"body() takes an object's name (str), got {name!r}")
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
        pos, quat = self.client.call("getBasePositionAndOrientation", body_id(body))
        return self.client.matrix(pos, quat)

    def aabb(self, body: int) -> NDArray[np.float64]:
        """(2, 3) axis-aligned bounds (min, max) of a body (m)."""
        lo, hi = self.client.call("getAABB", body_id(body))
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
