"""``--kb`` and ``--create`` (issues 18 and 19): a query refuses a missing file unless ``--create``;
the commands that teach make a missing file; an existing empty file (0 bytes, or an SQLite database
without tables) becomes a knowledge base only with ``--create``; a read-only file answers queries."""

from __future__ import annotations

import sqlite3

import pytest

import gxprob as gx
from gxprob.cli import main

QUERIES = (["kb", "info"], ["trials"], ["suggest"], ["prototypes"])


@pytest.mark.parametrize("query", QUERIES)
def test_a_query_refuses_a_missing_file_unless_create(tmp_path, capsys, query):
    kb = tmp_path / "kb.sqlite"
    assert main([*query, "--kb", str(kb)]) == 2
    assert "--create" in capsys.readouterr().out and not kb.exists()
    assert main([*query, "--kb", str(kb), "--create"]) == 0
    with gx.KnowledgeBase.open(kb) as base:
        assert base.history() == []


@pytest.mark.parametrize("make", ["0 bytes", "empty sqlite"])
def test_an_empty_file_needs_create_even_to_teach(tmp_path, capsys, make):
    kb = tmp_path / "kb.sqlite"
    kb.touch()
    if make == "empty sqlite":
        con = sqlite3.connect(kb)
        con.execute("PRAGMA user_version = 7")
        con.commit()
        con.close()
    size = kb.stat().st_size
    for command in (["kb", "info"], ["teach", "ghost", "pour"]):
        assert main([*command, "--kb", str(kb)]) == 2
        said = " ".join(capsys.readouterr().out.split())
        assert "empty file" in said and "--create" in said and "create=True" not in said
        assert kb.stat().st_size == size
    assert main(["kb", "info", "--kb", str(kb), "--create"]) == 0
    assert main(["kb", "info", "--kb", str(kb)]) == 0


def test_a_command_that_teaches_makes_a_missing_file(tmp_path, capsys):
    kb = tmp_path / "kb.sqlite"
    assert main(["teach", "ghost", "pour", "--kb", str(kb)]) == 2  # unknown object: nothing taught
    assert "unknown object 'ghost'" in capsys.readouterr().out
    with gx.KnowledgeBase.open(kb, create=False) as base:
        assert base.history() == []


def test_a_read_only_file_answers_queries_and_refuses_teaching(tmp_path, capsys):
    kb = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(kb):
        pass
    kb.chmod(0o444)
    try:
        assert main(["kb", "info", "--kb", str(kb)]) == 0
        assert main(["teach", "ghost", "pour", "--kb", str(kb)]) == 2
        said = " ".join(capsys.readouterr().out.split())
        assert "another process" not in said
    finally:
        kb.chmod(0o644)
