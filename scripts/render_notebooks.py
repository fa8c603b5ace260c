"""Execute the notebooks of notebooks/ and write the executed copies the docs site shows
(docs/notebooks/, rendered by mkdocs-jupyter without executing them again).

    PYTHONPATH=. OMP_NUM_THREADS=1 .venv/bin/python scripts/render_notebooks.py [--small] [NAME ...]

``--small`` sets ``GXPROB_SMALL`` (the test suite's sizes); NAME picks notebooks by a prefix of
their file name (``03``). The inline plotly figures keep their plotly JSON and get an HTML form
without plotly.js inside: the docs site loads plotly.js once, from the copy of the installed plotly
package that ``scripts/mkdocs_plotly_hook.py`` puts into the site (no network needed). Run it after
changing a notebook (``tests/test_notebooks.py`` checks that the copies hold the same code).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parent.parent
SOURCE, TARGET = ROOT / "notebooks", ROOT / "docs" / "notebooks"
PLOTLY = "application/vnd.plotly.v1+json"


def _plotly_html(outputs: list) -> None:
    """Each plotly output's HTML, again from its JSON, without plotly.js inside."""
    import plotly.io as pio

    for o in outputs:
        data = o.get("data", {})
        if PLOTLY in data:
            fig = pio.from_json(json.dumps(data[PLOTLY]))
            data["text/html"] = pio.to_html(fig, include_plotlyjs=False, full_html=False)


def render(path: Path, small: bool) -> float:
    """Execute one notebook into docs/notebooks; returns the seconds it took."""
    nb = nbformat.read(path, as_version=4)
    env = {"GXPROB_SMALL": "1"} if small else {}
    os.environ.update(env, PYDEVD_DISABLE_FILE_VALIDATION="1")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    if not small:
        os.environ.pop("GXPROB_SMALL", None)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as work:  # files a notebook writes stay out of the tree
        NotebookClient(
            nb, timeout=3600, kernel_name="python3", resources={"metadata": {"path": work}}
        ).execute()
    elapsed = time.perf_counter() - start
    for cell in nb.cells:
        if cell.cell_type == "code":
            _plotly_html(cell.get("outputs", []))
    nb.metadata["gxprob"] = {
        "executed": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "small": small,
        "seconds": round(elapsed, 1),
    }
    TARGET.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, TARGET / path.name)
    return elapsed


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="prefixes of the notebooks to render (all)")
    parser.add_argument("--small", action="store_true", help="the test suite's sizes")
    args = parser.parse_args(argv)
    paths = sorted(SOURCE.glob("*.ipynb"))
    if args.names:
        paths = [p for p in paths if any(p.name.startswith(n) for n in args.names)]
    for path in paths:
        seconds = render(path, args.small)
        print(f"{path.name}: {seconds:.0f} s -> {TARGET / path.name}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
