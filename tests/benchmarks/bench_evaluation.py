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


def _row(name: str, rate, baseline_name: str, baseline_value, target: str) -> dict:
    lo, hi = rate.interval
    return {
        "name": f"{name}: {rate.k}/{rate.n}, Wilson 95 % [{100 * lo:.1f}, {100 * hi:.1f}] %",
        "value": 100 * rate.value,
        "unit": "%",
        "baseline_name": baseline_name,
        "baseline_value": baseline_value,
        "target": target,
        "higher_is_better": True,
    }


def bench_table2_at_scale() -> dict:
    from gxprob.evaluation import evaluate

    objects = "procedural:0-19" if QUICK else "procedural:0-199"
    with tempfile.TemporaryDirectory() as out:
        summary, _ = evaluate("decomposition", [objects], out, pairs=2, workers=2, figures=False)
    return _row(
        f"Table 2 overall, {objects}, four cameras",
        summary.overall,
        "the paper's real robot (19 objects)",
        100 * PAPER_TABLE2["overall"],
        "a rate with its interval (no target)",
    )


def bench_planner_at_scale() -> dict:
    from gxprob.evaluation import evaluate

    objects = "procedural:200-204" if QUICK else "procedural:200-239"
    with tempfile.TemporaryDirectory() as out:
        summary, _ = evaluate("planner", [objects], out, seeds=3, workers=2, figures=False)
    return _row(
        f"task planner, {objects}, store / pour / shake x 3 seeds",
        summary.overall,
        None,
        None,
        "a rate with its interval (no target)",
    )
