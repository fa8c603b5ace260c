"""Issue 16: the rates at scale in ``make bench``'s report, each with its Wilson 95 % interval, from
the evaluation harness (``gxprob.evaluation``) on objects that chose nothing, with execution noise
(3 mm, 5 degrees):

- Table 2's overall success on ``procedural:0-199`` with four cameras, beside the paper's real
  robot (57 % on 19 objects: a different world, quoted for scale, not a baseline of the code);
- the task planner's success on ``procedural:200-239`` for store, pour and shake at 3 seeds.

``GXPROB_BENCH_QUICK=1`` takes 20 and 5 objects. Both use 2 worker processes (a few minutes).
"""

from __future__ import annotations

import os
import tempfile

from gxprob.decomposition.campaign.evaluation import PAPER_TABLE2

QUICK = os.environ.get("GXPROB_BENCH_QUICK") == "1"


def _at_scale(kind: str, objects: str, label: str, baseline: tuple, **options) -> dict:
    """One row: the harness's overall rate of ``kind`` on ``objects`` with its interval."""
    from gxprob.evaluation import evaluate

    with tempfile.TemporaryDirectory() as out:
        summary, _ = evaluate(kind, [objects], out, workers=2, figures=False, **options)
    rate = summary.overall
    lo, hi = rate.interval
    return {
        "name": f"{label}: {rate.k}/{rate.n}, Wilson 95 % [{100 * lo:.1f}, {100 * hi:.1f}] %",
        "value": 100 * rate.value,
        "unit": "%",
        "baseline_name": baseline[0],
        "baseline_value": baseline[1],
        "target": "a rate with its interval (no target)",
        "higher_is_better": True,
    }


def bench_table2_at_scale() -> dict:
    objects = "procedural:0-19" if QUICK else "procedural:0-199"
    paper = ("the paper's real robot (19 objects)", 100 * PAPER_TABLE2["overall"])
    return _at_scale("decomposition", objects, f"Table 2 overall, {objects}, four cameras",
                     paper, pairs=2)  # fmt: skip


def bench_planner_at_scale() -> dict:
    objects = "procedural:200-204" if QUICK else "procedural:200-239"
    label = f"task planner, {objects}, store / pour / shake x 3 seeds"
    return _at_scale("planner", objects, label, (None, None), seeds=3)
