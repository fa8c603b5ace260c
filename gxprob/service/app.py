"""The service's FastAPI application: one knowledge base, many clients.

Every call on the knowledge base runs in one worker thread, one at a time (:class:`KbWorker`),
so the clients' requests are serialised on the knowledge base while the event loop stays free to
answer others (a refused token, ``/health``); decoding a cloud runs outside that thread. Each call
first catches up with the knowledge base's event log (the knowledge base does so itself), so
several servers on one PostgreSQL knowledge base answer from each other's teaching.

Errors: a typed :class:`~gxprob.errors.GxprobError` becomes a 4xx JSON answer ``{"error": type,
"message": text}`` (404 for an unknown object or task, 501 for a missing optional part, 409 for a
knowledge base that cannot be written, 400 for the rest); a malformed body a 422 naming the field;
anything else a 500 whose message names no internals (the traceback goes to the server's log).
"""

from __future__ import annotations

import asyncio
import functools
import logging
import re
from collections.abc import AsyncIterator, Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from typing import Annotated, Any, TypeVar

from fastapi import Depends, FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi_offline import FastAPIOffline
from starlette.exceptions import HTTPException as StarletteHTTPException

from gxprob import __version__
from gxprob.cli_common import rephrase
from gxprob.errors import (
    DependencyError,
    GxprobError,
    KnowledgeBaseError,
    UnknownObjectError,
    UnknownTaskError,
)
from gxprob.service.gate import RequestGate, token_matches

__all__ = ["DEFAULT_MAX_BODY", "KbWorker", "create_app", "for_http"]

log = logging.getLogger(__name__)

DEFAULT_MAX_BODY = 32 * 1024 * 1024
"""The largest request body (bytes) by default: 32 MiB, a 1280 x 720 organised PointCloud2."""

T = TypeVar("T")


class InternalError(Exception):
    """An untyped failure inside a handler (a bug): answered 500, logged with its traceback."""


class KbWorker:
    """Runs the calls on a knowledge base in one thread, one at a time, in arrival order."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gxprob-kb")

    async def __call__(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(
            self._pool, functools.partial(_typed, fn, *args, **kwargs)
        )

    def shutdown(self) -> None:
        """Finish the running call and stop the thread."""
        self._pool.shutdown(wait=True, cancel_futures=True)


def _typed(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``fn(*args, **kwargs)``; an untyped exception is logged and becomes an InternalError."""
    try:
        return fn(*args, **kwargs)
    except (GxprobError, RequestValidationError, HTTPException):
        raise
    except Exception as exc:
        log.exception("the service failed on a request")
        raise InternalError(type(exc).__name__) from exc


def _status(exc: GxprobError) -> int:
    if isinstance(exc, UnknownObjectError | UnknownTaskError):
        return 404
    if isinstance(exc, DependencyError):
        return 501
    if isinstance(exc, KnowledgeBaseError):
        return 409
    return 400


_PHRASES = (
    (re.compile(r"observe it first with kb\.observe\(cloud, name\)"), "observe it first (POST /observe)"),
    (re.compile(r"teach a gxprob\.Demonstration\(task=('[^']*'), \.\.\.\) first"),
     r"teach it first (POST /teach with task \1)"),
    (re.compile(r"teach a Demonstration with a grasp"), "teach one with a grasp (POST /teach)"),
)  # fmt: skip
"""The knowledge base's advice phrased for its Python API, rephrased for this one."""


def for_http(message: str) -> str:
    """``message`` with the advice the knowledge base gives Python callers phrased for HTTP."""
    return rephrase(message, _PHRASES)


def _field(loc: Any) -> str:
    return ".".join(str(p) for p in loc) or "body"


def _install_handlers(app: FastAPI) -> None:
    @app.exception_handler(GxprobError)
    async def typed(_: Request, exc: GxprobError) -> JSONResponse:
        body = {"error": type(exc).__name__, "message": for_http(str(exc))}
        return JSONResponse(body, _status(exc))

    @app.exception_handler(RequestValidationError)
    async def malformed(_: Request, exc: RequestValidationError) -> JSONResponse:
        fields = [
            {"field": _field(e.get("loc", ())), "message": str(e.get("msg")), "type": e.get("type")}
            for e in exc.errors()
        ]
        text = "; ".join(f"{f['field']}: {f['message']}" for f in fields)
        return JSONResponse(
            {"error": "RequestValidationError", "message": text, "fields": fields}, 422
        )

    @app.exception_handler(StarletteHTTPException)
    async def http(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        body = {"error": "HTTPError", "message": str(exc.detail)}
        return JSONResponse(body, exc.status_code, headers=getattr(exc, "headers", None))

    @app.exception_handler(InternalError)
    async def internal(_: Request, exc: InternalError) -> JSONResponse:
        message = (
            f"the server failed on this request ({exc}); its log has the details: please report it"
        )
        return JSONResponse({"error": "InternalError", "message": message}, 500)


_BEARER = HTTPBearer(auto_error=False, description="the token of the server's --token-file")


def _authorised(
    request: Request, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_BEARER)]
) -> None:
    """The token again (the gate refused a wrong one before the body was read); this names the
    bearer scheme in the OpenAPI description, for the Swagger UI's 'Authorize'."""
    given = b"" if credentials is None else f"Bearer {credentials.credentials}".encode()
    if not token_matches(given, request.app.state.token):
        raise HTTPException(401, "missing or wrong bearer token", {"WWW-Authenticate": "Bearer"})


def create_app(kb: Any, token: str, *, max_body: int = DEFAULT_MAX_BODY) -> FastAPI:
    """The service's application on an open knowledge base (the caller closes it).

    Parameters
    ----------
    kb : KnowledgeBase
        The knowledge base the service teaches and queries.
    token : str
        The bearer token every request but ``/health`` and the docs must carry.
    max_body : int
        The largest request body accepted (bytes); larger ones are answered 413 unread.

    Returns
    -------
    FastAPI
        Its OpenAPI description at ``/openapi.json``, the Swagger UI at ``/docs`` (served from
        the ``fastapi-offline`` package: no network needed).
    """
    from gxprob.service import routes

    worker = KbWorker()

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        worker.shutdown()

    app = FastAPIOffline(
        title="gxprob",
        version=__version__,
        description=(
            "Teach and query a gxprob knowledge base over HTTP: observe clouds, teach "
            "demonstrations, ask for affordances and grasp plans, record trials. Every endpoint "
            "but /health needs the header `Authorization: Bearer <token>` (the server's "
            "--token-file; 'Authorize' above). Poses: position (m) + xyzw quaternion in the frame "
            "of the views ('world')."
        ),
        redoc_url=None,
        lifespan=lifespan,
    )
    _install_handlers(app)
    app.state.token = token

    @app.get("/health", tags=["service"])
    async def health() -> dict[str, str]:
        """Whether the server is up (no token needed)."""
        return {"status": "ok", "version": __version__}

    app.include_router(routes.router(kb, worker), dependencies=[Depends(_authorised)])
    app.add_middleware(RequestGate, token=token, max_body=max_body)
    return app
