"""Executing the top plan in PyBullet (issue 4 acceptance: success with the task's fraction within
0.1 of the mode), without execution noise, on the **design-selection set**: the pack and the eight
YCB objects below are the objects the planner was tuned beside, so this test guards against
regressions and does not measure generality. The generality claim is
``tests/evaluation/test_headline.py`` (execution noise, procedural objects that chose nothing, a
floor on the lower end of the Wilson interval). The scene builds each paper2014 pack object from its primitive ``shape``, captures
a view with the simulated Kinect, observes it into a knowledge base holding the pack's tasks, plans
and runs a trial with the task's motion.

The eight YCB objects are the first session's eight with the potted-meat and master-chef cans
replaced by the banana and the pear (the two cans, 8.4-9.9 cm across as their README lists them,
joined the dictionary's training objects instead). None of them, and no pack object, is a
training object of the built-in dictionary (test_prototypes checks its metadata).

Each pair runs at four planner seeds (``SEEDS``; scene seed 1), since the figure moves by a few
pairs with the seed; the acceptance item is read as the rate over all 144 trials. Measured
(session 4: the 11 cm hand, the dictionary relearned for it with 18 prototypes, and the planner's
square pads, deeper copies, budget escalation and two-sided relaxed test): 32, 33, 34 and 32 of 36
at seeds 0-3, 131 of 144 (91 %): pack 45 of 48, YCB 86 of 96 (unchanged to session 7: the
plans are identical to the bit, ``scripts/behaviour_dump.py plans``; another machine of the same
kind measured 130, the mustard bottle's store failing there at seeds 2 and 3). Session 3's planner with the 8 cm
hand gave 30, 28, 24 and 26 of 36 (75 %). What fails:
- the mashed potato box's pour (seeds 0, 1 and 3). It is held at its edge, 4 cm from its centre
  of mass, and the 0.76 kg box turns in the pads as the hand tilts;
- the drill's pour (every seed). No feasible grasp lies near the fraction 0.64, where the handle
  meets the barrel: the palm meets the barrel, so the plan takes the handle at 0.45-0.49;
- the drill's store (seeds 0, 1 and 3). At seed 0 the palm meets the battery's unseen side; at
  seed 1 the drill stands on the shelf, but a finger still touches it after the hand backs off;
- the cracker box's pour (seeds 0 and 2) and store (seed 3).
"""

from __future__ import annotations

import math

import pytest
import yaml

import gxprob as gx
from gxprob.errors import ValidationError
from gxprob.knowledge.planning import plan
from gxprob.sim.ycb import PLANNER_EVALUATION
from tests.conftest import ROOT, require_ycb

TASKS = ("store", "pour", "shake")


YCB = PLANNER_EVALUATION


SEEDS = (0, 1, 2, 3)  # planner seeds: the figure moves by a few pairs with the seed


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


@pytest.fixture(scope="module")
def pack_runs() -> list[tuple[bool, float, float]]:
    """(success, fraction, mode) of the 12 pack pairs at each planner seed (48 trials)."""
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
    return out


@pytest.fixture(scope="module")
def ycb_runs() -> list[tuple[bool, float, float]]:
    """(success, fraction, mode) of the 24 YCB pairs at each planner seed (96 trials)."""
    require_ycb()
    kb = gx.KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014")
    out = [run_pair(kb, name, None, t, seed) for seed in SEEDS for name in YCB for t in TASKS]
    kb.close()
    return out


def _successes(out: list[tuple[bool, float, float]]) -> int:
    """Trials that succeed with the planned fraction within 0.1 of the mode."""
    return sum(bool(s) and abs(f - m) <= 0.1 for s, f, m in out)


@pytest.mark.slow
def test_top_plans_execute_on_the_pack_objects(pack_runs) -> None:
    assert sum(abs(f - m) <= 0.1 for _, f, m in pack_runs) >= 46, pack_runs  # measured 48 of 48
    assert _successes(pack_runs) >= 43, pack_runs  # measured 45 of 48 (the potato's pour)


@pytest.mark.slow
def test_top_plans_execute_on_eight_ycb_objects(ycb_runs) -> None:
    assert sum(abs(f - m) <= 0.1 for _, f, m in ycb_runs) >= 90, ycb_runs  # measured 92 of 96
    assert _successes(ycb_runs) >= 84, ycb_runs  # measured 86 of 96


@pytest.mark.slow
def test_top_plans_succeed_on_90_percent_of_the_pairs(pack_runs, ycb_runs) -> None:
    # the acceptance item: 36 (object, task) pairs at four planner seeds, 144 trials
    n = _successes(pack_runs) + _successes(ycb_runs)
    assert n >= 0.9 * (len(pack_runs) + len(ycb_runs)), (n, pack_runs, ycb_runs)  # measured 131
