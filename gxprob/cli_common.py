"""Shared pieces of the ``gxprob`` command: the console, the ``--kb`` option and typed errors.

Every command is wrapped by :func:`guarded`: a :class:`~gxprob.errors.GxprobError` becomes one red
line (the message says what was wrong and what to do) and exit code 2, whether the command runs
through :func:`gxprob.cli.main`, the console script or typer's ``CliRunner``.
"""

from __future__ import annotations

import enum
import functools
import re
from collections.abc import Callable, Sequence
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape

from gxprob.errors import GxprobError

__all__ = [
    "COMPLETE_VAR",
    "EXIT_ERROR",
    "CreateOption",
    "KbOption",
    "Shell",
    "completion_script",
    "console",
    "for_cli",
    "guarded",
    "open_kb",
    "print_error",
    "rephrase",
    "root_options",
]

#: Exit code of a command that stopped on a gxprob error.
EXIT_ERROR = 2

console = Console()

KbOption = Annotated[
    str, typer.Option("--kb", help="knowledge base: a SQLite file or a SQLAlchemy URL")
]

CreateOption = Annotated[
    bool,
    typer.Option(
        "--create",
        help="make a new knowledge base at --kb: a missing file, or an existing empty one",
    ),
]

F = TypeVar("F", bound=Callable[..., Any])


def open_kb(kb: str, *, create: bool = False, teaches: bool = False) -> Any:  # -> KnowledgeBase
    """Open the knowledge base of a ``--kb`` value.

    ``create`` (``--create``) makes a new knowledge base there: at a path where no file is, or in
    an existing empty file (0 bytes, or an SQLite database without tables), which is otherwise
    refused. Without it a missing file is created only by the commands that teach (``teaches``:
    ``load-pack``, ``observe``, ``teach``, ``kb import``, ``session``, ``studio``, which exist to
    fill one); the
    others refuse it, so that a mistyped ``--kb`` does not answer from a new, empty knowledge base.
    """
    from pathlib import Path

    from gxprob.errors import KnowledgeBaseError
    from gxprob.knowledge.base import KnowledgeBase

    local = kb != ":memory:" and "://" not in kb
    if local and not (create or teaches) and not Path(kb).expanduser().exists():
        raise KnowledgeBaseError(
            f"--kb {kb}: no knowledge base there; check the path, or pass --create to make a new "
            "one (the commands that teach, load-pack, observe and teach, make it without)"
        )
    try:
        return KnowledgeBase.open(kb, create=True if create else None)
    except KnowledgeBaseError as exc:
        if "create=True" not in str(exc):
            raise
        raise KnowledgeBaseError(
            f"--kb {kb} is an empty file or an SQLite database without tables, not a knowledge "
            "base; check the path, or pass --create to make one in it"
        ) from None


_PHRASES = (
    (re.compile(r"\(known objects: \[\]\)"),
     "(the knowledge base holds no object yet: gxprob load-pack paper2014, or gxprob observe)"),
    (re.compile(r"observe it first with kb\.observe\(cloud, name\)"),
     "observe it first with gxprob observe CLOUD NAME (or NAME --sim SHAPE, --ycb NAME)"),
    (re.compile(r"teach a gxprob\.Demonstration\(task=('[^']*'), \.\.\.\) first"),
     r"teach it first with gxprob teach OBJECT \1 (--negative for an object that does not afford it)"),
    (re.compile(r"teach a Demonstration with a grasp \(a fraction of the main axis or a pose\)"),
     "teach one with a grasp: gxprob teach OBJECT TASK --fraction F (0 = the bottom, 1 = the top)"),
    (re.compile(r"teach a demonstration with a grasp for this task first"),
     "teach one with a grasp first: gxprob teach OBJECT TASK --fraction F"),
    (re.compile(r"give it one with kb\.set_simulated\(obj, gxprob\.sim\.ObjectSpec\.\.\.\) or "
                r"observe it with simulated="),
     "observe a simulated object instead: gxprob observe NAME --sim SHAPE, or --ycb NAME"),
    (re.compile(r"pass viewpoint= \(the sensor position\)"), "pass --viewpoint X,Y,Z (the sensor position)"),
    (re.compile(r"\(?KnowledgeBase\.open\(path, create=True\);? \(?in the CLI --create\)\)?"),
     "with --create"),
    (re.compile(r"^proposals must"), "--proposals must"),
)  # fmt: skip
"""The knowledge base's advice phrased for its Python API, rephrased for the command line (as
:func:`gxprob.service.app.for_http` does for the service)."""


def rephrase(message: str, phrases: Sequence[tuple[re.Pattern[str], str]]) -> str:
    """``message`` on one line, each ``(pattern, replacement)`` of ``phrases`` applied in turn:
    the knowledge base's advice to Python callers phrased for another interface (the CLI's
    :func:`for_cli`, the service's ``for_http``)."""
    text = " ".join(message.split())
    for pattern, replacement in phrases:
        text = pattern.sub(replacement, text)
    return text


def for_cli(message: str) -> str:
    """``message`` on one line, with the advice the knowledge base gives Python callers (``kb.
    observe(...)``, ``create=True``) phrased as ``gxprob`` commands and flags."""
    return rephrase(message, _PHRASES)


def print_error(exc: BaseException) -> None:
    """Show ``exc`` as one red line (its text escaped: messages hold brackets), its advice
    phrased for the command line (:func:`for_cli`)."""
    text = for_cli(str(exc))
    console.print(f"[red]error:[/] {escape(text)}", soft_wrap=True)


def guarded(fn: F) -> F:
    """Run a command; a gxprob error is printed by :func:`print_error` and exits with code 2."""

    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except GxprobError as exc:
            print_error(exc)
            raise typer.Exit(EXIT_ERROR) from exc

    return run  # type: ignore[return-value]


def _print_version(value: bool) -> None:
    if value:
        from gxprob import __version__

        console.print(f"gxprob {__version__}")
        raise typer.Exit()


SHELLS = ("bash", "zsh", "fish", "powershell", "pwsh")
"""The shells ``--show-completion`` and ``--install-completion`` write a script for."""

PROG = "gxprob"
COMPLETE_VAR = "_GXPROB_COMPLETE"
"""The variable the completion script sets when it asks ``gxprob`` for completions."""


def completion_script(shell: str) -> str:
    """The script that completes ``gxprob``'s commands and options in ``shell`` (typer's)."""
    from typer.completion import completion_init, get_completion_script

    completion_init()
    return get_completion_script(prog_name=PROG, complete_var=COMPLETE_VAR, shell=shell)


def _show_completion(value: Shell | None) -> None:
    if value:
        typer.echo(completion_script(value.value))
        raise typer.Exit()


def _install_completion(value: Shell | None) -> None:
    if value:
        from typer.completion import completion_init, install

        completion_init()
        shell, path = install(shell=value.value, prog_name=PROG, complete_var=COMPLETE_VAR)
        console.print(f"{shell} completion installed in {path}; it applies in new terminals")
        raise typer.Exit()


Shell = enum.Enum("Shell", {name: name for name in SHELLS}, type=str)
"""The ``SHELL`` of ``--show-completion`` and ``--install-completion``."""


def root_options(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_print_version, is_eager=True, help="print the version"),
    ] = False,
    show_completion: Annotated[
        Shell | None,
        typer.Option(
            "--show-completion", metavar="SHELL", is_eager=True, case_sensitive=False,
            callback=_show_completion, help="print the completion script of SHELL (bash, zsh, "
            "fish, powershell, pwsh): eval \"$(gxprob --show-completion bash)\"",
        ),
    ] = None,
    install_completion: Annotated[
        Shell | None,
        typer.Option(
            "--install-completion", metavar="SHELL", is_eager=True, case_sensitive=False,
            callback=_install_completion, help="add the completion script to SHELL's startup file",
        ),
    ] = None,
) -> None:  # fmt: skip
    """gxprob: task-oriented grasp transfer."""
