"""docs/cli.md is the CLI reference that scripts/cli_reference.py generates from the commands."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location(
        "cli_reference", ROOT / "scripts/cli_reference.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_docs_cli_md_is_up_to_date():
    text = _script().render()
    assert (ROOT / "docs/cli.md").read_text() == text, "run scripts/cli_reference.py"
    import typer

    from gxprob.cli import app

    group = typer.main.get_command(app)
    for name in group.commands:  # every command has its section, with its --json where queried
        assert f"## `gxprob {name}" in text
    for query in ("affords", "fraction", "history", "trials", "prototypes", "decompose", "why"):
        section = text.split(f"## `gxprob {query}`", 1)[1].split("\n## ", 1)[0]
        assert "`--json`" in section, query
