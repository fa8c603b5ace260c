"""Importance sampling judged by what users get (issue 15, item 3): the top plan's success in
PyBullet at fixed time budgets, for the importance sampler and for the paper's plain Monte Carlo,
on the same simulated views.

The views are those of ``bench_plan_real`` (the 4 pack objects and the 8 YCB evaluation objects at
3 yaws, for store, pour and shake: 108 queries; ``GXPROB_BENCH_QUICK=1``: 12). For each view and
each sampler, ``kb.plan(..., sampler=, budget_ms=)`` plans with a budget of 50, 100, 200 and
400 ms counted from the call, set-up included (the anytime interface), and the
top grasp is tried in the view's own scene (success as the simulator judges it; no plan: a
failure). Two worker processes share the queries (one thread each).

Rows: the success rate of each sampler at each budget, beside plain Monte Carlo's at the same
budget; and the criterion of the issue, the smallest budget at which the importance sampler
reaches plain Monte Carlo's success at 400 ms, against a third of 400 ms. The curves are written
to ``reports/sampler_budget.json`` (notebook 03 plots them when the file is there).
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from gxprob.evaluation.report import wilson

__all__ = ["bench_sampler_budget"]

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "sampler_budget.json"


def _rows(runs: list[dict[str, Any]]) -> dict[tuple[str, int], dict[str, Any]]:
    import numpy as np

    from tests.benchmarks._budget_worker import BUDGETS_MS, SAMPLERS

    out = {}
    for s in SAMPLERS:
        for b in BUDGETS_MS:
            sel = [r for r in runs if r["sampler"] == s and r["budget_ms"] == b]
            k = sum(r["success"] for r in sel)
            lo, hi = wilson(k, len(sel)) if sel else (0.0, 1.0)
            out[(s, b)] = {
                "successes": k,
                "n": len(sel),
                "rate": k / max(len(sel), 1),
                "wilson": [lo, hi],
                "median_ms": float(np.median([r["time_ms"] for r in sel])) if sel else math.nan,
                "completed": float(
                    np.median([r["completed"] for r in sel if r["completed"] is not None])
                )
                if sel
                else math.nan,
            }
    return out


def bench_sampler_budget() -> list[dict[str, Any]]:
    from tests.benchmarks._budget_worker import BUDGETS_MS, run_share
    from tests.benchmarks._plan_real_worker import queries

    which = "quick" if os.environ.get("GXPROB_BENCH_QUICK") else "full"
    qs = [(i, *q) for i, q in enumerate(queries(which))]
    shares = [qs[0::2], qs[1::2]]
    with ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as pool:
        runs = [r for part in pool.map(run_share, shares) for r in part]
    table = _rows(runs)
    REPORT.parent.mkdir(exist_ok=True)
    REPORT.write_text(
        json.dumps(
            {
                "queries": len(qs),
                "set": which,
                "rows": {f"{s}@{b}": v for (s, b), v in table.items()},
            },
            indent=1,
        )
    )
    rows = []
    for b in BUDGETS_MS:
        imp, mc = table[("importance", b)], table[("monte-carlo", b)]
        rows.append(
            {
                "name": f"top-plan success at {b} ms, importance sampler ({imp['n']} views; "
                f"Wilson {100 * imp['wilson'][0]:.0f}-{100 * imp['wilson'][1]:.0f} %, median "
                f"{imp['median_ms']:.0f} ms, {100 * imp['completed']:.0f} % of the search)",
                "value": 100.0 * imp["rate"],
                "unit": "%",
                "baseline_name": f"plain Monte Carlo at {b} ms ({100 * mc['wilson'][0]:.0f}-"
                f"{100 * mc['wilson'][1]:.0f} %, median {mc['median_ms']:.0f} ms)",
                "baseline_value": 100.0 * mc["rate"],
                "target": "-",
                "higher_is_better": True,
            }
        )
    goal = table[("monte-carlo", 400)]["rate"]
    reach = next((b for b in BUDGETS_MS if table[("importance", b)]["rate"] >= goal), None)
    rows.append(
        {
            "name": "budget at which the importance sampler reaches plain Monte Carlo's success "
            f"at 400 ms ({100 * goal:.0f} %)",
            "value": math.nan if reach is None else float(reach),
            "unit": "ms",
            "baseline_name": "a third of 400 ms",
            "baseline_value": 400.0 / 3.0,
            "target": "<= 133 ms",
            "target_value": 400.0 / 3.0,
            "met": reach is not None and reach <= 400.0 / 3.0,
        }
    )
    return rows
