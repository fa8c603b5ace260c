"""The tables and figures of an evaluation: rates with Wilson 95 % intervals, per object, per task,
per failure category, written as CSV, JSON, a Markdown results page and PNG figures."""

from __future__ import annotations

import csv
import json
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gxprob.evaluation.jobs import CATEGORIES, ROW_FIELDS

__all__ = ["Rate", "Summary", "summarise", "wilson", "write_report"]

Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval ``(low, high)`` of ``k`` successes in ``n`` trials (NaNs for
    ``n = 0``): ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = p + z * z / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    scale = 1 + z * z / n
    return max(0.0, (centre - half) / scale), min(1.0, (centre + half) / scale)


@dataclass(frozen=True)
class Rate:
    """``k`` of ``n`` with its Wilson 95 % interval."""

    k: int
    n: int

    @property
    def value(self) -> float:
        return self.k / self.n if self.n else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        return wilson(self.k, self.n)

    def __str__(self) -> str:
        lo, hi = self.interval
        return f"{self.k}/{self.n} = {100 * self.value:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"

    def to_dict(self) -> dict[str, Any]:
        """``{k, n, rate, low, high}`` (None for the rate and the interval of ``n = 0``)."""
        if not self.n:
            return {"k": self.k, "n": 0, "rate": None, "low": None, "high": None}
        lo, hi = self.interval
        return {"k": self.k, "n": self.n, "rate": self.value, "low": lo, "high": hi}


@dataclass(frozen=True)
class Summary:
    """The aggregates of a run's rows (skipped rows are counted apart, not in the rates)."""

    overall: Rate
    planned: Rate
    ellipse: Rate | None
    by_object: dict[str, Rate]
    by_task: dict[str, Rate]
    by_source: dict[str, Rate]
    categories: dict[str, int]
    skipped: dict[str, str]

    def named_rates(self, sets: bool = True) -> list[tuple[str, Rate]]:
        """``(name, rate)`` of the table: overall, grasp ellipse (the decomposition's), planned,
        each task, and (with ``sets``) each object set when there are several."""
        named = [("overall", self.overall), ("planned", self.planned)]
        if self.ellipse is not None:
            named.insert(1, ("grasp ellipse", self.ellipse))
        named += [(f"task {t}", r) for t, r in self.by_task.items()]
        if sets and len(self.by_source) > 1:
            named += [(f"set {s}", r) for s, r in self.by_source.items()]
        return named

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (rates as :meth:`Rate.to_dict`)."""
        return {
            "overall": self.overall.to_dict(),
            "planned": self.planned.to_dict(),
            "ellipse": None if self.ellipse is None else self.ellipse.to_dict(),
            "by_object": {k: v.to_dict() for k, v in self.by_object.items()},
            "by_task": {k: v.to_dict() for k, v in self.by_task.items()},
            "by_source": {k: v.to_dict() for k, v in self.by_source.items()},
            "categories": self.categories,
            "skipped": self.skipped,
        }


def _rate(rows: Sequence[dict[str, Any]], key: str = "success") -> Rate:
    return Rate(sum(bool(r[key]) for r in rows), len(rows))


def summarise(rows: Sequence[dict[str, Any]]) -> Summary:
    """The rates of ``rows`` (success, planned and, for the decomposition, past closing: Table 2's
    overall, planning and grasp-ellipse columns), per object, per task, and the categories."""
    done = [r for r in rows if r["category"] != "skipped"]
    skipped = {r["object"]: r["reason"] for r in rows if r["category"] == "skipped"}
    objects = sorted({r["object"] for r in done})
    tasks = sorted({r["task"] for r in done if r.get("task")})
    decomposition = any(r["kind"] == "decomposition" for r in done)
    counts = Counter(r["category"] for r in done)
    return Summary(
        overall=_rate(done),
        planned=_rate(done, "planned"),
        ellipse=_rate(done, "ellipse") if decomposition else None,
        by_object={o: _rate([r for r in done if r["object"] == o]) for o in objects},
        by_task={t: _rate([r for r in done if r["task"] == t]) for t in tasks},
        by_source={
            s: _rate([r for r in done if r["source"] == s])
            for s in sorted({r["source"] for r in done})
        },
        categories={c: counts[c] for c in CATEGORIES if counts[c]},
        skipped=skipped,
    )


def _noise_text(noise: dict[str, float] | None) -> str:
    if not noise:
        return "none"
    return f"{1e3 * noise['position_m']:.1f} mm, {math.degrees(noise['rotation_rad']):.1f} degrees"


def _markdown(summary: Summary, manifest: dict[str, Any]) -> str:
    lines = [
        f"# gxprob evaluation: {manifest['kind']}",
        "",
        f"gxprob {manifest.get('version', '?')}, {manifest.get('date', '')}; objects "
        f"{', '.join(manifest['objects'])}; seeds {manifest['seeds']}; "
        + (f"tasks {', '.join(manifest['tasks'])}; " if manifest.get("tasks") else "")
        + (f"camera pairs {manifest['pairs']}; " if manifest.get("pairs") else "")
        + f"execution noise {_noise_text(manifest.get('noise'))}.",
        "",
        "| rate | k / n | % | Wilson 95 % |",
        "|---|---|---|---|",
    ]
    for name, r in summary.named_rates():
        lo, hi = r.interval
        lines.append(
            f"| {name} | {r.k} / {r.n} | {100 * r.value:.1f} | [{100 * lo:.1f}, {100 * hi:.1f}] |"
        )
    lines += ["", "| category | rows |", "|---|---|"]
    lines += [f"| {c} | {n} |" for c, n in summary.categories.items()]
    if summary.skipped:
        lines += ["", "Skipped:", ""] + [f"- {o}: {why}" for o, why in summary.skipped.items()]
    return "\n".join(lines) + "\n"


def _figures(summary: Summary, out: Path) -> list[Path]:
    """The PNGs, drawn on ``matplotlib.figure.Figure`` (no pyplot: the caller's backend and open
    figures are left alone)."""
    from matplotlib.figure import Figure

    paths = []
    panels = [("object", summary.by_object), ("task", summary.by_task)]
    for what, rates in panels:
        if not rates:
            continue
        names = list(rates)
        values = [100 * rates[n].value for n in names]
        err = [
            [100 * (rates[n].value - rates[n].interval[0]) for n in names],
            [100 * (rates[n].interval[1] - rates[n].value) for n in names],
        ]
        fig = Figure(figsize=(max(4.0, 0.25 * len(names) + 2.0), 3.5))
        ax = fig.subplots()
        ax.bar(range(len(names)), values, yerr=err, color="C0", capsize=2, label="success")
        ax.set_xticks(range(len(names)), names, rotation=90, fontsize=6 if len(names) > 30 else 8)
        ax.set(ylabel="success (%)", ylim=(0, 105), title=f"success per {what} (Wilson 95 %)")
        ax.legend(loc="lower right")
        fig.tight_layout()
        paths.append(out / f"success_per_{what}.png")
        fig.savefig(paths[-1], dpi=120)
    fig = Figure(figsize=(6, 3.5))
    ax = fig.subplots()
    cats = list(summary.categories)
    ax.barh(range(len(cats)), [summary.categories[c] for c in cats], color="C1", label="rows")
    ax.set_yticks(range(len(cats)), cats)
    ax.invert_yaxis()
    ax.set(xlabel="rows", title="outcome categories")
    ax.legend(loc="lower right")
    fig.tight_layout()
    paths.append(out / "categories.png")
    fig.savefig(paths[-1], dpi=120)
    return paths


def write_report(
    rows: Sequence[dict[str, Any]], manifest: dict[str, Any], out: Path, *, figures: bool = True
) -> Summary:
    """Write ``results.csv`` (one row per job, :data:`ROW_FIELDS`), ``summary.json``,
    ``results.md`` and, with ``figures``, the PNGs (success per object and per task with their
    intervals, the categories) into ``out``; returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(rows)
    with (out / "results.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(ROW_FIELDS), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    doc = {"manifest": manifest, "summary": summary.to_dict()}
    (out / "summary.json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
    (out / "results.md").write_text(_markdown(summary, manifest))
    if figures and rows:
        _figures(summary, out)
    return summary
