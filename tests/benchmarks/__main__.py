"""Run every benchmark, print each figure beside its baseline (measured in the same run) as a ratio,
and write ``reports/bench.md`` and ``reports/bench.json``.

A benchmark is a function ``bench_*`` in a module ``tests/benchmarks/bench_*.py`` that returns one
dict or a list of dicts with the keys ``name``, ``value``, ``unit``, ``baseline_name``,
``baseline_value`` (None when the issue names no baseline), ``target`` (a short text) and optionally
``higher_is_better`` (default False: times), ``target_value`` (the target as a number in ``unit``)
and ``met`` (a bool the benchmark decides itself, e.g. for a ratio). The report's ``met`` column is
``met`` when given, else the comparison of ``value`` with ``target_value``, else ``-``.

Usage: ``python -m tests.benchmarks [substring ...]`` runs the benchmarks whose name contains one
of the substrings; such a filtered run replaces only their rows in the existing report.
"""

from __future__ import annotations

import importlib
import json
import platform
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

HERE = Path(__file__).parent
REPORTS = HERE.parent.parent / "reports"


def _collect(selection: list[str]) -> list[tuple[str, Any]]:
    found = []
    for path in sorted(HERE.glob("bench_*.py")):
        module = importlib.import_module(f"tests.benchmarks.{path.stem}")
        for name in sorted(dir(module)):
            if name.startswith("bench_") and callable(getattr(module, name)):
                full = f"{path.stem}.{name}"
                if not selection or any(s in full for s in selection):
                    found.append((full, getattr(module, name)))
    return found


def _ratio(row: dict[str, Any]) -> float | None:
    base, value = row.get("baseline_value"), row.get("value")
    if base in (None, 0) or value in (None, 0):
        return None
    return float(value) / float(base)


def _met(row: dict[str, Any]) -> bool | None:
    if row.get("met") is not None:
        return bool(row["met"])
    target, value = row.get("target_value"), row.get("value")
    if target is None or value is None:
        return None
    return (
        float(value) >= float(target)
        if row.get("higher_is_better")
        else float(value) <= float(target)
    )


def main(argv: list[str] | None = None) -> int:
    selection = list(sys.argv[1:] if argv is None else argv)
    console = Console()
    rows: list[dict[str, Any]] = []
    failures = 0
    for full, fn in _collect(selection):
        console.print(f"[bold]running[/] {full}")
        start = time.perf_counter()
        try:
            out = fn()
        except Exception:  # a failing benchmark is reported, the others still run
            failures += 1
            console.print(f"[red]failed[/] {full}\n{traceback.format_exc()}")
            continue
        for row in out if isinstance(out, list) else [out]:
            row = dict(row)
            row["benchmark"] = full
            row["ratio"] = _ratio(row)
            row["met"] = _met(row)
            row["seconds"] = time.perf_counter() - start
            rows.append(row)
    if selection and (REPORTS / "bench.json").is_file():
        # a filtered run updates the rows of the benchmarks it ran and keeps the others
        ran = {r["benchmark"] for r in rows}
        old = json.loads((REPORTS / "bench.json").read_text()).get("results", [])
        rows = [r for r in old if r.get("benchmark") not in ran] + rows
    table = Table(title="gxprob benchmarks")
    for col in ("name", "value", "baseline", "ratio", "target", "met"):
        table.add_column(col)
    md = ["| name | value | baseline | ratio | target | met |", "|---|---|---|---|---|---|"]
    for r in rows:
        base = (
            "-"
            if r.get("baseline_value") is None
            else f"{r['baseline_value']:.4g} {r['unit']} ({r['baseline_name']})"
        )
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.3g}"
        met = {True: "yes", False: "no", None: "-"}[_met(r)]  # rows of an older report too
        cells = (
            r["name"],
            f"{r['value']:.4g} {r['unit']}",
            base,
            ratio,
            str(r.get("target", "")),
            met,
        )
        table.add_row(*cells)
        md.append("| " + " | ".join(cells) + " |")
    console.print(table)
    REPORTS.mkdir(exist_ok=True)
    meta = {"python": platform.python_version(), "machine": platform.machine(), "time": time.time()}
    (REPORTS / "bench.json").write_text(json.dumps({"meta": meta, "results": rows}, indent=2))
    (REPORTS / "bench.md").write_text("# gxprob benchmarks\n\n" + "\n".join(md) + "\n")
    console.print(f"wrote {REPORTS / 'bench.md'} and {REPORTS / 'bench.json'}")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
