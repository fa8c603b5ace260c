"""Shell completion: ``gxprob --show-completion SHELL`` prints the script (the shell named, not
detected: it works without a shell in the environment), and the script's request completes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = "from gxprob.cli import main; raise SystemExit(main())"


def gxprob(*args: str, **env: str) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if k not in ("SHELL", "COMP_WORDS")}
    return subprocess.run(
        [sys.executable, "-c", CLI, *args], cwd=ROOT, env={**clean, "PYTHONPATH": str(ROOT), **env},
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip


def test_show_completion_prints_the_bash_script():
    done = gxprob("--show-completion", "bash")
    assert done.returncode == 0, done.stderr
    assert "complete -o default -F _gxprob_completion gxprob" in done.stdout
    assert "_GXPROB_COMPLETE=complete_bash" in done.stdout
    zsh = gxprob("--show-completion", "zsh")
    assert zsh.returncode == 0 and "#compdef gxprob" in zsh.stdout
    bad = gxprob("--show-completion", "tcsh")
    assert bad.returncode == 2 and "tcsh" in bad.stderr + bad.stdout


def test_the_scripts_request_completes_commands():
    """What the bash script runs on <TAB>: the commands that start with the word typed."""
    done = gxprob(COMP_WORDS="gxprob aff", COMP_CWORD="1", _GXPROB_COMPLETE="complete_bash")
    assert done.returncode == 0 and done.stdout.split() == ["affords"], done
    sub = gxprob(COMP_WORDS="gxprob kb i", COMP_CWORD="2", _GXPROB_COMPLETE="complete_bash")
    assert sorted(sub.stdout.split()) == ["import", "info"]
