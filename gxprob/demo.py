"""The main job: reproduce the 2014 paper's induction and task-constraint figures, with a report.

:func:`run_demo` loads the shipped ``paper2014`` pack into fresh knowledge bases (one per figure's
teaching), computes Fig. 3 (attributes from one view), Fig. 4 (induction for pour, before and after
relabelling the potato), Fig. 5 (task-constraint modes) and Fig. 6 (inferred grasp fractions),
each beside the paper's values, then, for every inferred entry of Fig. 6, builds the object in
PyBullet, captures it with the simulated Kinect, plans with f1 * f2 and executes the top plan as a
grasp trial with the task's motion. It writes a report folder: ``report.json`` with every number
and PNG figures.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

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


@dataclass
class DemoReport:
    """Every figure's numbers, ours beside the paper's."""

    fig3: dict[str, Any] = field(default_factory=dict)
    fig4: dict[str, Any] = field(default_factory=dict)
    fig5: dict[str, Any] = field(default_factory=dict)
    fig6: list[dict[str, Any]] = field(default_factory=list)
    executed: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "fig3": self.fig3,
            "fig4": self.fig4,
            "fig5": self.fig5,
            "fig6": self.fig6,
            "executed": self.executed,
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
    from gxprob.knowledge.packs import read_pack

    pack = read_pack("paper2014")
    with _kb("fig6") as kb:
        for (obj, task), paper in PAPER["fig6"].items():
            spec = sim.ObjectSpec.from_shape(pack.object(obj).shape, name=obj)
            row: dict[str, Any] = {"object": obj, "task": task, "paper": paper}
            with sim.Scene(seed=seed, shelf=(task == "store")) as scene:
                body = spec.add_to(scene)
                seen = kb.observe(scene.camera.capture(body, seed=seed), f"{obj} (simulated view)")
                try:
                    plans = kb.plan(seen, task, k=3, seed=seed)
                except GxprobError as exc:  # no feasible grasp: reported, not fatal
                    row.update(planned=None, success=False, stage="no plan", reason=str(exc))
                    report.executed.append(row)
                    continue
                result = scene.trial(plans[0], task=task, seed=seed)
            row.update(
                planned=float(plans.fractions[0]),
                inferred=kb.infer_fraction(seen, task),
                success=bool(result.success),
                stage=result.stage,
                ess=float(plans.ess),
            )
            report.executed.append(row)


def _figures(report: DemoReport, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gxprob.models.task_constraint import TaskConstraint

    paths = []
    fig, ax = plt.subplots(figsize=(5, 4))
    for name, row in report.fig3.items():
        ax.scatter(*row["elongation"], c="tab:blue")
        ax.scatter(*row["paper"]["elongation"], c="tab:gray", marker="x")
        ax.annotate(name, row["elongation"], fontsize=7)
    ax.set(
        xlabel="b/a",
        ylabel="c/a",
        title="Fig. 3-4: elongation (o gxprob, x paper)",
        xlim=(0, 1),
        ylim=(0, 0.5),
    )
    paths.append(out / "fig3_4_elongation.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    y = np.linspace(0.0, 1.0, 501)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for task, row in report.fig5.items():
        w = np.array([c[0] for c in row["components"]])
        m = np.array([c[1] for c in row["components"]])
        tc = TaskConstraint(w, m, 0.10 / 1.96, task=task)
        ax.plot(y, np.exp(tc.log_prob(y)), label=f"{task}: mode {row['mode']:.2f}")
    ax.set(
        xlabel="fraction of the main axis (0 = bottom)",
        ylabel="t(y)",
        title="Fig. 5: task constraints",
    )
    ax.legend()
    paths.append(out / "fig5_task_constraints.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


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
    report = DemoReport()
    for step in (_fig3, _fig4, _fig5, _fig6):
        log.info("demo: %s", step.__name__)
        step(report)
    if execute:
        log.info("demo: planning and executing the inferred grasps of Fig. 6")
        _executed(report, seed=seed)
    _figures(report, out)
    (out / "report.json").write_text(json.dumps(report.to_dict(), indent=2, default=float))
    return report, out
