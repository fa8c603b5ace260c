"""Teaching sessions driven from a script: teach, ask, relabel, ask again."""

from __future__ import annotations

import pytest

import gxprob as gx
from gxprob.cli import main
from gxprob.knowledge.session import Session, SessionError

SCRIPT = """\
# Fig. 4 of the paper, as a teaching session
pack paper2014 none
demonstrate "cleaning spray cylinder" pour 0.81
demonstrate "salt cuboid" pour 0.69
label "mashed potato cuboid" pour no
ask "salt cylinder" pour
ask "mashed potato cuboid" pour
label "mashed potato cuboid" pour yes      # relabel: the potato box pours after all
ask "mashed potato cuboid" pour
observe "squat box" box 0.10 0.11 0.12
ask "squat box" pour
where "salt cylinder" pour
"""


def test_a_session_script_moves_the_posteriors_as_it_should():
    with gx.KnowledgeBase.open() as kb:
        steps = list(Session(kb).run(SCRIPT.splitlines()))
    asks = [s for s in steps if s.command.startswith("ask")]
    cyl, potato_before, potato_after, squat = (s.values for s in asks)
    assert cyl["probability"] > 0.5 and cyl["rule"]
    assert potato_before["probability"] < 0.5 and not potato_before["rule"]
    # relabelling: the potato now affords pour, and elongation's relevance fell below 0.5
    assert potato_after["rule"] and potato_after["probability"] > potato_before["probability"]
    assert potato_before["relevance elongation"] > 0.5 > potato_after["relevance elongation"]
    assert squat["rule"]
    where = steps[-1].values["fraction"]
    assert 0.5 < where < 0.9
    assert [s.line for s in steps][:2] == [2, 3]  # comments and blank lines are skipped


def test_the_cli_runs_a_session_script(tmp_path, capsys):
    script = tmp_path / "teach.gx"
    script.write_text(SCRIPT + 'expect "squat box" pour affords\n')
    assert main(["session", "--kb", str(tmp_path / "kb.sqlite"), "--script", str(script)]) == 0
    out = " ".join(capsys.readouterr().out.split())  # rich wraps long lines
    assert "salt cylinder affords pour" in out
    assert "as expected" in out
    with gx.KnowledgeBase.open(tmp_path / "kb.sqlite") as kb:  # the session wrote a real file
        assert kb.affords("mashed potato cuboid", "pour").rule_decision
        assert kb.verify() == []


@pytest.mark.parametrize(
    "line, message",
    [
        ("juggle x y", "unknown command"),
        ("label a pour maybe", "yes or no"),
        ("demonstrate a pour high", "number"),
        ("ask onlyone", "usage"),
        ('ask "unclosed pour', "quote"),
        ("observe thing box 0.1 x 0.2", "metres"),
    ],
)
def test_malformed_commands_name_their_line(line, message):
    with gx.KnowledgeBase.open() as kb:
        with pytest.raises(SessionError, match=message) as info:
            list(Session(kb).run(["# header", line]))
        assert "line 2" in str(info.value)
        assert kb.history() == []


def test_a_failed_expectation_stops_the_script(tmp_path, capsys):
    script = tmp_path / "bad.gx"
    script.write_text('pack paper2014 fig4\nexpect "mashed potato cuboid" pour affords\n')
    assert main(["session", "--kb", str(tmp_path / "kb.sqlite"), "--script", str(script)]) == 2
    out = " ".join(capsys.readouterr().out.split())  # rich wraps long lines
    assert "expected mashed potato cuboid to afford pour" in out


def test_the_suggest_command_lists_what_to_teach_next_and_why():
    with gx.KnowledgeBase.open() as kb:
        steps = list(Session(kb).run(["pack paper2014", "suggest 2", "suggest"]))
        head = len(kb.history())
        two, three = steps[1], steps[2]
        assert len(two.values) == 2 and len(three.values) == 3
        assert two.message.startswith("1. ") and "nats" in two.message
        assert next(iter(two.values)).startswith("1. ") and "nats" in str(two.values)
        assert len(kb.history()) == head  # suggest is a read
        for bad, message in (
            ("suggest 0", "positive integer"),
            ("suggest many", "positive integer"),
        ):
            with pytest.raises(SessionError, match=message):
                list(Session(kb).run([bad]))
        with pytest.raises(SessionError, match="usage: suggest"):
            list(Session(kb).run(["suggest 1 2"]))
    with gx.KnowledgeBase.open() as empty:
        assert "nothing to suggest" in Session(empty).execute("suggest").message
