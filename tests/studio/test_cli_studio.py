"""``gxprob studio``'s own refusals, before any server starts."""

from __future__ import annotations

from pathlib import Path

from gxprob.cli import main


def test_bad_port_is_refused(capsys) -> None:
    assert main(["studio", "--kb", ":memory:", "--port", "0"]) == 2
    assert "--port must lie in 1-65535" in capsys.readouterr().out


def test_damaged_knowledge_base_is_refused(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "kb.sqlite"
    bad.write_bytes(b"this is not a database")
    assert main(["studio", "--kb", str(bad), "--port", "8999"]) == 2
    out = capsys.readouterr().out
    assert out.startswith("error:") and "Traceback" not in out


def test_help_names_the_options(capsys) -> None:
    assert main(["studio", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--host" in out and "--port" in out and "--kb" in out
