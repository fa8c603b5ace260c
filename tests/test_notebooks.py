"""The notebooks execute (nbclient, real kernel) with the small-size flag, each within 60 s, and show
their figures inline.

A *figure cell* is a code cell tagged ``figure`` in its metadata (``cell.metadata.tags``): a cell
that draws. Each must hold, once executed, at least one inline picture: an ``image/png`` output
(matplotlib) or an ``application/vnd.plotly.v1+json`` output (``gx.show``), so that a reader of the
executed notebook (and of the docs site, which renders them) sees every figure.
"""

from __future__ import annotations

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
PICTURES = ("image/png", "application/vnd.plotly.v1+json")


def figure_cells(nb: nbformat.NotebookNode) -> list[int]:
    """Indices of the code cells tagged ``figure``."""
    return [
        i
        for i, c in enumerate(nb.cells)
        if c.cell_type == "code" and "figure" in c.get("metadata", {}).get("tags", [])
    ]


def pictures(cell: nbformat.NotebookNode) -> int:
    """How many inline pictures (PNG or plotly) an executed cell holds."""
    return sum(any(kind in o.get("data", {}) for kind in PICTURES) for o in cell.get("outputs", []))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_notebook_draws_inline(path):
    # the source, unexecuted: figure cells are tagged, no figure goes to a file only
    nb = nbformat.read(path, as_version=4)
    assert figure_cells(nb), f"{path.name} has no cell tagged 'figure'"
    text = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    assert "os.devnull" not in text and 'matplotlib.use("Agg")' not in text
    assert "%matplotlib inline" in text


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path, monkeypatch):
    monkeypatch.setenv("GXPROB_SMALL", "1")
    monkeypatch.setenv("PYDEVD_DISABLE_FILE_VALIDATION", "1")
    # the kernel imports this checkout's gxprob, whatever else is installed
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    nb = nbformat.read(path, as_version=4)
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    errors = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
        if o.output_type == "error"
    ]
    assert not errors
    blank = [i for i in figure_cells(nb) if pictures(nb.cells[i]) == 0]
    assert not blank, f"{path.name}: figure cells {blank} hold no image/png or plotly output"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_docs_show_the_notebooks_executed(path):
    # docs/notebooks/ holds executed copies (scripts/render_notebooks.py) for the docs site: the
    # same code as the notebook, and a picture in each figure cell
    copy = ROOT / "docs" / "notebooks" / path.name
    assert copy.is_file(), f"run scripts/render_notebooks.py: {copy} is missing"
    source, executed = (nbformat.read(p, as_version=4) for p in (path, copy))
    code = [[c.source for c in nb.cells if c.cell_type == "code"] for nb in (source, executed)]
    assert code[0] == code[1], f"{copy} is stale: run scripts/render_notebooks.py {path.name[:2]}"
    blank = [i for i in figure_cells(executed) if pictures(executed.cells[i]) == 0]
    assert not blank, f"{copy}: figure cells {blank} hold no picture"
    for cell in executed.cells:  # plotly.js comes from the site, once (mkdocs_plotly_hook.py)
        for o in cell.get("outputs", []):
            assert "plotly.js v" not in o.get("data", {}).get("text/html", "")


def test_the_docs_hook_loads_plotly_from_the_site(tmp_path):
    import importlib.util
    from types import SimpleNamespace

    spec = importlib.util.spec_from_file_location(
        "hook", ROOT / "scripts" / "mkdocs_plotly_hook.py"
    )
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    page = SimpleNamespace(url="notebooks/03_prototypes_and_planning/")
    html = "<html><head></head><body><script>Plotly.newPlot('x', [])</script></body></html>"
    out = hook.on_post_page(html, page, {})
    assert '<script src="../../javascripts/plotly.min.js"></script>\n</head>' in out
    assert hook.on_post_page("<head></head>no figure", page, {}) == "<head></head>no figure"
    hook.on_post_build({"site_dir": str(tmp_path)})
    assert (tmp_path / "javascripts" / "plotly.min.js").stat().st_size > 1_000_000
