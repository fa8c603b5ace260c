"""The planning commands of ``gxprob``: ``plan`` (``--execute`` in PyBullet), ``decompose`` and
``trials``. :mod:`gxprob.cli` registers them on the app."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer
from rich import box
from rich.markup import escape
from rich.table import Table

from gxprob.cli_common import CreateOption, KbOption, console, open_kb
from gxprob.cli_json import FRAME_ID, JsonOption, pose_json, print_json
from gxprob.errors import ValidationError

__all__ = ["decompose", "decomposition_json", "plan", "plans_json", "trial_json", "trials"]

ObjectArg = Annotated[str, typer.Argument(metavar="OBJECT", help="object name")]
AcronymOption = Annotated[
    Path | None, typer.Option(help="also write the grasps to this ACRONYM HDF5 file (.h5)")
]
RosbagOutOption = Annotated[
    Path | None,
    typer.Option(help="also write the grasps as a PoseArray on /gxprob/grasps to this new ROS 2 "
                 "bag folder (a .bag name: ROS 1)"),
]  # fmt: skip


def _xyz(p: Any) -> str:
    return " ".join(f"{float(v):+.3f}" for v in p)


def _outcome(success: bool, stage: str) -> str:
    """``success``, or the stage the trial failed at (collision, close, lift, hold, the task)."""
    return "[green]success[/]" if success else f"[red]{escape(stage)}[/]"


def plans_json(
    name: str, task: str | None, plans: Any, results: list[Any], url: str
) -> dict[str, Any]:
    """The JSON form of ``gxprob plan --json``: each grasp's pose as a position (m) and an xyzw
    quaternion in the frame ``frame_id`` (the knowledge base's world frame: the views' frame),
    with its score, factors, fraction, prototype and opening, and the trial when executed."""
    grasps = []
    for i in range(len(plans)):
        g = plans[i]
        row: dict[str, Any] = {
            "position": [float(v) for v in g.position],
            "quaternion_xyzw": [float(v) for v in g.quaternion],
            "score": float(plans.scores[i]),
            "f1": float(plans.f1[i]),
            "f2": float(plans.f2[i]),
            "fraction": float(plans.fractions[i]),
            "prototype": int(plans.prototypes[i]),
            "width": None if math.isnan(plans.width) else float(plans.width),
        }
        if results:
            trial_id, result = results[i]
            row["trial"] = {"id": int(trial_id), "success": bool(result.success),
                            "stage": str(result.stage)}  # fmt: skip
        grasps.append(row)
    return {
        "object": name,
        "task": task,
        "frame_id": FRAME_ID,
        "knowledge_base": url,
        "ess": float(plans.ess),
        "log_normalizer": float(plans.log_normalizer),
        "proposals": int(plans.info.get("proposals", 0)),
        "grasps": grasps,
    }


def decomposition_json(record: Any, d: Any) -> dict[str, Any]:
    """The JSON form of ``gxprob decompose --json``: each region's cluster, probability, ellipse
    and point counts and its grasp pose (position, xyzw quaternion, ``frame_id``); empty regions
    with the ``reason``."""
    regions = [
        {"cluster": int(r.cluster), "probability": float(r.probability),
         "ellipses": len(r.ellipses), "points": len(r.points), "grasp": pose_json(r.grasp.pose)}
        for r in d.regions
    ]  # fmt: skip
    return {"object": record.name, "views": record.n_views, "frame_id": FRAME_ID,
            "reason": d.reason or None, "regions": regions}  # fmt: skip


def trial_json(row: dict[str, Any]) -> dict[str, Any]:
    """A stored trial with its requested (``grasp``) and executed poses as position + xyzw
    quaternion (``frame_id``) instead of (4, 4) matrices."""
    out = dict(row)
    out["grasp"] = pose_json(row.get("grasp"))
    out["executed"] = pose_json(row.get("executed"))
    return out


def plan(
    obj: ObjectArg,
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    task: Annotated[
        str | None, typer.Option(help="a task with a demonstrated grasp; none: f2 alone")
    ] = None,
    k: Annotated[int, typer.Option("-k", "--top", help="grasps to return")] = 5,
    seed: Annotated[int, typer.Option(help="seed of the planner and of the trials")] = 0,
    proposals: Annotated[int, typer.Option(help="poses scored in all rounds together")] = 1024,
    budget_ms: Annotated[
        float | None,
        typer.Option(help="a time budget (ms): the best grasps found within it (anytime)"),
    ] = None,
    execute: Annotated[
        bool,
        typer.Option(
            "--execute", help="run each grasp as a PyBullet trial and record it (see `trials`)"
        ),
    ] = False,
    as_json: Annotated[
        bool,
        typer.Option("--json", help="print the plans as JSON (poses: position, xyzw quaternion)"),
    ] = False,
    acronym: AcronymOption = None,
    rosbag: RosbagOutOption = None,
) -> None:
    """Plan grasps on OBJECT (for --task) by importance sampling of f1 * f2; --execute runs them."""
    if k < 1 or proposals < 1:
        raise ValidationError(f"-k and --proposals must be positive, got k={k}, {proposals=}")
    with open_kb(kb, create=create) as base:
        record = base.object(obj)
        if execute:  # fail before planning when there is nothing to execute the plans on
            from gxprob.cli_sim import executable

            executable(base, record, task)
        plans = base.plan(record, task, k=k, seed=seed, proposals=proposals, budget_ms=budget_ms)
        n = plans.info.get("proposals", proposals)
        _write_plans(plans, base.gripper, acronym, rosbag, quiet=as_json)
        if as_json:
            results = []
            if execute:
                from gxprob.cli_sim import execute_plans

                results = execute_plans(base, record, plans, task, seed)
            typer.echo(json.dumps(plans_json(record.name, task, plans, results, base.url)))
            return
        _print_plans(base, record, task, plans, n, budget_ms, execute, seed)


def _write_plans(
    plans: Any, gripper: Any, acronym: Path | None, rosbag: Path | None, quiet: bool
) -> None:
    """``--acronym`` and ``--rosbag``: the plans in the knowledge base's world frame."""
    written = []
    if acronym is not None:
        written.append(str(plans.to_acronym(acronym, gripper)))
    if rosbag is not None:
        version = 1 if rosbag.suffix == ".bag" else 2
        written.append(str(plans.to_rosbag(rosbag, frame_id="world", version=version)))
    if written and not quiet:
        console.print(f"wrote {len(plans)} grasps to {escape(', '.join(written))}", soft_wrap=True)


def _print_plans(
    base: Any, record: Any, task: str | None, plans: Any, n: int, budget_ms: float | None,
    execute: bool, seed: int,
) -> None:  # fmt: skip
    """The tables of ``gxprob plan``: the search's figures, the grasps and their trials."""
    if budget_ms is not None:
        console.print(
            f"within {budget_ms:g} ms: {100 * plans.info['search_completed']:.0f} % of the "
            f"search in {1e3 * plans.info['plan_time']:.0f} ms"
            + ("" if plans.info["within_budget"] else " [yellow](over the budget)[/]"),
            soft_wrap=True,
        )
    console.print(
        f"[bold]{len(plans)} grasps[/] on {escape(record.name)} for {escape(task or '(no task: f2 alone)')}: "
        f"ESS {plans.ess:.1f} of {n} proposals, log normaliser {plans.log_normalizer:.3f}",
        soft_wrap=True,
    )
    results = []
    if execute:
        from gxprob.cli_sim import execute_plans

        results = execute_plans(base, record, plans, task, seed)
    table = Table(
        title=f"grasps on {escape(record.name)}, best first",
        box=box.SIMPLE,
        collapse_padding=True,
        pad_edge=False,
    )
    cols = ["#", "score", "f1", "f2", "frac", "proto", "x y z (m)"]
    for col in cols + (["trial"] if execute else []):
        table.add_column(col, no_wrap=col in ("x y z (m)", "trial"))
    for i in range(len(plans)):
        row = [
            str(i + 1),
            f"{plans.scores[i]:.3g}",
            f"{plans.f1[i]:.3g}",
            f"{plans.f2[i]:.3g}",
            f"{plans.fractions[i]:.3f}",
            str(int(plans.prototypes[i])),
            _xyz(plans.poses[i][:3, 3]),
        ]
        if execute:
            trial_id, result = results[i]
            row.append(f"{trial_id}: {_outcome(result.success, result.stage)}")
        table.add_row(*row)
    console.print(table)
    if execute:
        won = sum(r.success for _, r in results)
        console.print(
            f"executed {len(results)} grasps in PyBullet: {won} succeeded (a failure names the "
            "stage it failed at); recorded as trials "
            f"{', '.join(str(i) for i, _ in results)} (see gxprob trials)",
            soft_wrap=True,
        )


def decompose(
    obj: ObjectArg,
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    plot: Annotated[
        Path | None, typer.Option(help="write a Fig. 2-style picture of the regions (PNG)")
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Graspable regions of OBJECT from all its views (the decomposition paper), most probable first."""
    with open_kb(kb, create=create) as base:
        record = base.object(obj)
        d = base.decompose(record)
        if as_json:
            print_json(decomposition_json(record, d))
        elif d.is_empty:
            console.print(
                f"[yellow]no graspable region[/] on {escape(record.name)}: {escape(d.reason)}"
            )
        else:
            table = Table(
                title=f"graspable regions of {escape(record.name)} ({record.n_views} views)",
                box=box.SIMPLE,
            )
            for col in ("region", "cluster", "p(g | c)", "ellipses", "grasp x y z (m)"):
                table.add_column(col, no_wrap=True)
            for i, region in enumerate(d.regions, start=1):
                table.add_row(
                    str(i),
                    str(region.cluster),
                    f"{region.probability:.3f}",
                    str(len(region.ellipses.a)),
                    _xyz(region.grasp.pose[:3, 3]),
                )
            console.print(table)
        if plot is not None:
            from gxprob.decomposition.plot import plot_decomposition, save

            title = f"{record.name}: {len(d)} regions"
            path = save(plot_decomposition(d, gripper=base.gripper, title=title), plot)
            if not as_json:
                console.print(f"picture written to {escape(str(path))}")


def trials(
    kb: KbOption = "gxprob.sqlite",
    create: CreateOption = False,
    obj: Annotated[
        str | None, typer.Option("--object", metavar="OBJECT", help="only this object's trials")
    ] = None,
    task: Annotated[str | None, typer.Option(help="only this task's trials")] = None,
    as_json: JsonOption = False,
) -> None:
    """Grasp trials recorded in the knowledge base (by plan --execute or kb.record_trial)."""
    with open_kb(kb, create=create) as base:
        name = None if obj is None else base.object(obj).name
        rows = base.trials(task=task, object=name)
        if as_json:
            print_json([trial_json(r) for r in rows])
            return
        if not rows:
            which = " / ".join(v for v in (name, task) if v)
            console.print(escape("no trials recorded" + (f" for {which}" if which else "")))
            return
        table = Table(title=f"{len(rows)} trials, oldest first", box=box.SIMPLE)
        for col in ("id", "object", "task", "result", "fraction", "rank", "lift (m)", "seed"):
            table.add_column(col)
        for r in rows:
            info = r.get("info") or {}
            fraction, lift = info.get("fraction"), r.get("lift_height")
            table.add_row(
                str(r["id"]),
                escape(str(r.get("object_name") or "-")),
                escape(str(r.get("task") or "-")),
                _outcome(bool(r["success"]), str(r.get("stage"))),
                "-" if fraction is None else f"{fraction:.3f}",
                str(info.get("rank", "-")),
                "-" if lift is None else f"{lift:.3f}",
                str(r.get("seed")),
            )
        console.print(table)
        won = sum(bool(r["success"]) for r in rows)
        console.print(f"{won} of {len(rows)} succeeded")
