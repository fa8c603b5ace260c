"""Plans and PyBullet trials with hands read from robot descriptions (issue 19 item 4).

    PYTHONPATH=. OMP_NUM_THREADS=1 .venv/bin/python scripts/gripper_eval.py [default|panda|wsg50 ...]

For each hand: a knowledge base opened with it (the paper2014 pack), each of the pack's four
objects (boxes turned 0.4 rad about z) for each of the three tasks at planner seeds 0 and 1, a
view from the simulated camera, ``kb.plan`` and a trial of the top plan in a scene whose hand is
built from the same spec (scene seed 1): 24 trials per hand. Prints one line per trial and the
success rate with its Wilson 95 % interval (no plan counts as a failure).

The Panda is ``franka_panda/panda.urdf`` of pybullet_data with ``palm_link="panda_hand"`` (its
URDF's effort limit, 20 N per finger; ``panda70``: the real hand's 70 N continuous force); the
WSG 50 is ``gripper/wsg50_one_motor_gripper_new_free_base.sdf`` with ``max_force=80.0`` (the
real hand's grip force; the SDF's effort limit is 1 N).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import yaml

TASKS = ("shake", "pour", "store")


def hands() -> dict:
    import pybullet_data

    from gxprob.hand import DEFAULT_GRIPPER, GripperSpec

    data = Path(pybullet_data.getDataPath())
    return {
        "default": lambda: DEFAULT_GRIPPER,
        "panda": lambda: GripperSpec.from_urdf(
            data / "franka_panda" / "panda.urdf", palm_link="panda_hand"
        ),
        "panda70": lambda: GripperSpec.from_urdf(
            data / "franka_panda" / "panda.urdf", palm_link="panda_hand", max_force=70.0
        ),
        "wsg50": lambda: GripperSpec.from_urdf(
            data / "gripper" / "wsg50_one_motor_gripper_new_free_base.sdf", max_force=80.0
        ),
    }


def run(which: str, seeds: tuple[int, ...] = (0, 1)) -> tuple[int, int]:
    import gxprob as gx
    from gxprob import sim
    from gxprob.errors import ValidationError

    spec = hands()[which]()
    root = Path(gx.__file__).resolve().parent.parent
    pack = yaml.safe_load((root / "kb" / "paper2014" / "pack.yaml").read_text())["objects"]
    kb = gx.KnowledgeBase.open(":memory:", gripper=spec)
    kb.load_pack("paper2014")
    wins = n = 0
    for o in pack:
        for task in TASKS:
            for seed in seeds:
                with sim.Scene(seed=1, shelf=(task == "store"), gripper=spec) as scene:
                    yaw = (
                        [0, 0, math.sin(0.2), math.cos(0.2)]
                        if o["shape"]["kind"] == "box"
                        else None
                    )
                    body = sim.ObjectSpec.from_shape(o["shape"], orientation=yaw).add_to(scene)
                    obj = kb.observe(scene.camera.capture(body), name=f"sim {o['name']} {task}")
                    try:
                        gs = kb.plan(obj, task, k=3, seed=seed)
                    except ValidationError:
                        outcome = "no plan"
                    else:
                        result = scene.trial(gs[0], task=task)
                        wins += bool(result.success)
                        outcome = f"{result.success} {result.stage}"
                n += 1
                print(which, o["name"], task, seed, outcome, flush=True)
    kb.close()
    return wins, n


def main(argv: list[str]) -> int:
    from gxprob.evaluation.report import wilson

    for which in argv or ["default", "panda", "wsg50"]:
        k, n = run(which)
        lo, hi = wilson(k, n)
        print(f"{which}: {k} of {n} ({k / n:.0%}; Wilson 95 % [{lo:.2f}, {hi:.2f}])", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
