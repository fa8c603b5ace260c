"""The learning commands of ``gxprob``: ``practice`` (plan, try in PyBullet, record, with a progress
bar and the learning curve as a PNG) and ``prototypes`` (the knowledge base's dictionary with its
provenance). :mod:`gxprob.cli` registers them on the app."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn
from rich.table import Table

from gxprob.cli_common import CreateOption, KbOption, console, open_kb
from gxprob.cli_json import JsonOption, print_json

__all__ = ["practice", "prototypes"]


def practice(
    obj: Annotated[
        str, typer.Argument(metavar="OBJECT", help="an object with a simulated counterpart")
    ],
    task: Annotated[str, typer.Argument(metavar="TASK", help="a task with a demonstrated grasp")],
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    trials: Annotated[int, typer.Option(help="practice trials")] = 20,
    workers: Annotated[int, typer.Option(help="trials at once (batched Thompson sampling)")] = 1,
    seed: Annotated[int, typer.Option(help="seed of placements, views, plans and noise")] = 0,
    curve: Annotated[
        Path | None,
        typer.Option(help="PNG of the learning curve (default: practice-OBJECT-TASK.png)"),
    ] = None,
) -> None:
    """Practise OBJECT for TASK in PyBullet: plan with exploration, try, record; print the curve."""
    with (
        open_kb(kb, create=create) as base,
        Progress(
            "[progress.description]{task.description}",
            BarColumn(),
            MofNCompleteColumn(),
            TimeRemainingColumn(),
            console=console,
        ) as bar,
    ):
        job = bar.add_task(f"practising {escape(obj)} for {escape(task)}", total=trials)
        result = base.practice(
            obj,
            task,
            trials=trials,
            workers=workers,
            seed=seed,
            progress=lambda done, _n: bar.update(job, completed=done),
        )
    table = Table(title=f"practice: {escape(result.object)}, {escape(result.task)}")
    for column in ("trial", "outcome", "prototype", "fraction", "running rate"):
        table.add_column(column, justify="right")
    for row, rate in zip(result.trials, result.curve, strict=True):
        outcome = "[green]success[/]" if row["success"] else f"[red]{escape(str(row['stage']))}[/]"
        fraction = "-" if row.get("fraction") is None else f"{row['fraction']:.2f}"
        proto = "-" if row.get("prototype") is None else str(row["prototype"])
        table.add_row(str(row["index"]), outcome, proto, fraction, f"{rate:.2f}")
    console.print(table)
    out = curve or Path(f"practice-{_stem(result.object)}-{_stem(result.task)}.png")
    result.plot(out)
    console.print(f"{int(result.successes.sum())} of {len(result.trials)} succeeded; curve: {out}")


def _stem(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_") or "object"


def prototypes(
    kb: KbOption = "gxprob.sqlite", create: CreateOption = False, as_json: JsonOption = False
) -> None:
    """The knowledge base's prototype dictionary: provenance, usage and trial record of each."""
    with open_kb(kb, create=create) as base:
        rows = base.prototypes()
    if as_json:  # the kernels' points (a representative part) in the prototype's own frame
        print_json(rows)
        return
    table = Table(title=f"{len(rows)} prototypes")
    for column in ("id", "origin", "demonstrations", "parts", "usage", "trials (success / all)"):
        table.add_column(column, justify="right")
    for r in rows:
        tried = ", ".join(
            f"{escape(t)} {s['successes']}/{s['successes'] + s['failures']}"
            for t, s in sorted(r["success"].items())
        )
        demos = ", ".join(str(d) for d in r["demonstrations"][:8])
        if len(r["demonstrations"]) > 8:
            demos += ", ..."
        table.add_row(str(r["id"]), r["origin"], demos or "-", str(r["count"]),
                      f"{r['usage']:.3f}", tried or "-")  # fmt: skip
    console.print(table)
