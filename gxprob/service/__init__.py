"""``gxprob serve``: a JSON-over-HTTP service on one knowledge base, for robots and shared
teaching (FastAPI + uvicorn, the ``service`` extra).

:func:`~gxprob.service.app.create_app` builds the application on an open knowledge base;
:func:`~gxprob.service.server.serve` runs it with uvicorn. See ``docs/concepts/service.md``.
Importing this package imports FastAPI; ``import gxprob`` does not import it.
"""

from __future__ import annotations

from gxprob.service.app import DEFAULT_MAX_BODY, create_app
from gxprob.service.server import check_host, read_token, serve

__all__ = ["DEFAULT_MAX_BODY", "check_host", "create_app", "read_token", "serve"]
