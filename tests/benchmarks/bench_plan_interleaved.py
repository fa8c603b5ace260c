"""``kb.plan`` on the real views of ``bench_plan_real``, the current code and a baseline planning
the same query one after the other (session 9, issue 15): a ratio that a loaded machine does not
bias.

``bench_plan_real_views`` times the current code and its baseline in two runs of a minute or
more each, one after the other; on a machine shared with other work the load moves between them
(in session 9, the same code measured 1.16 times slower than itself minus a 12 % saving). Here
one process of each checkout (``_plan_real_worker.py serve``, started in sessions of their own,
``OMP_NUM_THREADS=1``) plans query ``i``, the baseline first on even ``i`` and the current code
first on odd ones, so both see the same load within a second. The rows: the median per-query
ratio current / baseline of the wall time and of the CPU time (``time.process_time``, which
the other processes' load affects less), and each side's median, 95th percentile and maximum.
The baseline is commit 5943d35, or the commit in ``$GXPROB_BENCH_BASELINE``
(``bench_plan_real.BASELINE_COMMIT``); ``GXPROB_BENCH_QUICK=1`` takes the 12 quick queries.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from tests.benchmarks.bench_plan_real import (
    BASELINE,
    ROOT,
    WORKER,
    _env,
    _quick,
    baseline_checkout,
    views,
)

__all__ = ["bench_plan_interleaved", "interleaved"]


def _server(checkout: Path, path: Path) -> Any:
    cmd = [sys.executable, str(WORKER), "serve", str(path)]
    env = _env(checkout, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(
        cmd,
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    head = proc.stdout.readline()
    if not head:
        raise RuntimeError(f"the planning process of {checkout} did not start")
    return proc


def interleaved(path: Path, n: int, baseline: Path) -> dict[str, list[dict[str, Any]]]:
    """Each of the ``n`` queries of ``path`` planned by the baseline and the current code in
    turn (which goes first alternates): their rows of times."""
    procs = {"baseline": _server(baseline, path), "current": _server(ROOT, path)}
    out: dict[str, list[dict[str, Any]]] = {"baseline": [], "current": []}
    try:
        for i in range(n):
            for side in ("baseline", "current") if i % 2 == 0 else ("current", "baseline"):
                procs[side].stdin.write(f"{i}\n")
                procs[side].stdin.flush()
                out[side].append(json.loads(procs[side].stdout.readline()))
    finally:
        for proc in procs.values():
            proc.stdin.close()
            proc.wait(timeout=120)
    return out


def bench_plan_interleaved() -> list[dict[str, Any]]:
    """The per-query time ratio current / baseline (wall and CPU), measured interleaved."""
    path, meta = views("quick" if _quick() else "full")
    runs = interleaved(path, len(meta), baseline_checkout())
    rows = []
    for key, what in (("seconds", "wall"), ("cpu", "CPU")):
        cur = np.array([r[key] for r in runs["current"]]) * 1e3
        old = np.array([r[key] for r in runs["baseline"]]) * 1e3
        figures = {
            side: {
                "median": float(np.median(t)),
                "p95": float(np.percentile(t, 95)),
                "max": float(t.max()),
            }
            for side, t in (("current", cur), ("baseline", old))
        }
        rows.append(
            {
                "name": f"kb.plan {what} time per query, current / baseline, interleaved "
                f"({len(meta)} queries, median ratio)",
                "value": float(np.median(cur / old)),
                "unit": "x",
                "baseline_name": None,
                "baseline_value": None,
                "target": f"< 1 against {BASELINE}",
                "target_value": 1.0,
                "details": figures,
            }
        )
        rows.append(
            {
                "name": f"kb.plan {what} time per query, interleaved, median",
                "value": figures["current"]["median"],
                "unit": "ms",
                "baseline_name": BASELINE,
                "baseline_value": figures["baseline"]["median"],
                "target": "<= 150 ms on 2 cores" if what == "wall" else "-",
                "target_value": 150.0 if what == "wall" else None,
            }
        )
    return rows
