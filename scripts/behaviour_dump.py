"""Dump what a refactoring must not change, to compare two checkouts to the bit.

    PYTHONPATH=<checkout> OMP_NUM_THREADS=1 .venv/bin/python scripts/behaviour_dump.py WHAT OUT.json
    python scripts/behaviour_dump.py compare A.json B.json

WHAT is one of:
- ``plans``: the plans (hashes of poses, scores, f1, f2; fractions; ESS) of the 36 (object, task)
  pairs of the execution test at planner seeds 0 and 1, on views captured by the simulated camera;
- ``exec-pack`` / ``exec-ycb``: the execution test's trials (plan, then PyBullet; success, stage,
  plan hashes) on the pack objects and on the eight YCB objects, at planner seeds 0-3;
- ``table2``: Table 2 of the shipped decomposition model on the 17 held-out objects;
- ``demo``: the demo's report.

Session 5 ran it on the commit before issue 13 and after it (both IDENTICAL). The YCB objects are
read from ``$GXPROB_SHARED/datasets/ycb`` (``../shared`` beside the checkout by default).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import yaml

TASKS = ("store", "pour", "shake")


def _digest(a: object) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float64).tobytes()).hexdigest()[:16]


def _ycb_dir(root: Path) -> Path:
    return Path(os.environ.get("GXPROB_SHARED", root.parent / "shared")) / "datasets" / "ycb"


def _items(root: Path, which: str) -> list[tuple[str, dict | None]]:
    from gxprob.sim.ycb import PLANNER_EVALUATION

    pack = yaml.safe_load((root / "kb" / "paper2014" / "pack.yaml").read_text())
    objects = [(o["name"], o["shape"]) for o in pack["objects"]]
    ycb = [(n, None) for n in PLANNER_EVALUATION]
    return {"pack": objects, "ycb": ycb, "all": objects + ycb}[which]


def _view(root: Path, name: str, shape: dict | None, task: str, scene):  # -> (body)
    from gxprob import sim

    if shape is None:
        return sim.ycb_object(_ycb_dir(root), name).add_to(scene)
    yaw = [0, 0, math.sin(0.2), math.cos(0.2)] if shape["kind"] == "box" else None
    return sim.ObjectSpec.from_shape(shape, orientation=yaw).add_to(scene)


def _plan_row(kb, obj, name: str, task: str, seed: int) -> dict:
    from gxprob.errors import ValidationError

    try:
        from gxprob.knowledge.planning import plan
    except ImportError:  # a checkout before the architecture of session 5
        from gxprob.planning.api import plan

    try:
        gs = plan(kb, obj, task, k=3, seed=seed)
    except ValidationError as exc:
        return {"name": name, "task": task, "seed": seed, "error": str(exc)[:80]}, None
    row = {
        "name": name,
        "task": task,
        "seed": seed,
        "poses": _digest(gs.poses),
        "scores": _digest(gs.scores),
        "f1": _digest(gs.f1),
        "f2": _digest(gs.f2),
        "fractions": [float(x) for x in gs.fractions],
        "ess": float(gs.ess),
    }
    return row, gs


def dump(what: str) -> object:
    import gxprob as gx
    from gxprob import sim

    root = Path(gx.__file__).resolve().parent.parent
    if what == "table2":
        try:
            from gxprob.decomposition import DecompositionModel
            from gxprob.decomposition.campaign.evaluation import holdout_objects, table2
        except ImportError:  # a checkout before the architecture of session 5
            from gxprob.planning.decomposition import DecompositionModel
            from gxprob.planning.decomposition.evaluation import holdout_objects, table2

        return repr(table2(holdout_objects(_ycb_dir(root)), DecompositionModel.default(), seed=100))
    if what == "demo":
        from gxprob import demo

        report, folder = demo.run_demo(tempfile.mkdtemp(), execute=True, seed=0)
        return [str(report)] + [(p.name, p.read_text()) for p in sorted(folder.glob("*.json"))]
    kb = gx.KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014")
    rows = []
    which = {"plans": "all", "exec-pack": "pack", "exec-ycb": "ycb"}[what]
    seeds = (0, 1) if what == "plans" else (0, 1, 2, 3)
    for seed in seeds if what != "plans" else (None,):
        for name, shape in _items(root, which):
            for task in TASKS:
                with sim.Scene(seed=1, shelf=(task == "store")) as scene:
                    body = _view(root, name, shape, task, scene)
                    obj = kb.observe(scene.camera.capture(body), name=f"sim {name} {task}")
                    for s in seeds if what == "plans" else (seed,):
                        row, gs = _plan_row(kb, obj, name, task, s)
                        if what != "plans" and gs is not None:
                            result = scene.trial(gs[0], task=task)
                            row.update(success=bool(result.success), stage=result.stage)
                        rows.append(row)
    return rows


def compare(a: str, b: str) -> int:
    x, y = (json.loads(Path(p).read_text()) for p in (a, b))
    if x == y:
        print("IDENTICAL", len(x) if isinstance(x, list) else "")
        return 0
    if isinstance(x, list) and isinstance(y, list):
        diffs = [(u, v) for u, v in zip(x, y, strict=False) if u != v]
        for u, v in diffs[:3]:
            print("DIFF\n ", u, "\n ", v)
        print(f"{len(diffs)} rows differ; lengths {len(x)}, {len(y)}")
    else:
        print("DIFF")
    return 1


def main(argv: list[str]) -> int:
    if len(argv) == 3 and argv[0] == "compare":
        return compare(argv[1], argv[2])
    if len(argv) != 2:
        print(__doc__)
        return 2
    warnings.simplefilter("ignore")
    Path(argv[1]).write_text(json.dumps(dump(argv[0]), indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
