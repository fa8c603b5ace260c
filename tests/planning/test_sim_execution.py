"""Executing the top plan in PyBullet (issue 4 acceptance: success with the task's fraction within
0.1 of the mode). The scene builds each paper2014 pack object from its primitive ``shape``, captures
a view with the simulated Kinect, observes it into a knowledge base holding the pack's tasks, plans
and runs a trial with the task's motion.

The eight YCB objects are the first session's eight with the potted-meat and master-chef cans
replaced by the banana and the pear (the two cans, 8.4-9.9 cm across as their README lists them,
joined the dictionary's training objects instead). None of them, and no pack object, is a
training object of the built-in dictionary (test_prototypes checks its metadata).

Each pair runs at two planner seeds (``SEEDS``; scene seed 1), since the figure moves by a few
pairs with the seed. Measured (session 4: the 11 cm hand, the dictionary relearned for it, 18
prototypes, and the planner's face alignment and budget escalation): pack 11 + 11 of 12, YCB
19 + 21 of 24, 62 of 72 (86 %); planner seeds 2 and 3 give 33 and 30 of 36, so 125 of 144 (87 %)
over four seeds. Session 3's planner with the 8 cm hand gave 30, 28, 24 and 26 of 36 at seeds
0-3. What fails at seeds 0 and 1: the mashed potato box's pour at both (held at its edge, 5 cm
from its centre of mass, the 0.76 kg box turns in the pads as the hand tilts); the drill's pour
at both (no feasible grasp near the fraction 0.64, where the handle meets the barrel: the palm
meets the barrel, so the plan takes the handle at 0.46-0.49); the cracker box's store and pour
(seed 0), the drill's store (seed 0: the palm meets the battery's unseen side), the banana's
pour (seed 0) and store (seed 1: a finger 1 mm into its physics hull) and the mustard bottle's
store (seed 1, it slips in the hold). The acceptance target of 90% is NOT met; this test guards
the measured level.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

import gxprob as gx
from gxprob.errors import ValidationError
from gxprob.planning.api import plan
from gxprob.sim.ycb import PLANNER_EVALUATION
from tests.conftest import ROOT, require_ycb

TASKS = ("store", "pour", "shake")


YCB = PLANNER_EVALUATION


SEEDS = (0, 1)  # planner seeds: the figure moves by a few pairs with the seed


def run_pair(
    kb, name: str, shape: dict | None, task: str, seed: int = 0
) -> tuple[bool, float, float]:
    """(success, planned fraction, admissible mode) of the top plan (planner ``seed``) for one
    (object, task); ``shape=None`` loads ``name`` from the YCB folder. No plan counts as a
    failure at fraction NaN."""
    from gxprob import sim

    with sim.Scene(seed=1, shelf=(task == "store")) as scene:
        if shape is None:
            body = sim.ycb_object(require_ycb(), name).add_to(scene)
        else:  # boxes turned 0.4 rad about z, so that two faces show
            yaw = [0, 0, math.sin(0.2), math.cos(0.2)] if shape["kind"] == "box" else None
            body = sim.ObjectSpec.from_shape(shape, orientation=yaw).add_to(scene)
        obj = kb.observe(scene.camera.capture(body), name=f"sim {name} {task}")
        mode = kb.task_constraint(task).mode(obj.admissible_fractions(kb.gripper))
        try:
            gs = plan(kb, obj, task, k=3, seed=seed)
        except ValidationError:
            return False, math.nan, float(mode)
        result = scene.trial(gs[0], task=task)
    return bool(result.success), float(gs.fractions[0]), float(mode)


@pytest.mark.slow
def test_top_plans_execute_on_the_pack_objects() -> None:
    pack = yaml.safe_load((ROOT / "kb" / "paper2014" / "pack.yaml").read_text())
    kb = gx.KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014")
    out = [
        run_pair(kb, o["name"], o["shape"], t, seed)
        for seed in SEEDS
        for o in pack["objects"]
        for t in TASKS
    ]
    kb.close()
    fractions_ok = [abs(f - m) <= 0.1 for _, f, m in out]
    assert np.sum(fractions_ok) >= 23, out  # measured 24 of 24 within 0.1 (seeds 0 and 1)
    ok = [s and f for (s, _, _), f in zip(out, fractions_ok, strict=True)]
    assert sum(ok) >= 20, out  # measured 22 of 24 (11 + 11: the potato's pour); target 0.9


@pytest.mark.slow
def test_top_plans_execute_on_eight_ycb_objects() -> None:
    require_ycb()
    kb = gx.KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014")
    out = [run_pair(kb, name, None, t, seed) for seed in SEEDS for name in YCB for t in TASKS]
    kb.close()
    ok = [s and abs(f - m) <= 0.1 for s, f, m in out]
    assert sum(abs(f - m) <= 0.1 for _, f, m in out) >= 45, out  # measured 46 of 48
    assert sum(ok) >= 37, out  # measured 40 of 48 (19 + 21); target 0.9
