"""The studio's page: a viser server whose every browser tab gets its own panel and 3D scene
(:class:`Session`), wired to the actions of :mod:`gxprob.studio.handlers`.

A tab re-reads the knowledge base on every action and on "refresh" (each read catches up with the
event log, so the teaching of another tab, or of another process writing the same SQLite file, is
seen then); a reloaded tab starts a new session. A refused action shows its message at the top of
the panel and as a notification; nothing is written.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import DependencyError
from gxprob.hand import hand_boxes
from gxprob.studio import handlers as h
from gxprob.studio.drawing import draw_hand, draw_object, draw_plans

if TYPE_CHECKING:
    from gxprob.knowledge.base import KnowledgeBase

__all__ = ["NONE", "Session", "start"]

log = logging.getLogger(__name__)

#: The dropdowns' entry when there is nothing to choose.
NONE = "(none)"


def _approach_pose(centre: NDArray[np.float64], viewpoint: Any) -> NDArray[np.float64]:
    """A hand at ``centre`` (3,) approaching horizontally from the viewpoint's side (from +x
    without one), closing across."""
    towards = np.array([-1.0, 0.0, 0.0])
    if viewpoint is not None:
        d = centre - np.asarray(viewpoint, dtype=np.float64)
        d[2] = 0.0
        if np.linalg.norm(d) > 1e-6:
            towards = d / np.linalg.norm(d)
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(up, towards)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, np.cross(towards, x), towards
    pose[:3, 3] = centre
    return pose


class Session:
    """One browser tab: its panel, its scene and what it shows (object, task, plans).

    Parameters
    ----------
    kb : KnowledgeBase
        Shared by every tab of the server.
    client : viser.ClientHandle
    """

    def __init__(self, kb: KnowledgeBase, client: Any) -> None:
        self.kb = kb
        self.client = client
        self.lock = threading.Lock()
        self.plans: dict[str, Any] | None = None
        self.boxes = hand_boxes(kb.gripper)
        self._centre = np.zeros(3)
        self.drawn: list[Any] = []
        self._build_panel()
        self.gizmo: Any = None
        self._place_hand(np.eye(4))
        t0 = time.perf_counter()
        self.refresh(select_latest=True)
        log.info("studio: session in %.0f ms", 1e3 * (time.perf_counter() - t0))

    # -- the panel --------------------------------------------------------------------------------
    def _build_panel(self) -> None:
        gui = self.client.gui
        self.status = gui.add_markdown("**gxprob studio**: choose an object")
        with gui.add_folder("Object"):
            self.object = gui.add_dropdown("object", [NONE])
            self.refresh_button = gui.add_button("refresh")
            self.attributes = gui.add_markdown("")
            self.upload = gui.add_upload_button("load cloud file", mime_type="*/*")
            self.cloud_name = gui.add_text("name of a loaded cloud", "loaded object")
            self.segment = gui.add_checkbox("segment (remove the table)", True)
            self.viewpoint = gui.add_vector3("sensor (m), for files without", (0.8, 0.0, 0.4))
        with gui.add_folder("Task"):
            self.task = gui.add_dropdown("task", [NONE])
            self.new_task = gui.add_text("new task", "")
            self.beliefs = gui.add_markdown("")
            self.label_yes = gui.add_button("label afforded")
            self.label_no = gui.add_button("label not afforded")
        with gui.add_folder("Plan and try"):
            self.k = gui.add_slider("grasps", min=1, max=10, step=1, initial_value=5)
            self.plan_button = gui.add_button("plan")
            self.choice = gui.add_dropdown("grasp", [NONE])
            self.to_grasp = gui.add_button("hand to grasp")
            self.trial_button = gui.add_button("run trial")
            self.trial_text = gui.add_markdown("")
            self.image = gui.add_image(np.full((120, 160, 3), 235, np.uint8), label="trial")
        with gui.add_folder("Teach"):
            self.teach_button = gui.add_button("teach for (no task)")
            self.hand_at = gui.add_vector3("hand position (m)", (0.0, 0.0, 0.0), step=0.001)
            self.to_centre = gui.add_button("hand to the object")
        with gui.add_folder("History"):
            self.history = gui.add_markdown("")
            self.suggest = gui.add_markdown("")
        self._wire()

    def _wire(self) -> None:
        actions = (
            (self.refresh_button, lambda: self.refresh()),
            (self.label_yes, lambda: self._label(True)),
            (self.label_no, lambda: self._label(False)),
            (self.plan_button, self._plan),
            (self.to_grasp, self._hand_to_grasp),
            (self.trial_button, self._trial),
            (self.teach_button, self._teach),
            (self.to_centre, self._hand_to_object),
        )
        for button, action in actions:
            button.on_click(lambda _event, action=action: self._run(action))
        self.upload.on_upload(lambda _event: self._run(self._load))
        # a value the code assigns calls these too (with no client): only the person's count
        for handle, action in (
            (self.object, self._show),
            (self.task, self._task_changed),
            (self.new_task, self._task_changed),
            (self.choice, self._redraw_plans),
            (self.hand_at, self._hand_typed),
        ):
            handle.on_update(
                lambda event, action=action: None if event.client is None else self._run(action)
            )

    def _run(self, action: Any) -> None:
        """Run one action at a time per tab; a bug is logged and reported, never raised."""
        with self.lock:
            start = time.perf_counter()
            try:
                action()
                log.info(
                    "studio: %s in %.0f ms",
                    getattr(action, "__name__", "action"),
                    1e3 * (time.perf_counter() - start),
                )
            except Exception as exc:  # the handlers reply; this is the wiring's own failure
                log.exception("studio: an action of the page failed")
                self.say(h.Reply(False, f"internal error ({type(exc).__name__}: {exc})"))

    def say(self, reply: h.Reply) -> h.Reply:
        """Show ``reply``'s message at the top (and a refusal as a notification too)."""
        if reply.ok:
            self.status.content = reply.message
        else:
            self.status.content = f"**{reply.message}**"
            self.client.add_notification(
                "refused", reply.message, color="red", auto_close_seconds=8.0
            )
        return reply

    # -- reading ----------------------------------------------------------------------------------
    @property
    def current(self) -> str | None:
        return None if self.object.value == NONE else str(self.object.value)

    @property
    def current_task(self) -> str | None:
        typed = self.new_task.value.strip()
        if typed:
            return typed
        return None if self.task.value == NONE else str(self.task.value)

    def refresh(self, select_latest: bool = False) -> None:
        """Re-read the object and task lists, the object, its beliefs and the history."""
        names = h.object_names(self.kb)
        keep = self.current
        chosen = names[-1] if names and (select_latest or keep not in names) else keep
        self.object.options = names or [NONE]
        self.object.value = chosen or NONE
        tasks = self.kb.tasks()
        keep_task = None if self.task.value == NONE else self.task.value
        self.task.options = tasks or [NONE]
        self.task.value = keep_task if keep_task in tasks else (tasks[0] if tasks else NONE)
        self._show()

    def _show(self) -> None:
        name = self.current
        self.plans = None
        self._redraw_plans()
        if name is None:
            self.attributes.content = "no object yet: load a cloud file"
            self._update_answers()
            return
        reply = h.show_object(self.kb, name)
        if not reply.ok:
            self.say(reply)
            return
        draw_object(self.client.scene, reply.data)
        self.attributes.content = "\n\n".join(reply.data["attributes"])
        self._centre = np.asarray(reply.data["centroid"])
        self._hand_to_object()
        centroid = reply.data["centroid"]
        self.client.camera.look_at = centroid
        self.client.camera.position = centroid + np.array([0.45, -0.35, 0.3])
        self.say(reply)
        self._update_answers()

    def _task_changed(self) -> None:
        self.teach_button.label = f"teach for {self.current_task or '(no task)'}"
        self._update_answers()

    def _update_answers(self) -> None:
        """The beliefs of the current object, the history and the suggestions, re-read."""
        self.teach_button.label = f"teach for {self.current_task or '(no task)'}"
        name, task = self.current, self.current_task
        if name is not None:
            reply = h.beliefs(self.kb, name, task)
            if reply.ok:
                rows = [
                    f"- {t}: P = {p:.2f} ({'affords' if d else 'does not afford'}; rule: "
                    f"{'yes' if r else 'no'})"
                    for t, p, d, r in reply.data["rows"]
                ]
                lines = rows + ([""] if rows else []) + reply.data["explanation"]
                self.beliefs.content = "\n\n".join(lines) or reply.message
            else:
                self.beliefs.content = reply.message
        self.history.content = "**history**\n\n" + "\n\n".join(h.history(self.kb))
        hints = h.suggestions(self.kb)
        self.suggest.content = "**what to teach next**\n\n" + (
            "\n\n".join(f"- {s}" for s in hints) or "nothing to suggest yet"
        )

    # -- actions ----------------------------------------------------------------------------------
    def _load(self) -> None:
        upload = self.upload.value
        reply = self.say(
            h.load_cloud(
                self.kb,
                upload.name,
                upload.content,
                self.cloud_name.value,
                segment=bool(self.segment.value),
                viewpoint=np.asarray(self.viewpoint.value, dtype=np.float64),
            )
        )
        if reply.ok:
            names = h.object_names(self.kb)
            self.object.options = names
            self.object.value = reply.data["name"]
            self._show()
            self.say(reply)

    def _label(self, afforded: bool) -> None:
        self._act(lambda name, task: h.label(self.kb, name, task, afforded))

    def _teach(self) -> None:
        pose = h.pose_from_gizmo(self.gizmo.wxyz, self.gizmo.position)
        self._act(lambda name, task: h.teach_grasp(self.kb, name, task, pose))

    def _act(self, teach: Any) -> None:
        """Teach through ``teach(name, task)``; on success the answers update at once."""
        name, task = self.current, self.current_task
        if name is None:
            self.say(h.Reply(False, "error: choose an object first"))
            return
        reply = self.say(teach(name, task or ""))
        if reply.ok:
            tasks = self.kb.tasks()
            self.task.options = tasks
            self.new_task.value = ""
            self.task.value = task
            self._update_answers()
            self.say(reply)

    def _plan(self) -> None:
        if self.current is None:
            self.say(h.Reply(False, "error: choose an object first"))
            return
        reply = self.say(h.plan(self.kb, self.current, self.current_task, int(self.k.value)))
        self.plans = reply.data if reply.ok and len(reply.data["poses"]) else None
        n = 0 if self.plans is None else len(self.plans["poses"])
        self.choice.options = [f"#{i + 1}" for i in range(n)] or [NONE]
        self.choice.value = "#1" if n else NONE
        self._redraw_plans()

    def _selected(self) -> int:
        return 0 if self.choice.value == NONE else int(str(self.choice.value)[1:]) - 1

    def _redraw_plans(self) -> None:
        for handle in self.drawn:  # a node's children go with it
            handle.remove()
        self.drawn = draw_plans(self.client.scene, self.plans, self._selected())

    def _hand_to_grasp(self) -> None:
        if self.plans is None:
            self.say(h.Reply(False, "error: plan first, then move the hand to a planned grasp"))
            return
        i = self._selected()
        self._place_hand(self.plans["poses"][i])
        self.say(h.Reply(True, f"the hand is at grasp #{i + 1}: move it, then teach"))

    def _hand_to_object(self) -> None:
        name = self.current
        if name is None:
            return
        viewpoint = self.kb.view(name).viewpoint
        self._place_hand(_approach_pose(self._centre, viewpoint))

    def _place_hand(self, pose: NDArray[np.float64]) -> None:
        """The teaching hand under a new gizmo at ``pose``; the position fields follow it."""
        self.gizmo = draw_hand(self.client.scene, self.boxes, pose)
        self.gizmo.on_update(lambda _event: self._show_hand_at())
        self._show_hand_at()

    def _show_hand_at(self) -> None:
        self.hand_at.value = tuple(round(float(v), 4) for v in self.gizmo.position)

    def _hand_typed(self) -> None:
        """Typed position fields move the hand (its orientation stays)."""
        self.gizmo.position = np.asarray(self.hand_at.value, dtype=np.float64)
        xyz = ", ".join(f"{v:.3f}" for v in self.hand_at.value)
        self.say(h.Reply(True, f"the hand moved to ({xyz}) m: teach when it holds the object"))

    def _trial(self) -> None:
        from gxprob.studio.trial import run_trial

        grasps = None if self.plans is None else self.plans["grasps"]
        self.trial_text.content = "running the trial in PyBullet ..."
        reply = self.say(
            run_trial(self.kb, self.current or "", self.current_task, grasps, self._selected())
        )
        if reply.ok:
            self.image.image = reply.data["image"]
            self.trial_text.content = f"stage reached: **{reply.data['stage']}**"
            self._update_answers()
            self.say(reply)
        else:
            self.trial_text.content = reply.message


def start(kb: KnowledgeBase, host: str = "127.0.0.1", port: int = 8080) -> Any:
    """Start the studio's server on ``host:port`` (returns the ``viser.ViserServer``; each tab
    that connects gets a :class:`Session`)."""
    try:
        import viser
    except ImportError as exc:
        raise DependencyError(
            "gxprob studio needs viser: pip install 'gxprob[studio]' (or pip install viser)"
        ) from exc

    server = viser.ViserServer(host=host, port=port, label="gxprob studio", verbose=False)
    server.gui.configure_theme(control_width="large", dark_mode=False)
    server.scene.set_up_direction("+z")
    # light without shadows or an environment map: a browser without a GPU draws it fast too
    server.scene.configure_default_lights(enabled=True, cast_shadow=False)
    server.scene.configure_environment_map(None)
    server.scene.add_grid("/grid", width=1.0, height=1.0, cell_size=0.05, position=(0, 0, 0))
    server.initial_camera.position = (0.45, -0.35, 0.4)  # the workspace, where views are taken
    server.initial_camera.look_at = (0.0, 0.0, 0.08)
    server.initial_camera.up = (0.0, 0.0, 1.0)
    sessions: dict[int, Session] = {}

    @server.on_client_connect
    def _connect(client: Any) -> None:
        try:
            sessions[client.client_id] = Session(kb, client)
        except Exception as exc:  # e.g. the database went away: say so on the page
            log.exception("studio: could not open a session for a new tab")
            client.gui.add_markdown(f"**the studio could not start this page: {exc}**")

    @server.on_client_disconnect
    def _disconnect(client: Any) -> None:
        sessions.pop(client.client_id, None)

    server.sessions = sessions  # type: ignore[attr-defined] (for tests and benchmarks)
    return server
