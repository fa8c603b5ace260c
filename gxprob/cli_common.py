"""Shared pieces of the ``gxprob`` command: the console, the ``--kb`` option and typed errors.

Every command is wrapped by :func:`guarded`: a :class:`~gxprob.errors.GxprobError` becomes one red
line (the message says what was wrong and what to do) and exit code 2, whether the command runs
through :func:`gxprob.cli.main`, the console script or typer's ``CliRunner``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape

from gxprob.errors import GxprobError

__all__ = [
    "EXIT_ERROR",
    "CreateOption",
    "KbOption",
    "console",
    "guarded",
    "open_kb",
    "print_error",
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


def print_error(exc: BaseException) -> None:
    """Show ``exc`` as one red line (its text escaped: messages hold brackets)."""
    text = " ".join(str(exc).split())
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


def root_options(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_print_version, is_eager=True, help="print the version"),
    ] = False,
) -> None:
    """gxprob: task-oriented grasp transfer."""
