"""mkdocs hook: the docs site's interactive plotly figures (the executed notebooks) work offline.

A page whose HTML draws a plotly figure (``Plotly.newPlot``) gets a ``<script>`` in its head that
loads ``javascripts/plotly.min.js`` from the site itself, and the build copies that file from the
installed plotly package: no network, and plotly.js is stored once rather than in every notebook.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

ASSET = "javascripts/plotly.min.js"


def _plotly_js() -> Path:
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


def on_post_page(output: str, page: Any, config: Any) -> str:
    """Load plotly.js (from the site) in the head of a page that draws plotly figures."""
    if "Plotly.newPlot" not in output or ASSET in output:
        return output
    depth = page.url.count("/") if page.url else 0
    tag = f'<script src="{"../" * depth}{ASSET}"></script>'
    return output.replace("</head>", f"{tag}\n</head>", 1)


def on_post_build(config: Any) -> None:
    """Copy the installed plotly's plotly.min.js into the site."""
    target = Path(config["site_dir"]) / ASSET
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(_plotly_js(), target)
