"""Issue 19: commands that need no model start fast. ``gxprob kb info`` on a knowledge base holding
the paper2014 pack, in a fresh process, against ``python -c pass`` in the same run (the
interpreter's own start): the median of 5 runs each. Target: under 1 s."""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUNS = 5


def _seconds(argv: list[str]) -> float:
    times = []
    for _ in range(RUNS):
        start = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bench_kb_info_start() -> dict:
    cli = "import sys; from gxprob.cli import main; sys.exit(main(sys.argv[1:]))"
    with tempfile.TemporaryDirectory() as folder:
        kb = str(Path(folder) / "kb.sqlite")
        subprocess.run([sys.executable, "-c", cli, "load-pack", "paper2014", "--kb", kb],
                       check=True, capture_output=True)  # fmt: skip
        info = _seconds([sys.executable, "-c", cli, "kb", "info", "--kb", kb])
        bare = _seconds([sys.executable, "-c", "pass"])
    return {
        "name": "gxprob kb info, fresh process (median of 5)",
        "value": info,
        "unit": "s",
        "baseline_name": "python -c pass",
        "baseline_value": bare,
        "target": "< 1 s",
        "target_value": 1.0,
    }
