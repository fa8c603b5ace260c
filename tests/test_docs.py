"""The documentation site builds in strict mode (no warnings: every API page resolves), and the
worked examples of the contributing guide run."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_mkdocs_builds_strict(tmp_path):
    mkdocs = shutil.which("mkdocs", path=str(Path(sys.executable).parent))
    if mkdocs is None:
        pytest.skip("mkdocs is not installed (pip install -e '.[docs]'); make test installs it")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    out = subprocess.run(
        [mkdocs, "build", "--strict", "-d", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    page = (tmp_path / "site" / "api" / "knowledge" / "index.html").read_text()
    assert "KnowledgeBase" in page and "load_pack" in page


def _python_blocks(page: Path) -> list[str]:
    import re

    return re.findall(r"```python\n(.*?)```", page.read_text(), re.S)


@pytest.mark.parametrize("index", range(len(_python_blocks(ROOT / "docs" / "contributing.md"))))
def test_the_worked_examples_of_the_contributing_guide_run(index: int) -> None:
    # each block in a fresh interpreter, as a reader would paste it
    block = _python_blocks(ROOT / "docs" / "contributing.md")[index]
    out = subprocess.run(
        [sys.executable, "-c", block], capture_output=True, text=True, cwd=ROOT, check=False
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip(), "every example prints what it shows"
