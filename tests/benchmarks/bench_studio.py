"""Issue 17 item 3: the studio answers a plan request on a 20k-point view within the planner's own
time plus 200 ms.

The view: bench_planner's 20k-point half cylinder (a spray bottle, 1 mm apart, exact normals),
observed into a SQLite knowledge base holding the paper2014 pack (task "pour"). The studio's path
of a "plan" click: :func:`gxprob.studio.handlers.plan` (``kb.plan`` and the drawing data) and
:func:`gxprob.studio.drawing.draw_plans` into a running viser server's scene (the hands' boxes
queued for the browser). Baseline: ``kb.plan`` alone with the same seeds. Median of 5 seeds each,
after a warm-up; met when the studio's median is at most the baseline's plus 200 ms.
"""

from __future__ import annotations

import socket
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import gxprob as gx
from tests.benchmarks.bench_planner import view_20k

SEEDS = range(5)
NAME = "bench spray 20k"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _median_ms(fn: Any) -> float:
    fn(100)  # warm-up
    times = []
    for seed in SEEDS:
        start = time.perf_counter()
        fn(seed)
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def bench_studio_plan_20k() -> dict[str, Any]:
    from gxprob.studio import handlers
    from gxprob.studio.app import start
    from gxprob.studio.drawing import draw_plans

    with (
        tempfile.TemporaryDirectory() as folder,
        gx.KnowledgeBase.open(Path(folder) / "kb.sqlite") as kb,
    ):
        kb.load_pack("paper2014")
        kb.observe(view_20k(), NAME)
        server = start(kb, port=_free_port())
        drawn: list[Any] = []

        def studio(seed: int) -> None:
            reply = handlers.plan(kb, NAME, "pour", k=5, seed=seed)
            assert reply.ok, reply.message
            for handle in drawn:
                handle.remove()
            drawn[:] = draw_plans(server.scene, reply.data, 0)

        try:
            direct = _median_ms(lambda seed: kb.plan(NAME, "pour", k=5, seed=seed))
            through = _median_ms(studio)
        finally:
            server.stop()
    return {
        "name": "studio plan request, 20k-point view (handler + drawing), median of 5",
        "value": through,
        "unit": "ms",
        "baseline_name": "kb.plan alone, same seeds",
        "baseline_value": direct,
        "target": "<= kb.plan + 200 ms",
        "target_value": direct + 200.0,
        "met": through <= direct + 200.0,
    }
