"""The package itself: a light import, the public names, and the README example."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import gxprob

ROOT = Path(__file__).resolve().parent.parent


def test_import_gxprob_loads_neither_open3d_nor_pybullet_nor_torch():
    code = "import sys, gxprob; print(sorted(m for m in ('open3d', 'pybullet', 'torch', 'pyro') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_public_names_resolve():
    for name in gxprob.__all__:
        assert getattr(gxprob, name) is not None, name
    assert gxprob.__all__ == sorted(gxprob.__all__)


def test_the_readme_examples_run():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 2, "the README has its python examples"
    outputs = []
    for block in blocks:
        out = subprocess.run(
            [sys.executable, "-c", block], capture_output=True, text=True, cwd=ROOT, check=False
        )
        assert out.returncode == 0, out.stderr
        outputs.append(out.stdout)
    assert "grasp at" in outputs[0]


def test_opening_a_knowledge_base_does_not_import_torch():
    code = (
        "import sys, gxprob as gx\n"
        "kb = gx.KnowledgeBase.open(':memory:')\n"
        "print(sorted(m for m in ('torch', 'pyro', 'open3d', 'pybullet') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
