"""The measurement behind issue 14's new-shape-family item: lids with a knob.

A lid is a plate wider than the hand opens (18-20 cm), 2.5-3 cm thick, with a cylindrical knob on
top: the knob is the only part a parallel-jaw hand can hold, from above. The built-in dictionary,
learned on boxes and cylinders, has no prototype for it. One top grasp taught on the knob of one
lid opens a prototype; the top plan on another lid, never taught, is then tried again on the same
fresh scene seeds (``scripts/new_family_eval.py lid TASK`` prints the same figures).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

FRESH = range(900, 916)  # 16 fresh scene seeds, at random yaws (practice.placement)
TEST_LID = {"plate": (0.18, 0.18, 0.03), "knob_radius": 0.012, "knob_height": 0.04}
TAUGHT_LID = {"plate": (0.20, 0.15, 0.025), "knob_radius": 0.014, "knob_height": 0.035}
TAUGHT_GRASP_HEIGHT = 0.045  # m above the table: the knob's middle on the taught lid


def lid_urdf(
    path: Path,
    plate: tuple[float, float, float],
    knob_radius: float,
    knob_height: float,
    mass: float = 0.3,
) -> Path:
    """Write a one-link URDF: a ``plate`` (x, y, z extents, m) standing on z = 0 with a knob
    (a cylinder of ``knob_radius``, ``knob_height``) on its centre. Returns ``path``."""
    px, py, pz = plate

    def part(geometry: str, z: float) -> str:
        at = f'<origin xyz="0 0 {z:.6f}"/>'
        return (
            f"<visual>{at}<geometry>{geometry}</geometry></visual>"
            f"<collision>{at}<geometry>{geometry}</geometry></collision>"
        )

    path.write_text(
        '<?xml version="1.0"?>\n<robot name="lid"><link name="base">'
        f'<inertial><origin xyz="0 0 {pz / 2:.6f}"/><mass value="{mass}"/>'
        '<inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>'
        + part(f'<box size="{px} {py} {pz}"/>', pz / 2)
        + part(f'<cylinder radius="{knob_radius}" length="{knob_height}"/>', pz + knob_height / 2)
        + "</link></robot>\n"
    )
    return path


def top_grasp(centre: np.ndarray, height: float) -> np.ndarray:
    """(4, 4) a grasp from above (approach -z) closing along world x, at ``centre``'s x, y."""
    g = np.eye(4)
    g[:3, 0], g[:3, 2] = (1.0, 0.0, 0.0), (0.0, 0.0, -1.0)
    g[:3, 1] = np.cross(g[:3, 2], g[:3, 0])
    g[:3, 3] = (centre[0], centre[1], height)
    return g


def lid_gain(task: str, folder: str) -> dict:
    """The test lid's top plan on :data:`FRESH` before and after one taught knob grasp."""
    import gxprob as gx
    from gxprob import sim
    from gxprob.knowledge.practice import top_plan_outcomes
    from gxprob.sim.tasks import needs_shelf

    with warnings.catch_warnings():  # PyBullet's and trimesh's chatter
        warnings.simplefilter("ignore")
        root = Path(folder)
        test = sim.ObjectSpec.urdf(str(lid_urdf(root / "test_lid.urdf", **TEST_LID)))
        taught = sim.ObjectSpec.urdf(str(lid_urdf(root / "taught_lid.urdf", **TAUGHT_LID)))
        with gx.KnowledgeBase.open(":memory:") as kb:
            kb.load_pack("paper2014")
            before = top_plan_outcomes(kb, "test lid", test, task, FRESH)
            with sim.Scene(seed=3, shelf=needs_shelf(task)) as scene:
                body = taught.add_to(scene)
                kb.observe(scene.camera.capture(body), name="taught lid")
                grasp = top_grasp(scene.pose(body)[:3, 3], TAUGHT_GRASP_HEIGHT)
                tried = scene.trial(grasp, task=task)
            kb.teach(gx.Demonstration(task=task, object="taught lid", grasp=grasp))
            opened = [r["id"] for r in kb.prototypes() if r["demonstrations"]]
            after = top_plan_outcomes(kb, "test lid", test, task, FRESH)
            return {
                "task": task,
                "before": sum(before),
                "after": sum(after),
                "n": len(FRESH),
                "taught_trial": tried.success,
                "opened": opened,
                "verify": kb.verify(),
            }
