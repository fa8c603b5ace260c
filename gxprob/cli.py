"""The ``gxprob`` command (typer + rich): teach and query a knowledge base from the shell.

``main(argv)`` runs it in-process (the tests call it so); every command takes the knowledge base
as ``--kb PATH`` (a SQLite file, or a SQLAlchemy URL; a missing file is created only by the commands
that teach: :func:`gxprob.cli_common.open_kb`). A gxprob error ends a
command with one red line and exit code 2 (:func:`gxprob.cli_common.guarded`). The planning
commands (``plan``, ``decompose``, ``trials``) live in :mod:`gxprob.cli_planning`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from gxprob import (
    cli_evaluate,
    cli_learning,
    cli_observe,
    cli_planning,
    cli_queries,
    cli_serve,
    cli_studio,
)
from gxprob.cli_common import (
    COMPLETE_VAR,
    EXIT_ERROR,
    CreateOption,
    KbOption,
    console,
    guarded,
    print_error,
    root_options,
)
from gxprob.cli_common import open_kb as _open
from gxprob.cli_queries import _disagreement  # noqa: F401  (the tests' entry)
from gxprob.errors import GxprobError, ValidationError

__all__ = ["app", "main"]

app = typer.Typer(
    add_completion=False, no_args_is_help=True, help="gxprob: task-oriented grasp transfer"
)
kb_app = typer.Typer(no_args_is_help=True, help="inspect, export and import knowledge bases")
app.add_typer(kb_app, name="kb")


app.callback()(root_options)


@kb_app.command("export")
@guarded
def export(
    folder: Annotated[Path, typer.Argument(help="a new folder for the pack")],
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
) -> None:
    """Export the knowledge base as a pack (views as .npz, current demonstrations as YAML)."""
    from gxprob.knowledge.export import export_pack

    with _open(kb, create=create) as base:
        root = export_pack(base, folder)
        console.print(f"exported {len(base.objects())} objects to {root}")


@kb_app.command("import")
@guarded
def import_(
    folder: Annotated[Path, typer.Argument(help="a pack folder (from kb export, or any pack)")],
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
) -> None:
    """Import a pack folder into the knowledge base (idempotent)."""
    with _open(kb, create=create, teaches=True) as base:
        counts = base.load_pack(folder)
        console.print(f"imported {folder}: {counts}")


@app.command()
@guarded
def teach(
    obj: Annotated[str, typer.Argument(metavar="OBJECT", help="object name")],
    task: Annotated[str, typer.Argument(metavar="TASK", help="task name")],
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    fraction: Annotated[
        float | None, typer.Option(help="grasp fraction of the main axis, 0 = bottom")
    ] = None,
    negative: Annotated[
        bool, typer.Option("--negative", help="the object does NOT afford the task")
    ] = False,
) -> None:
    """Teach that OBJECT affords TASK (optionally where to grasp it), or with --negative that it
    does not. OBJECT comes first, as in affords, fraction, why and practice."""
    from gxprob.knowledge.records import Demonstration

    with _open(kb, create=create, teaches=True) as base:
        names = {o.name for o in base.objects()}
        if obj not in names and task in names:  # the order of earlier releases: TASK OBJECT
            raise ValidationError(
                f"gxprob teach takes OBJECT TASK (the order of affords, fraction and why); "
                f"{task!r} is an object and {obj!r} is not: gxprob teach {task!r} {obj!r}"
            )
        demo_id = base.teach(
            Demonstration(task=task, object=obj, grasp=fraction, afforded=not negative)
        )
        console.print(
            f"demonstration {demo_id}: {obj} / {task} ({'negative' if negative else 'positive'})"
        )


@app.command("load-pack")
@guarded
def load_pack(
    name: Annotated[str, typer.Argument(help="a shipped pack (paper2014) or a pack folder")],
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    scenario: Annotated[str | None, typer.Option(help="which demonstrations to teach")] = None,
) -> None:
    """Import a knowledge pack (idempotent)."""
    with _open(kb, create=create, teaches=True) as base:
        counts = base.load_pack(name, scenario=scenario)
        console.print(f"loaded {name}: {counts}")


def _figure(value: object) -> str:
    """A report's figure: floats (alone or in lists) to 3 significant digits."""
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_figure(v) for v in value) + "]"
    return str(value)


def _print_step(step) -> None:
    console.print(f"[bold]>[/] {step.command}\n  {step.message}")
    if step.values:
        table = Table(show_header=True, box=None, padding=(0, 2))
        for key in step.values:
            table.add_column(key)
        table.add_row(*(_figure(v) for v in step.values.values()))
        console.print(table)


@app.command()
@guarded
def session(
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    script: Annotated[
        Path | None, typer.Option(help="run the commands of this file instead of prompting")
    ] = None,
    seed: Annotated[int, typer.Option(help="seed of the simulated views")] = 0,
) -> None:
    """An incremental teaching session: observe, label, demonstrate, ask, and watch the posteriors move.

    Commands: observe <name> <file> | observe <name> box <x> <y> <z> | observe <name> cylinder r=<radius> h=<height>
    (m),
    label <object> <task> yes|no, demonstrate <object> <task> <fraction>, ask <object> <task>,
    where <object> <task>, suggest [k], pack <name> [scenario], expect <object> <task> affords|not;
    quit to end.
    """
    from gxprob.knowledge.session import Session

    with _open(kb, create=create, teaches=True) as base:
        if script is not None:
            if not script.is_file():
                raise ValidationError(
                    f"no session script at {script}; give the path of a text file"
                )
            runner = Session(base, base_dir=script.parent, seed=seed)
            for step in runner.run(script.read_text().splitlines()):
                _print_step(step)
            return
        runner = Session(base, seed=seed)
        console.print("teaching session; type a command, 'quit' to end (see gxprob session --help)")
        while True:
            try:
                text = console.input("[bold cyan]gxprob> [/]")
            except EOFError:
                break
            if text.strip().lower() in ("quit", "exit"):
                break
            try:
                for step in runner.run([text]):
                    _print_step(step)
            except GxprobError as exc:  # a bad command does not end an interactive session
                print_error(exc)


@app.command()
@guarded
def demo(
    out: Annotated[Path, typer.Option(help="report folder")] = Path("gxprob-report"),
    execute: Annotated[
        bool, typer.Option(help="plan and execute Fig. 6's grasps in PyBullet")
    ] = True,
    seed: Annotated[int, typer.Option(help="seed of views, planner and trials")] = 0,
) -> None:
    """Reproduce the 2014 paper's Fig. 3-6, plan and execute its inferred grasps, write a report."""
    from rich.progress import Progress

    from gxprob import demo as demo_module

    with Progress(console=console, transient=True) as progress:
        progress.add_task("teaching the paper2014 pack and computing the figures", total=None)
        report, folder = demo_module.run_demo(out, execute=execute, seed=seed)
    t3 = Table(title="Fig. 3: attributes from one view (gxprob | paper)")
    for col in ("object", "b/a", "c/a", "l_o/l_g", "roundness"):
        t3.add_column(col)
    for name, row in report.fig3.items():
        e, p = row["elongation"], row["paper"]
        t3.add_row(
            name,
            f"{e[0]:.3f} | {p['elongation'][0]:.2f}",
            f"{e[1]:.3f} | {p['elongation'][1]:.2f}",
            f"{row['size']:.3f} | {p['size']:.2f}",
            f"{row['roundness']:.2f}",
        )
    console.print(t3)
    f4 = report.fig4
    t4 = Table(title="Fig. 4: induction for pour (positives: spray, salt cuboid; negative: potato)")
    for col in ("object", "P(affords)", "rule"):
        t4.add_column(col)
    for name, row in f4["queries"].items():
        t4.add_row(name, f"{row['probability']:.3f}", "affords" if row["rule"] else "does not")
    console.print(t4)
    console.print(
        f"relabelling the potato as pourable: relevance of elongation "
        f"{f4['elongation_relevance_before_relabel']:.2f} -> {f4['elongation_relevance_after_relabel']:.2f}"
    )
    t5 = Table(title="Fig. 5: task-constraint modes (paper: the demonstrated fractions)")
    for col in ("task", "mode", "paper demonstrations"):
        t5.add_column(col)
    for task, row in report.fig5.items():
        t5.add_row(
            task,
            f"{row['mode']:.3f}",
            ", ".join(f"{v:.2f}" for v in row["paper_demonstrations"].values()),
        )
    console.print(t5)
    t6 = Table(title="Fig. 6: inferred grasp fractions (gxprob | paper)")
    for col in ("object", "task", "gxprob", "paper", "why they differ"):
        t6.add_column(col)
    for row in report.fig6:
        t6.add_row(
            row["object"],
            row["task"],
            f"{row['gxprob']:.2f}",
            f"{row['paper']:.2f}",
            row["why_different"],
        )
    console.print(t6)
    if report.executed:
        tx = Table(title="Fig. 6, executed in PyBullet: plan with f1 * f2, run the task's trial")
        for col in ("object", "task", "planned", "inferred", "paper", "trial"):
            tx.add_column(col)
        for row in report.executed:
            planned = "-" if row["planned"] is None else f"{row['planned']:.2f}"
            inferred = f"{row['inferred']:.2f}" if "inferred" in row else "-"
            trial = "success" if row["success"] else f"failed ({row['stage']})"
            tx.add_row(row["object"], row["task"], planned, inferred, f"{row['paper']:.2f}", trial)
        console.print(tx)
        for row in report.executed:  # say why a grasp could not be planned
            if row.get("reason"):
                console.print(f"[dim]{row['object']} / {row['task']}: {row['reason']}[/]")
    console.print(f"report written to [bold]{folder}[/] (report.json and PNG figures)")


kb_app.command("info")(guarded(cli_queries.info))
app.command("affords")(guarded(cli_queries.affords))
app.command("fraction")(guarded(cli_queries.fraction))
app.command("suggest")(guarded(cli_queries.suggest))
app.command("why")(guarded(cli_queries.why))
app.command("history")(guarded(cli_queries.history))
app.command("observe")(guarded(cli_observe.observe))
app.command("plan")(guarded(cli_planning.plan))
app.command("decompose")(guarded(cli_planning.decompose))
app.command("trials")(guarded(cli_planning.trials))
app.command("practice")(guarded(cli_learning.practice))
app.command("prototypes")(guarded(cli_learning.prototypes))
app.command("evaluate")(guarded(cli_evaluate.evaluate))
app.command("serve")(guarded(cli_serve.serve))
app.command("studio")(guarded(cli_studio.studio))


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 with a message for gxprob errors)."""
    if COMPLETE_VAR in os.environ:  # the shell's completion script asks for completions
        from typer.completion import completion_init

        completion_init()
    try:
        code = app(args=argv, prog_name="gxprob", standalone_mode=False)
    except GxprobError as exc:  # raised outside a command (guarded handles the commands' own)
        print_error(exc)
        return EXIT_ERROR
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except typer.Abort:
        return 1
    except typer.TyperException as exc:  # usage errors: unknown command, bad option
        show = getattr(exc, "show", None)
        if show is not None:
            show()
        return int(getattr(exc, "exit_code", 2))
    return code if isinstance(code, int) else 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
