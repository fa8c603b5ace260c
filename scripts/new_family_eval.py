"""Does a taught grasp carry to a new object of its shape family? Issue 14's first acceptance item:

    OMP_NUM_THREADS=1 .venv/bin/python scripts/new_family_eval.py lid|rods TASK

``lid`` (session 7, the family of tests/knowledge/test_new_family.py): lids with a knob, a plate
wider than the hand opens with a knob on top; one top grasp taught on one lid's knob, the top plan
tried on another lid on 16 fresh scene seeds before and after (tests/knowledge/_new_family.py).

``rods`` (session 5): thin rods lying on the table, as follows.

A knowledge base holding the paper2014 pack plans for a test rod (1.1 cm across, 22 cm long) on 8
fresh scene seeds (900-907, random yaw) and tries the top plan in PyBullet; then a top grasp
(closing across the rod, fingertips 2.5 mm above the table) is taught on another rod (1.4 cm,
18 cm), tried once in simulation, and the test rod, never taught, is planned for again.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np


def rod(radius: float, length: float):  # -> sim.ObjectSpec, lying along the world y axis
    from scipy.spatial.transform import Rotation

    from gxprob import sim

    q = Rotation.from_euler("x", 90, degrees=True).as_quat()
    return sim.ObjectSpec.cylinder(radius, length, mass=0.06, orientation=tuple(q))


def main(argv: list[str]) -> int:
    import gxprob as gx
    from gxprob import sim
    from gxprob.knowledge.practice import top_plan_outcomes
    from gxprob.sim.tasks import needs_shelf

    if len(argv) != 2 or argv[0] not in ("lid", "rods"):
        print(__doc__)
        return 2
    warnings.simplefilter("ignore")
    family, task = argv
    if family == "lid":
        import tempfile

        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        from tests.knowledge._new_family import lid_gain

        with tempfile.TemporaryDirectory() as folder:
            r = lid_gain(task, folder)
        print(f"lids, {task}: before {r['before']}/{r['n']}, after {r['after']}/{r['n']} "
              f"(taught trial {r['taught_trial']}, prototype {r['opened']}); verify {r['verify']}")  # fmt: skip
        return 0
    test, taught = rod(0.0055, 0.22), rod(0.007, 0.18)
    kb = gx.KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014")
    seeds = range(900, 916)
    before = top_plan_outcomes(kb, "test rod", test, task, seeds)
    with sim.Scene(seed=3, shelf=needs_shelf(task)) as scene:
        body = taught.add_to(scene)
        kb.observe(scene.camera.capture(body), name="taught rod")
        centre = scene.pose(body)[:3, 3]
        grasp = np.eye(4)  # from above, closing across the rod
        grasp[:3, 0], grasp[:3, 2] = (1.0, 0.0, 0.0), (0.0, 0.0, -1.0)
        grasp[:3, 1] = np.cross(grasp[:3, 2], grasp[:3, 0])
        grasp[:3, 3] = (centre[0], centre[1], 0.0125)
        tried = scene.trial(grasp, task=task)
    kb.teach(gx.Demonstration(task=task, object="taught rod", grasp=grasp))
    opened = [r["id"] for r in kb.prototypes() if r["demonstrations"]]
    after = top_plan_outcomes(kb, "test rod", test, task, seeds)
    print(f"rods, {task}: before {sum(before)}/16; the taught grasp: {tried.stage} (prototype "
          f"{opened}); after {sum(after)}/16; verify {kb.verify()}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
