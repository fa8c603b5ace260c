"""``gxprob evaluate decomposition|planner``: the evaluation harness (:mod:`gxprob.evaluation`) from
the shell, with a progress bar and its ETA, the table of rates with Wilson 95 % intervals and the
folder it wrote. :mod:`gxprob.cli` registers it on the app."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

from gxprob.cli_common import console
from gxprob.cli_json import JsonOption, print_json

__all__ = ["evaluate"]


def evaluate(
    kind: Annotated[str, typer.Argument(metavar="KIND", help="decomposition or planner")],
    objects: Annotated[
        list[str],
        typer.Option(
            "--objects",
            help="an object set, repeatable: pack, holdout, ycb[:NAME,...], procedural:A-B "
            "(0-499), folder:PATH",
        ),
    ],
    tasks: Annotated[
        list[str] | None, typer.Option("--tasks", help="planner tasks, repeatable")
    ] = None,
    seeds: Annotated[int, typer.Option(help="seeds per object (and task)")] = 1,
    pairs: Annotated[
        int, typer.Option(help="decomposition: camera pairs (1 the paper's rig, 2 four cameras)")
    ] = 2,
    workers: Annotated[int, typer.Option(help="parallel workers")] = 2,
    backend: Annotated[str, typer.Option(help="process, ray or local")] = "process",
    out: Annotated[Path, typer.Option(help="the run's folder (resumed when it exists)")] = Path(
        "evaluation"
    ),
    restart: Annotated[bool, typer.Option(help="discard a run of other settings in --out")] = False,
    noise_mm: Annotated[float, typer.Option(help="execution noise: position (mm)")] = 3.0,
    noise_deg: Annotated[float, typer.Option(help="execution noise: rotation (degrees)")] = 5.0,
    depth_noise: Annotated[float, typer.Option(help="depth noise, times the Kinect model")] = 1.0,
    elevation: Annotated[
        float | None, typer.Option(help="camera elevation (degrees; default: the usual rigs)")
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Evaluate the decomposition or the task planner on object sets: one row per object, seed
    (and task), resumable after an interruption; writes results.csv, summary.json, results.md and
    PNG figures into --out."""
    import math

    from gxprob.evaluation import evaluate as run
    from gxprob.evaluation.jobs import Conditions
    from gxprob.sim.config import GraspNoise

    noise = (
        GraspNoise(noise_mm / 1000.0, math.radians(noise_deg)) if noise_mm or noise_deg else None
    )

    chosen = tuple(tasks) if tasks else ("store", "pour", "shake")
    columns = (
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, disable=as_json) as bar:
        job = bar.add_task(f"evaluating the {escape(kind)}", total=None)

        def on_row(row: dict, done: int, total: int) -> None:
            bar.update(job, completed=done, total=total)

        summary, rows = run(
            kind, objects, out, tasks=chosen, seeds=seeds, pairs=pairs, workers=workers,
            backend=backend, noise=noise, restart=restart, on_row=on_row,
            conditions=Conditions(depth_noise, elevation),
        )  # fmt: skip
    if as_json:
        print_json({"kind": kind, "rows": len(rows), "out": str(out),
                    "report": str(out / "results.md"), **summary.to_dict()})  # fmt: skip
        return
    table = Table(title=f"{escape(kind)}: {len(rows)} rows in {escape(str(out))}")
    for column in ("rate", "k / n", "Wilson 95 %"):
        table.add_column(column, justify="right")
    for name, r in summary.named_rates(sets=False):
        lo, hi = r.interval
        table.add_row(
            name, f"{r.k} / {r.n}", f"{100 * r.value:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"
        )
    console.print(table)
    cats = ", ".join(f"{escape(c)} {n}" for c, n in summary.categories.items())
    console.print(f"outcomes: {cats or 'none'}")
    for name, why in summary.skipped.items():
        console.print(f"[yellow]skipped[/] {escape(name)}: {escape(why)}")
    console.print(f"report: {escape(str(out / 'results.md'))}")
