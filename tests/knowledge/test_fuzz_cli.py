"""Fuzzing the ``gxprob`` command: generated argument lists for the query commands, observe and teach.

Each run goes through typer's CliRunner on :data:`gxprob.cli.app` against a real SQLite file and
must end with exit code 0 (done) or 2 (a usage error, or a gxprob error as one line
``error: ...``; no traceback); exit code 1 or a traceback is a failure. A refused command leaves the file's bytes
as they were.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import gxprob as gx
from tests.knowledge.test_fuzz import NAMES, Tally, finish, fuzz_settings

WORDS = st.one_of(
    st.sampled_from(["can", "carton", "pour", "shake", "ghost", "", "-k", "--task", "--json"]),
    st.sampled_from(["0", "-1", "1e309", "nan", "inf", "0.5", "2", "--fraction", "--negative"]),
    st.sampled_from(["--no-plan", "--seed", "--object", "--kb", "--create", "--", "-", "x" * 300]),
    NAMES.filter(lambda s: "\x00" not in s and not any(0xD800 <= ord(c) <= 0xDFFF for c in s)),
)
COMMANDS = {
    "affords": lambda o, t, n: ["affords", o, t],
    "fraction": lambda o, t, n: ["fraction", o, t],
    "why": lambda o, t, n: ["why", o, t, "--no-plan"],
    "suggest": lambda o, t, n: ["suggest", "-k", n, "--task", t],
    "suggest json": lambda o, t, n: ["suggest", "--json", "-k", n],
    "trials": lambda o, t, n: ["trials", "--object", o, "--task", t],
    "prototypes": lambda o, t, n: ["prototypes"],
    "kb info": lambda o, t, n: ["kb", "info"],
    "teach": lambda o, t, n: ["teach", t, o, "--fraction", n],
    "teach negative": lambda o, t, n: ["teach", t, o, "--negative"],
    "observe": lambda o, t, n: ["observe", n, o],
}


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_fuzz_cli_commands(can, carton, tmp_path, monkeypatch, pytestconfig):
    from typer.testing import CliRunner

    from gxprob.cli import app

    monkeypatch.chdir(tmp_path)  # generated words such as "--kb --create" name files here
    kb_path = tmp_path / "cli.sqlite"
    with gx.KnowledgeBase.open(kb_path) as kb:
        kb.observe(can, "can")
        kb.observe(carton, "carton")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
    files = {
        "cloud": str(can.to_file(tmp_path / "can.ply")),
        "junk": str(tmp_path / "junk.ply"),
        "missing": str(tmp_path / "missing.ply"),
    }
    Path(files["junk"]).write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\n")
    runner = CliRunner()
    tally = Tally()

    @fuzz_settings(400)
    @given(
        command=st.sampled_from(sorted(COMMANDS)),
        obj=st.one_of(st.sampled_from(["can", "carton", "ghost"]), WORDS),
        task=st.one_of(st.sampled_from(["pour", "shake"]), WORDS),
        number=st.one_of(
            st.sampled_from(["0.5", "3", "1"]),
            st.sampled_from(sorted(files.values())),
            WORDS,
        ),
        extra=st.lists(WORDS, max_size=2),
    )
    def run(command, obj, task, number, extra):
        args = [*COMMANDS[command](obj, task, number), *extra, "--kb", str(kb_path)]
        before = _digest(kb_path)
        result = runner.invoke(app, args, catch_exceptions=True)
        out = result.output
        assert "Traceback" not in out, f"{args}: a traceback\n{out}"
        exc = result.exception
        assert exc is None or isinstance(exc, SystemExit), f"{args}: {exc!r}\n{out}"
        assert result.exit_code in (0, 2), f"{args}: exit code {result.exit_code}\n{out}"
        if result.exit_code == 2:
            tally.outcomes["exit 2"] += 1
            assert out.strip(), f"{args}: refused without a message"
            if not out.startswith("Usage:"):  # not typer's usage error: gxprob's one red line
                assert out.startswith("error: ") and len(out.strip().splitlines()) == 1, out
            assert _digest(kb_path) == before, f"{args}: a refused command changed the file"
        else:
            tally.outcomes["accepted"] += 1

    t0 = time.perf_counter()
    run()
    with gx.KnowledgeBase.open(kb_path) as kb:
        assert kb.verify() == []
        assert np.isfinite([d["fraction"] or 0.0 for d in kb.demonstrations()]).all()
    finish(pytestconfig, "fuzz: CLI commands", tally, t0)
