"""Write docs/cli.md, the CLI reference, from the ``gxprob`` commands themselves.

Walks the click group that typer builds from :data:`gxprob.cli.app`: each command's usage, help and
parameters (flags, type, default, help). ``tests/test_cli_reference.py`` checks that docs/cli.md is
what this script writes, so the page cannot fall behind the commands. Run it after changing a
command::

    PYTHONPATH=. python scripts/cli_reference.py          # writes docs/cli.md
    PYTHONPATH=. python scripts/cli_reference.py --check  # exit 1 when docs/cli.md is stale
"""

from __future__ import annotations

import inspect
import sys
from pathlib import Path
from typing import Any

import typer

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "cli.md"

HEADER = """# Command-line reference

Every `gxprob` command, its arguments and options, as `gxprob COMMAND --help` gives them. This page
is generated from the commands by `scripts/cli_reference.py` (a test checks that it is current).

Conventions: `--kb` names the knowledge base (a SQLite file or a SQLAlchemy URL; a missing file is
refused unless `--create`, or the command teaches); lengths are in metres, angles in degrees where
an option says so; poses printed by `--json` are a position (m) and an xyzw quaternion in the frame
`frame_id` (`world`, the frame of the knowledge base's views). A cylinder is given by its radius
(`--sim cylinder:r=R,h=H`), never by a diameter. A gxprob error ends a command with one line
naming the flag or command that fixes it, and exit code 2.

Shell completion: `eval "$(gxprob --show-completion bash)"` in the current shell, or
`gxprob --install-completion bash` (also `zsh`, `fish`, `powershell`, `pwsh`) for new ones.
"""


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\\\|")


def _param_row(param: Any, ctx: Any) -> str:
    """A table row: the flags (with their metavar), what kind of value, the help and default."""
    if param.param_type_name == "argument":
        name = f"`{param.metavar or param.name.upper()}`"
        kind = "argument" + ("" if param.required else ", optional")
        return f"| {name} | {kind} | {_cell(getattr(param, 'help', None) or '')} |"
    record = param.get_help_record(ctx)
    flags, helptext = record if record else (", ".join(param.opts), param.help or "")
    return f"| `{_cell(flags)}` | option | {_cell(helptext)} |"


def _command(path: list[str], cmd: Any, out: list[str]) -> None:
    if hasattr(cmd, "commands"):
        for name in sorted(cmd.commands):
            _command([*path, name], cmd.commands[name], out)
        return
    title = " ".join(path)
    ctx = type(cmd).context_class(cmd, info_name=title)
    usage = " ".join(cmd.collect_usage_pieces(ctx))
    out += [f"## `{title}`", "", "```", f"{title} {usage}", "```", ""]
    out += [inspect.cleandoc(cmd.help or ""), ""]
    params = [p for p in cmd.params if p.name != "help"]
    if params:
        out += ["| parameter | kind | what it is |", "|---|---|---|"]
        out += [_param_row(p, ctx) for p in params]
        out.append("")


def render() -> str:
    """The text of docs/cli.md for the commands of this checkout."""
    from gxprob.cli import app

    group = typer.main.get_command(app)
    out = [HEADER, "## `gxprob`", "", "| parameter | kind | what it is |", "|---|---|---|"]
    ctx = type(group).context_class(group, info_name="gxprob")
    out += [_param_row(p, ctx) for p in group.params if p.name != "help"]
    out.append("")
    _command(["gxprob"], group, out)
    return "\n".join(out).rstrip() + "\n"


def main(argv: list[str]) -> int:
    text = render()
    if "--check" in argv:
        current = PAGE.read_text() if PAGE.exists() else ""
        if current != text:
            print(f"{PAGE} is stale: run scripts/cli_reference.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(text)
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
