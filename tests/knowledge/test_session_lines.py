"""``gxprob session`` (issue 19 item 6): real line numbers, in a script and interactively, and a
``help`` command."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

import gxprob as gx
from gxprob.cli import app
from gxprob.knowledge.session import COMMANDS, Session, SessionError


def test_lines_are_numbered_across_calls_of_run():
    with gx.KnowledgeBase.open() as kb:
        session = Session(kb)
        assert [s.line for s in session.run(["help"])] == [1]
        assert [s.line for s in session.run(["", "# a comment", "help ask"])] == [4]
        with pytest.raises(SessionError, match=r"^line 5 \('ask ghost pour'\)"):
            list(session.run(["ask ghost pour"]))
        assert [s.line for s in session.run(["suggest"])] == [6]


def test_help_lists_every_command_and_one_commands_usage():
    with gx.KnowledgeBase.open() as kb:
        session = Session(kb)
        (step,) = session.run(["help"])
        assert all(usage in step.message for usage, _ in COMMANDS.values())
        assert {name[len("_cmd_") :] for name in dir(Session) if name.startswith("_cmd_")} == set(
            COMMANDS
        )
        (step,) = session.run(["HELP demonstrate"])
        assert step.message.startswith("demonstrate <object> <task> <fraction>:")
        with pytest.raises(SessionError, match="no command 'fly'"):
            list(session.run(["help fly"]))
        with pytest.raises(SessionError, match="help \\[command\\] says more"):
            list(session.run(["fly"]))
        assert kb.history() == []


def test_the_interactive_session_names_the_line_typed(tmp_path):
    kb = tmp_path / "kb.sqlite"
    typed = "help\nask ghost pour\nhelp where\nquit\n"
    result = CliRunner().invoke(app, ["session", "--kb", str(kb)], input=typed)
    out = " ".join(result.output.split())
    assert result.exit_code == 0, out
    assert "line 2 ('ask ghost pour')" in out and "line 1 (" not in out
    assert "where <object> <task>: where to grasp it" in out
