"""Compare the trials of this checkout with those of a baseline commit on the evaluation's mesh
objects: outcomes (success, stage) and every field, with the predicted and the whole hold.

    GXPROB_SHARED=../shared OMP_NUM_THREADS=1 .venv/bin/python scripts/mesh_trials_identity.py \\
        [--baseline COMMIT] [--sets procedural:0-99 ycb]

Each object is tried at the decomposition's top grasp (the paper's two cameras), at seeds 0-3 with
the default execution noise (3 mm, 5 degrees) and seeds 10-11 with 1 cm, 10 degrees; both codes
run the same jobs (``tests/benchmarks/_mesh_trials_worker.py``, one process each). Prints, per
setting, the trials whose outcome differs, then those differing in any field. Session 8 (issue 16
item 4): 0 outcomes of 696 differ; with the whole hold, 0 fields. Session 9 (against main
``71a8c7d``, the bench's baseline): 0 fields of 696 differ, with the predicted and the whole hold.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.benchmarks import bench_sim_meshes as bench  # noqa: E402

SETTINGS = {
    "3 mm / 5 deg, seeds 0-3": {"seeds": [0, 1, 2, 3]},
    "1 cm / 10 deg, seeds 10-11": {"seeds": [10, 11], "noise": [0.01, math.radians(10.0)]},
}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=bench.BASELINE_COMMIT)
    parser.add_argument("--sets", nargs="+", default=["procedural:0-99", "ycb"])
    args = parser.parse_args(argv)
    os.environ["GXPROB_BENCH_BASELINE"] = args.baseline
    objects = bench.grasps(tuple(args.sets))
    differing = 0
    with tempfile.TemporaryDirectory() as tmp:
        base = bench.baseline(Path(tmp))
        if base is None:
            print(f"cannot get the baseline {args.baseline} (git archive failed)")
            return 2
        for label, setting in SETTINGS.items():
            for hold, config in (("predicted hold", {}), ("whole hold", {"hold_tolerance": 0.0})):
                jobs = Path(tmp) / "jobs.json"
                jobs.write_text(json.dumps({"objects": objects, **setting, "config": config}))
                old = bench.campaign(base, jobs, "local", 1)
                new = bench.campaign(ROOT, jobs, "local", 1)
                outcome, fields = bench.differences(old["outcomes"], new["outcomes"])
                differing += outcome
                print(
                    f"{label}, {hold}: {len(new['outcomes'])} trials, outcomes differing "
                    f"{outcome}, any field {fields}; {old['rate']:.1f} -> {new['rate']:.1f} trials/s"
                )
    return 1 if differing else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
