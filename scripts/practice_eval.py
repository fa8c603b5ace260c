"""Does practice help? The top plan's success on 8 fresh scene seeds before and after N practice
trials (issue 14's acceptance item), as session 5 measured it:

    OMP_NUM_THREADS=1 .venv/bin/python scripts/practice_eval.py OBJECT TASK [TRIALS [SEEDS]]

OBJECT is ``potato`` (the pack's mashed potato box), ``heavybox`` (7 x 12 x 20 cm, 1.2 kg),
``flatbox`` (2.5 x 16 x 22 cm, 0.5 kg), ``lemon`` (an ellipsoid of 7 x 5.4 x 5.4 cm, 0.12 kg, an
open3d sphere scaled) or a YCB name (from ``$GXPROB_SHARED/datasets/ycb``). The
object is placed at a yaw drawn from each seed (``gxprob.knowledge.practice.placement``), seen by
the simulated camera, observed into a knowledge base holding the paper2014 pack, planned for
(``kb.plan``, top grasp) and tried in PyBullet; the fresh seeds are 900 to 900 + SEEDS - 1
(default 8), practice uses seed 1. Rates print with their Wilson 95 % interval.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

import yaml


def spec_of(name: str):  # -> sim.ObjectSpec
    from gxprob import sim

    root = Path(__file__).resolve().parent.parent
    if name == "potato":
        pack = yaml.safe_load((root / "kb" / "paper2014" / "pack.yaml").read_text())
        shapes = {o["name"]: o["shape"] for o in pack["objects"]}
        return sim.ObjectSpec.from_shape(shapes["mashed potato cuboid"])
    if name == "heavybox":
        return sim.ObjectSpec.box([0.07, 0.12, 0.2], mass=1.2)
    if name == "flatbox":
        return sim.ObjectSpec.box([0.025, 0.16, 0.22], mass=0.5)
    if name == "lemon":  # an ellipsoid 7 x 5.4 x 5.4 cm, 0.12 kg, lying on its side
        import tempfile

        import numpy as np
        import open3d as o3d

        path = Path(tempfile.gettempdir()) / "gxprob_lemon.obj"
        if not path.exists():
            mesh = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=24)
            v = np.asarray(mesh.vertices) * np.array([0.035, 0.027, 0.027])
            mesh.vertices = o3d.utility.Vector3dVector(v)
            o3d.io.write_triangle_mesh(str(path), mesh)
        return sim.ObjectSpec.mesh(str(path), mass=0.12)
    shared = Path(os.environ.get("GXPROB_SHARED", root.parent / "shared"))
    return sim.ycb_object(shared / "datasets" / "ycb", name)


def _rate(outcomes: list[bool]) -> str:
    k, n, z = sum(outcomes), len(outcomes), 1.959964  # Wilson 95 %
    centre, half = (k + z * z / 2) / (n + z * z), z * ((k * (n - k) / n + z * z / 4) ** 0.5)
    lo, hi = centre - half / (n + z * z), centre + half / (n + z * z)
    return f"{sum(outcomes)}/{len(outcomes)} [{100 * lo:.0f}, {100 * hi:.0f}] %"


def main(argv: list[str]) -> int:
    import gxprob as gx
    from gxprob import sim
    from gxprob.knowledge.practice import top_plan_outcomes

    if len(argv) not in (2, 3, 4):
        print(__doc__)
        return 2
    warnings.simplefilter("ignore")
    name, task = argv[0], argv[1]
    trials = int(argv[2]) if len(argv) >= 3 else 20
    n = int(argv[3]) if len(argv) == 4 else 8
    spec = spec_of(name)
    kb = gx.KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014")
    with sim.Scene(seed=7) as scene:
        kb.observe(scene.camera.capture(spec.add_to(scene)), name=name, simulated=spec)
    fresh = range(900, 900 + n)
    before = top_plan_outcomes(kb, name, spec, task, fresh)
    start = time.time()
    result = kb.practice(name, task, trials=trials, seed=1)
    after = top_plan_outcomes(kb, name, spec, task, fresh)
    print(f"{name} {task}: before {_rate(before)}, practice {int(result.successes.sum())}/"
          f"{trials} in {time.time() - start:.0f} s, after {_rate(after)}; verify {kb.verify()}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
