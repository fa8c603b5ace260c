"""A private PyBullet physics client: one per scene, never the global default client.

Every call into PyBullet goes through :meth:`Client.call`, which passes this client's id and turns
PyBullet's bare ``pybullet.error`` into a :class:`~gxprob.errors.SimulationError` that names the call.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from contextlib import suppress
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob import _lazy
from gxprob.errors import SimulationError

__all__ = ["Client"]

log = logging.getLogger(__name__)


class Client:
    """One PyBullet physics server, connected in DIRECT mode (or GUI when asked).

    Parameters
    ----------
    gui : bool
        Open the PyBullet GUI instead of a headless DIRECT server (only one GUI per process).

    Attributes
    ----------
    p : module
        The pybullet module.
    id : int
        This client's ``physicsClientId``.
    gui : bool
        Whether its server is a GUI one.
    """

    def __init__(self, gui: bool = False) -> None:
        self.p = _lazy.pybullet()
        mode = self.p.GUI if gui else self.p.DIRECT
        cid = self.p.connect(mode)
        if cid < 0:
            raise SimulationError(
                "could not connect to a PyBullet physics server"
                + (" in GUI mode (is a display available? only one GUI per process)" if gui else "")
            )
        self.id: int = cid
        self.gui = bool(gui)
        log.debug("connected PyBullet client %d (gui=%s)", cid, gui)

    @property
    def connected(self) -> bool:
        """Whether the server is still connected."""
        return self.id >= 0 and bool(self.p.isConnected(physicsClientId=self.id))

    def call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Call ``pybullet.<name>(*args, **kwargs)`` on this client.

        Raises
        ------
        SimulationError
            The client is closed, or PyBullet reported an error.
        """
        if self.id < 0:
            raise SimulationError(f"pybullet.{name} called on a closed scene; open a new Scene")
        fn: Callable[..., Any] = getattr(self.p, name)
        try:
            return fn(*args, physicsClientId=self.id, **kwargs)
        except self.p.error as exc:
            raise SimulationError(f"pybullet.{name} failed: {exc}") from exc

    def matrix(self, position: ArrayLike, quaternion: ArrayLike) -> NDArray[np.float64]:
        """(4, 4) pose from a position (3,) and a unit xyzw quaternion (4,) as PyBullet returns them.

        PyBullet's own conversion: a scipy Rotation costs about 0.1 ms a call, and a trial reads
        poses a few dozen times.
        """
        m = self.p.getMatrixFromQuaternion(quaternion)
        x, y, z = position
        # one array from the nine floats: a third of np.eye + reshape + two slice assignments
        return np.array(
            (
                (m[0], m[1], m[2], x),
                (m[3], m[4], m[5], y),
                (m[6], m[7], m[8], z),
                (0.0, 0.0, 0.0, 1.0),
            ),
            dtype=np.float64,
        )

    def handover(self) -> Client:
        """Pass this client's physics server, emptied (``resetSimulation``), to a new Client.

        This client is closed by it (its calls raise, :meth:`disconnect` does nothing) and the one
        returned owns the server: a scene cache builds its next scene there instead of connecting a
        new server (10 - 60 ms a connection and its disconnection, a third of a mesh scene's build).
        ``resetSimulation`` deletes the dynamics world and creates an empty one, so a scene built in
        it steps as one built in a new server (``tests/sim/test_campaign.py`` checks it to the bit).

        Raises
        ------
        SimulationError
            The client is closed.
        """
        self.call("resetSimulation")
        out = Client.__new__(Client)
        out.p, out.id, out.gui = self.p, self.id, self.gui
        self.id = -1
        log.debug("handed over PyBullet client %d", out.id)
        return out

    def disconnect(self) -> None:
        """Disconnect from the server (idempotent)."""
        if self.id >= 0:
            with suppress(self.p.error):  # the server may already be gone
                self.p.disconnect(physicsClientId=self.id)
            log.debug("disconnected PyBullet client %d", self.id)
            self.id = -1
