"""``gxprob serve``: the JSON-over-HTTP service on one knowledge base (:mod:`gxprob.service`).
:mod:`gxprob.cli` registers it on the app; FastAPI and uvicorn are imported when it runs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gxprob.cli_common import KbOption, console, open_kb
from gxprob.errors import DependencyError, ValidationError

__all__ = ["serve"]


def serve(
    token_file: Annotated[
        Path,
        typer.Option(help="a file holding the bearer token every client must send"),
    ],
    kb: KbOption = "gxprob.sqlite",
    host: Annotated[str, typer.Option(help="address to listen on (loopback by default)")] = (
        "127.0.0.1"
    ),
    port: Annotated[int, typer.Option(help="port to listen on")] = 8000,
    allow_remote: Annotated[
        bool,
        typer.Option("--allow-remote", help="listen on a non-loopback --host (token in clear!)"),
    ] = False,
    create: Annotated[
        bool, typer.Option("--create", help="create the knowledge base when --kb names none")
    ] = False,
    max_body_mb: Annotated[
        float, typer.Option(help="the largest request body (MiB); larger ones get 413")
    ] = 32.0,
) -> None:
    """Serve the knowledge base over HTTP (JSON): observe, teach, affords, plan, record_trial,
    history; the API's docs at http://HOST:PORT/docs."""
    try:
        from gxprob.service import check_host, read_token
        from gxprob.service import serve as run
    except ImportError as exc:
        raise DependencyError(
            f"gxprob serve needs FastAPI and uvicorn ({exc.name} is missing): "
            "pip install 'gxprob[service]'"
        ) from exc
    if not 0 < max_body_mb <= 4096:
        raise ValidationError(f"--max-body-mb must lie in (0, 4096], got {max_body_mb}")
    check_host(host, allow_remote)  # before opening anything
    token = read_token(token_file)
    with open_kb(kb, create=create) as base:
        console.print(
            f"serving {base.url} on http://{host}:{port} (docs: /docs); Ctrl-C stops",
            soft_wrap=True,
        )
        run(base, token=token, host=host, port=port, allow_remote=allow_remote,
            max_body=int(max_body_mb * 1024 * 1024))  # fmt: skip
