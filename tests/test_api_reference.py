"""Every public module of gxprob is in the API reference (a ``::: module`` block of docs/api/*.md,
or one of its members'), except the few documented elsewhere, each with its reason."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

ELSEWHERE = {
    # the commands: docs/cli.md, generated from them (the shared pieces are in api/cli.md)
    **dict.fromkeys(
        ["gxprob.cli", "gxprob.cli_evaluate", "gxprob.cli_learning", "gxprob.cli_observe",
         "gxprob.cli_planning", "gxprob.cli_queries", "gxprob.cli_serve", "gxprob.cli_sim",
         "gxprob.cli_studio", "gxprob.demo", "gxprob.demo_figures"], "docs/cli.md"),
    # the knowledge base's parts: their public methods are KnowledgeBase's, documented on it
    **dict.fromkeys(
        [f"gxprob.knowledge.{m}" for m in ("access", "grasping", "loading", "migrations",
         "observing", "practice", "prototype_book", "schema", "state", "store", "teaching",
         "trials")], "gxprob.knowledge.base.KnowledgeBase"),
}  # fmt: skip


def _public_modules() -> list[str]:
    out = []
    for path in sorted((ROOT / "gxprob").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(p.startswith("_") for p in parts) or "assets" in parts:
            continue
        out.append(".".join(parts))
    return out


def test_every_public_module_is_in_the_api_reference():
    blocks = set()
    for page in (ROOT / "docs/api").glob("*.md"):
        blocks |= set(re.findall(r"^::: (\S+)", page.read_text(), re.M))
    missing = [
        m for m in _public_modules()
        if m not in ELSEWHERE and not any(b == m or b.startswith(m + ".") for b in blocks)
    ]  # fmt: skip
    assert missing == [], f"add a ::: block to docs/api/ for {missing}"
    for name in ("gxprob.errors", "gxprob.hand", "gxprob.urdf", "gxprob.sim.ycb",
                 "gxprob.sim.gripper", "gxprob.decomposition.plot", "gxprob.evaluation"):  # fmt: skip
        assert name in blocks, name
