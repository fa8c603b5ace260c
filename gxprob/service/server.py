"""Running the service: the token file, the loopback rule, and uvicorn.

The server listens on loopback unless told otherwise: over plain HTTP the bearer token travels in
clear text, so a non-loopback ``host`` is refused unless ``allow_remote`` (put TLS in front, e.g.
a reverse proxy, or keep to a trusted network).
"""

from __future__ import annotations

import ipaddress
import logging
import os
import stat
from pathlib import Path
from typing import Any

from gxprob.errors import FileFormatError, ValidationError

__all__ = ["MIN_TOKEN_LENGTH", "check_host", "read_token", "serve"]

log = logging.getLogger(__name__)

MIN_TOKEN_LENGTH = 16
"""The shortest token accepted (characters)."""

_MAKE_ONE = "python -c 'import secrets; print(secrets.token_urlsafe(32))' > PATH; chmod 600 PATH"


def read_token(path: str | os.PathLike[str]) -> str:
    """The bearer token in ``path`` (its first line, stripped).

    Raises
    ------
    FileFormatError
        No such file.
    ValidationError
        A token shorter than :data:`MIN_TOKEN_LENGTH` or not printable ASCII without spaces.
    """
    p = Path(path).expanduser()
    if not p.is_file():
        raise FileFormatError(f"--token-file {p}: no such file; make one with {_MAKE_ONE}")
    lines = p.read_text(encoding="utf-8", errors="replace").strip().splitlines()
    token = lines[0].strip() if lines else ""
    if len(token) < MIN_TOKEN_LENGTH or not token.isascii() or not token.isprintable():
        raise ValidationError(
            f"--token-file {p}: the token must be at least {MIN_TOKEN_LENGTH} printable ASCII "
            f"characters (got {len(token)}); make one with {_MAKE_ONE}"
        )
    if any(c.isspace() for c in token):
        raise ValidationError(
            f"--token-file {p}: the token holds a space; make one with {_MAKE_ONE}"
        )
    if p.stat().st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        log.warning("%s: other users can read the token file; chmod 600 it", p)
    return token


def check_host(host: str, allow_remote: bool) -> None:
    """Refuse a ``host`` other than loopback unless ``allow_remote`` (then warn)."""
    name = host.strip().strip("[]")
    try:
        loopback = name == "localhost" or ipaddress.ip_address(name).is_loopback
    except ValueError:
        loopback = False
    if loopback:
        return
    if not allow_remote:
        raise ValidationError(
            f"--host {host} is not loopback: the service answers on 127.0.0.1 by default, since "
            "its bearer token travels in clear text over HTTP; pass --allow-remote to listen on "
            "it anyway (behind TLS, e.g. a reverse proxy, or on a trusted network)"
        )
    log.warning("listening on %s: the bearer token travels in clear text over HTTP", host)


def serve(
    kb: Any,
    *,
    token: str,
    host: str = "127.0.0.1",
    port: int = 8000,
    allow_remote: bool = False,
    max_body: int | None = None,
    log_level: str = "info",
) -> None:
    """Serve ``kb`` (an open KnowledgeBase; the caller closes it) until interrupted (Ctrl-C)."""
    import uvicorn

    from gxprob.service.app import DEFAULT_MAX_BODY, create_app

    check_host(host, allow_remote)
    if not 0 <= int(port) <= 65535:
        raise ValidationError(f"--port must lie in [0, 65535], got {port}")
    app = create_app(kb, token, max_body=DEFAULT_MAX_BODY if max_body is None else max_body)
    config = uvicorn.Config(app, host=host, port=int(port), log_level=log_level, lifespan="on")
    uvicorn.Server(config).run()
