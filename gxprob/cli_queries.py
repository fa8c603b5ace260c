"""The query commands of ``gxprob``: ``kb info``, ``affords``, ``fraction``, ``history``,
``suggest`` and ``why``; each prints tables, or one JSON document with ``--json``
(:mod:`gxprob.cli_json`). :mod:`gxprob.cli` registers them on the app."""

from __future__ import annotations

from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from gxprob.cli_common import CreateOption, KbOption, console, open_kb
from gxprob.cli_json import JsonOption, print_json

__all__ = ["affords", "fraction", "history", "info", "suggest", "why"]

ObjectArg = Annotated[str, typer.Argument(metavar="OBJECT", help="object name")]
TaskArg = Annotated[str, typer.Argument(metavar="TASK", help="task name")]


def _disagreement(belief: Any) -> str:
    """Why the Bayesian verdict and the paper's rule differ, in one sentence."""
    kept = [n for n, ev in belief.evidence.items() if not ev.irrelevant_by_rule]
    top = max(belief.evidence.items(), key=lambda item: item[1].relevance)
    rule = "yes" if belief.rule_decision else "no"
    return (
        f"The verdict is the Bayesian model's; the paper's rule (TRANSFER BY ATTRIBUTE) says {rule}"
        f" because it compares the nearest examples on {', '.join(kept) or 'no attribute'} alone, "
        f"while the model weighs every attribute by its relevance ({top[0]} most, "
        f"{top[1].relevance:.2f})."
    )


def _tasks(base: Any) -> list[dict[str, Any]]:
    rows = []
    for task in base.tasks():
        demos = base.demonstrations(task)
        pos = sum(d["afforded"] for d in demos)
        grasps = sum(d["fraction"] is not None for d in demos)
        rows.append({"task": task, "positive": pos, "negative": len(demos) - pos, "grasps": grasps})
    return rows


def info(
    kb: KbOption = "gxprob.sqlite", create: CreateOption = False, as_json: JsonOption = False
) -> None:
    """Objects, tasks and demonstrations held by a knowledge base."""
    with open_kb(kb, create=create) as base:
        objects, tasks, names = base.objects(), _tasks(base), list(base.attribute_names)
        if as_json:
            print_json({
                "knowledge_base": base.url,
                "attribute_names": names,
                "objects": [{"id": o.id, "name": o.name, "views": o.n_views,
                             "length": o.length, "attributes": o.attributes} for o in objects],
                "tasks": tasks,
            })  # fmt: skip
            return
        table = Table(title=f"objects in {escape(base.url)}")
        for col in ("id", "name", "views", *names):
            table.add_column(col)
        for o in objects:
            values = [", ".join(f"{v:.3g}" for v in o.attributes[n]) for n in names]
            table.add_row(str(o.id), escape(o.name), str(o.n_views), *values)
        console.print(table)
        table = Table(title="tasks")
        for col in ("task", "positive", "negative", "grasps"):
            table.add_column(col)
        for row in tasks:
            table.add_row(
                escape(row["task"]), *(str(row[k]) for k in ("positive", "negative", "grasps"))
            )
        console.print(table)


def affords(
    obj: ObjectArg, task: TaskArg, kb: KbOption = "gxprob.sqlite", create: CreateOption = False,
    as_json: JsonOption = False,
) -> None:  # fmt: skip
    """Does OBJECT afford TASK? The verdict, the probability, the paper's rule and the evidence."""
    with open_kb(kb, create=create) as base:
        belief = base.affords(obj, task)
    why = _disagreement(belief) if belief.decision != belief.rule_decision else None
    if as_json:
        print_json({"object": obj, **belief.to_dict(), "disagreement": why})
        return
    verdict = "[green]affords[/]" if belief.decision else "[red]does not afford[/]"
    console.print(
        f"{escape(obj)} {verdict} {escape(task)}: P = {belief.probability:.3g}, "
        f"rule: {'yes' if belief.rule_decision else 'no'}",
        soft_wrap=True,
    )
    if why is not None:
        console.print(why, soft_wrap=True)
    table = Table()
    for col in ("attribute", "nearest +", "nearest -", "relevance", "irrelevant by rule"):
        table.add_column(col)
    for name, ev in belief.evidence.items():
        table.add_row(
            name,
            f"{ev.nearest_positive:.3g}",
            f"{ev.nearest_negative:.3g}",
            f"{ev.relevance:.3g}",
            "yes" if ev.irrelevant_by_rule else "no",
        )
    console.print(table)


def fraction(
    obj: ObjectArg, task: TaskArg, kb: KbOption = "gxprob.sqlite", create: CreateOption = False,
    as_json: JsonOption = False,
) -> None:  # fmt: skip
    """Where along its main axis to grasp OBJECT for TASK (the task constraint's admissible mode)."""
    with open_kb(kb, create=create) as base:
        value = float(base.infer_fraction(obj, task))
    if as_json:
        print_json({"object": obj, "task": task, "fraction": value})
        return
    console.print(f"grasp {escape(obj)} at {value:.3g} of its main axis for {escape(task)}")


def history(
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    kind: Annotated[
        str | None, typer.Option(help="only events of this kind (observe, teach, ...)")
    ] = None,
    limit: Annotated[int | None, typer.Option(help="only the newest LIMIT events")] = None,
    as_json: JsonOption = False,
) -> None:
    """The knowledge base's event log, oldest first: what was observed, taught and tried, and when."""
    import datetime

    with open_kb(kb, create=create) as base:
        events = base.history(kind=kind, limit=limit)
    if as_json:
        print_json([{"id": e.id, "kind": e.kind, "time": e.created_at, "payload": e.payload}
                    for e in events])  # fmt: skip
        return
    table = Table(title=f"{len(events)} events, oldest first")
    for col in ("id", "kind", "time (UTC)", "about"):
        table.add_column(col)
    for e in events:
        when = datetime.datetime.fromtimestamp(e.created_at, datetime.UTC)
        about = {
            k: v for k, v in (e.payload or {}).items() if isinstance(v, str | int | float | bool)
        }
        table.add_row(str(e.id), e.kind, f"{when:%Y-%m-%d %H:%M:%S}", escape(str(about)[:80]))
    console.print(table)


def suggest(
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    k: Annotated[int, typer.Option("-k", "--k", help="how many suggestions")] = 3,
    task: Annotated[str | None, typer.Option(help="only questions about this task")] = None,
    as_json: JsonOption = False,
) -> None:
    """What to teach next: the questions whose answers would reduce the uncertainty most, and why."""
    with open_kb(kb, create=create) as base:
        found = base.suggest(k=k, task=task)
    if as_json:
        print_json([s.to_dict() for s in found])
        return
    if not found:
        console.print("nothing to suggest: teach a first demonstration, or observe more objects")
        return
    table = Table(title="what to teach next")
    for col in ("#", "kind", "object", "task", "gain (nats)", "why"):
        table.add_column(col)
    for i, s in enumerate(found, start=1):
        what = s.object or "-"
        if s.prototype is not None:
            what += f" (prototype {s.prototype})"
        table.add_row(
            str(i), s.kind, escape(what), escape(s.task), f"{s.gain:.3f}", escape(s.reason)
        )
    console.print(table)


def why(
    obj: Annotated[str, typer.Argument(metavar="OBJECT")],
    task: Annotated[str, typer.Argument()],
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    plan: Annotated[bool, typer.Option(help="plan grasps and explain their prototypes")] = True,
    k: Annotated[int, typer.Option("-k", "--k", help="grasps to plan")] = 3,
    seed: Annotated[int, typer.Option(help="planner seed")] = 0,
    as_json: JsonOption = False,
) -> None:
    """What the answer for OBJECT and TASK rests on: examples, relevances, demonstrations, prototypes, trials."""
    with open_kb(kb, create=create) as base:
        e = base.explain(obj, task, plan=plan, k=k, seed=seed)
    if as_json:
        print_json(e.to_dict())
        return
    console.print(escape(e.lines()[0]))
    table = Table(title="attributes")
    for col in ("attribute", "value", "nearest +", "nearest -", "relevance", "irrelevant by rule"):
        table.add_column(col)
    for a in e.attributes:
        near = [
            "-" if r is None else f"{escape(r.object)} ({r.distance:.3f})"
            for r in (a.nearest_positive, a.nearest_negative)
        ]
        value = ", ".join(f"{v:.3f}" for v in a.value)
        table.add_row(
            a.name, value, *near, f"{a.relevance:.3f}", "yes" if a.irrelevant_by_rule else "no"
        )
    console.print(table)
    if e.constraint:
        tc = Table(title=f"the {escape(task)} constraint (mode {e.constraint_mode:.3f})")
        for col in ("demonstration", "object", "fraction", "l/l_g", "weight"):
            tc.add_column(col)
        for c in e.constraint:
            tc.add_row(
                str(c.demonstration),
                escape(c.object),
                f"{c.fraction:.3f}",
                f"{c.length_ratio:.2f}",
                f"{c.weight:.2f}",
            )
        console.print(tc)
    if e.grasps:
        tg = Table(title="top grasps and their prototypes")
        for col in (
            "rank",
            "prototype",
            "origin",
            "fraction",
            "score",
            "made from",
            "trials (ok/failed)",
        ):
            tg.add_column(col)
        for g in e.grasps:
            made = ", ".join(f"{d['object']} ({d['task']})" for d in g.demonstrations) or "-"
            tg.add_row(
                str(g.rank),
                str(g.prototype),
                g.origin,
                f"{g.fraction:.3f}",
                f"{g.score:.3g}",
                escape(made),
                f"{g.successes}/{g.failures}",
            )
        console.print(tg)
    for note in e.notes:
        console.print(f"[dim]{escape(note)}[/]")
