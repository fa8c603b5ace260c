"""The main job: reproduce the 2014 paper's induction and task-constraint figures, with a report.

:func:`run_demo` loads the shipped ``paper2014`` pack into fresh knowledge bases (one per figure's
teaching), computes Fig. 3 (attributes from one view), Fig. 4 (induction for pour, before and after
relabelling the potato), Fig. 5 (task-constraint modes) and Fig. 6 (inferred grasp fractions),
each beside the paper's values, then, for every inferred entry of Fig. 6, builds the object in
PyBullet, captures it with the simulated Kinect, plans with f1 * f2 and executes the top plan as a
grasp trial with the task's motion. It writes a report folder: ``report.json`` with every number
and the PNG figures of :mod:`gxprob.demo_figures` (Fig. 3-4, Fig. 5, the Fig. 6 matrix and the
pictures of the executed grasps, Fig. 7).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from gxprob.demo_figures import DemoReport
from gxprob.errors import GxprobError

__all__ = ["PAPER", "DemoReport", "run_demo"]

log = logging.getLogger(__name__)

POTATO, SPRAY, SALT_CYL, SALT_BOX = (
    "mashed potato cuboid",
    "cleaning spray cylinder",
    "salt cylinder",
    "salt cuboid",
)

#: The paper's own numbers (Hjelm et al. 2014, Fig. 3, 5 and 6).
PAPER: dict[str, Any] = {
    "fig3": {
        POTATO: {"elongation": [0.76, 0.28], "size": 2.76},
        SPRAY: {"elongation": [0.34, 0.19], "size": 2.75},
        SALT_CYL: {"elongation": [0.46, 0.16], "size": 2.02},
        SALT_BOX: {"elongation": [0.54, 0.26], "size": 1.93},
    },
    "fig5": {
        "store": {POTATO: 0.21, SPRAY: 0.20, SALT_CYL: 0.29, SALT_BOX: 0.28},
        "pour": {POTATO: 0.80, SPRAY: 0.81, SALT_CYL: 0.66, SALT_BOX: 0.69},
        "shake": {POTATO: 0.51, SPRAY: 0.44, SALT_CYL: 0.46, SALT_BOX: 0.45},
    },
    "fig6": {
        (POTATO, "shake"): 0.44,
        (SPRAY, "store"): 0.31,
        (SPRAY, "shake"): 0.50,
        (SALT_CYL, "store"): 0.58,
        (SALT_CYL, "pour"): 0.50,
    },
}

#: The units of report.json's numbers (its "meta" carries them).
UNITS = {
    "length, position, width, lift": "m",
    "fraction, planned, inferred, gxprob, paper (Fig. 5-6)": "fraction of the main axis, 0 = bottom, 1 = top",
    "elongation": "[b/a, c/a]: ratios of the robust extents a >= b >= c (dimensionless)",
    "size": "l_o / l_g: main-axis length over the palm height (dimensionless)",
    "roundness": "dimensionless, in [0, 1]",
    "probability, relevance": "probability in [0, 1]",
    "components": "[weight, mean] of t(y)'s truncated normals, means as fractions",
    "pose": "4x4 homogeneous grasp frame in the world frame, metres (z up)",
    "ess": "effective sample size (proposals)",
}

#: Why Fig. 6 differs: the paper reports executed grasps (planner and arm in the loop).
FIG6_NOTES = {
    (
        POTATO,
        "shake",
    ): "the paper's executed grasp was moved by the part-based planner's shape match",
    (SPRAY, "store"): "the paper's arm moved up to avoid the table (reach limit named in sec. V-C)",
    (SPRAY, "shake"): "the part-based planner's shape match moved the executed grasp",
    (
        SALT_CYL,
        "store",
    ): "21 % is clipped to l_g / 2a on this short object; the paper's arm could not reach that low",
    (SALT_CYL, "pour"): "the same reach limit near the top of a short object",
}


def _kb(scenario: str):  # -> KnowledgeBase
    from gxprob.knowledge.base import KnowledgeBase

    kb = KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014", scenario=scenario)
    return kb


def _fig3(report: DemoReport) -> None:
    with _kb("none") as kb:
        for o in kb.objects():
            report.fig3[o.name] = {
                "elongation": [round(float(v), 4) for v in o.attributes["elongation"]],
                "size": round(float(o.attributes["size"][0]), 4),
                "roundness": round(float(o.attributes["roundness"][0]), 4),
                "paper": PAPER["fig3"][o.name],
            }


def _fig4(report: DemoReport) -> None:
    with _kb("fig4") as kb:
        rows = {}
        for name in (SALT_CYL, POTATO):
            b = kb.affords(name, "pour")
            rows[name] = {"probability": b.probability, "rule": b.rule_decision}
        before = kb.affords(POTATO, "pour").evidence["elongation"].relevance
        from gxprob.knowledge.records import Demonstration

        kb.teach(Demonstration(task="pour", object=POTATO, afforded=True))
        after = kb.affords(POTATO, "pour").evidence
        report.fig4 = {
            "queries": rows,
            "elongation_relevance_before_relabel": before,
            "elongation_relevance_after_relabel": after["elongation"].relevance,
            "irrelevant_by_rule_after_relabel": {k: v.irrelevant_by_rule for k, v in after.items()},
            "paper": "salt cylinder affords pour (nearest neighbour); relabelling the potato disproves elongation",
        }


def _fig5(report: DemoReport) -> None:
    with _kb("fig5") as kb:
        for task in ("store", "pour", "shake"):
            tc = kb.task_constraint(task)
            report.fig5[task] = {
                "mode": tc.mode(),
                "components": [[w, m] for w, m, _ in tc.components],
                "paper_demonstrations": PAPER["fig5"][task],
            }


def _fig6(report: DemoReport) -> None:
    from gxprob.knowledge.packs import read_pack

    for d in read_pack("paper2014").scenarios["fig6"]:
        report.fig6_observed.append(
            {
                "object": d["object"],
                "task": d["task"],
                "fraction": d.get("fraction"),
                "afforded": bool(d.get("afforded", True)),
            }
        )
    with _kb("fig6") as kb:
        for (obj, task), paper in PAPER["fig6"].items():
            report.fig6.append(
                {
                    "object": obj,
                    "task": task,
                    "gxprob": kb.infer_fraction(obj, task),
                    "paper": paper,
                    "why_different": FIG6_NOTES[(obj, task)],
                }
            )


def _executed(report: DemoReport, seed: int = 0) -> None:
    """Plan and execute, in simulation, every inferred (object, task) of Fig. 6."""
    from gxprob import sim
    from gxprob.demo_figures import render_grasp
    from gxprob.knowledge.packs import read_pack
    from gxprob.sim.tasks import needs_shelf

    pack = read_pack("paper2014")
    with _kb("fig6") as kb:
        for (obj, task), paper in PAPER["fig6"].items():
            spec = sim.ObjectSpec.from_shape(pack.object(obj).shape, name=obj)
            row: dict[str, Any] = {"object": obj, "task": task, "paper": paper}
            with sim.Scene(seed=seed, shelf=needs_shelf(task)) as scene:
                body = spec.add_to(scene)
                seen = kb.observe(scene.camera.capture(body, seed=seed), f"{obj} (simulated view)")
                try:
                    plans = kb.plan(seen, task, k=3, seed=seed)
                except GxprobError as exc:  # no feasible grasp: reported, not fatal
                    row.update(planned=None, success=False, stage="no plan", reason=str(exc))
                    report.executed.append(row)
                    continue
                result = scene.trial(plans[0], task=task, seed=seed)
                image = render_grasp(scene, plans[0], body)
            row.update(
                planned=float(plans.fractions[0]),
                inferred=kb.infer_fraction(seen, task),
                success=bool(result.success),
                stage=result.stage,
                ess=float(plans.ess),
                pose=plans.poses[0].tolist(),
                width=float(plans.width),
            )
            report.executed.append(row)
            points = kb.view(seen).points
            report.grasps.append({**row, "points": points, "image": image})


def _meta(execute: bool, seed: int) -> dict[str, Any]:
    """How the report was made: version, seeds, date (UTC, ISO 8601) and units."""
    import datetime
    import platform

    from gxprob import __version__

    return {
        "gxprob_version": __version__,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "seeds": {"views": seed, "planner": seed, "trials": seed} if execute else {},
        "execute": bool(execute),
        "pack": "paper2014",
        "python": platform.python_version(),
        "units": UNITS,
    }


def run_demo(
    out: str | Path = "gxprob-report", *, execute: bool = True, seed: int = 0
) -> tuple[DemoReport, Path]:
    """Compute every figure, write ``report.json`` and the PNG figures into ``out``.

    Parameters
    ----------
    out : str or Path
        Report folder (created).
    execute : bool
        Also plan and execute the inferred grasps of Fig. 6 in PyBullet.
    seed : int
        Seed of the simulated views, the planner and the trials.

    Returns
    -------
    (DemoReport, Path)
        The numbers and the report folder.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    report = DemoReport(meta=_meta(execute, seed))
    for step in (_fig3, _fig4, _fig5, _fig6):
        log.info("demo: %s", step.__name__)
        step(report)
    if execute:
        log.info("demo: planning and executing the inferred grasps of Fig. 6")
        _executed(report, seed=seed)
    from gxprob.demo_figures import write_figures
    from gxprob.hand import DEFAULT_GRIPPER

    write_figures(report, out, DEFAULT_GRIPPER)  # the demo's scenes and KBs use the default hand
    (out / "report.json").write_text(json.dumps(report.to_dict(), indent=2, default=float))
    return report, out
