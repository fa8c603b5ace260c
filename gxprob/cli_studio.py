"""``gxprob studio``: the teaching studio, a local web page on the knowledge base
(:mod:`gxprob.studio`). :mod:`gxprob.cli` registers it on the app."""

from __future__ import annotations

import time
from typing import Annotated

import typer

from gxprob.cli_common import CreateOption, KbOption, console, open_kb
from gxprob.errors import ValidationError

__all__ = ["studio"]


def studio(
    kb: KbOption = "gxprob.sqlite",
    host: Annotated[
        str, typer.Option(help="address to serve on (loopback by default)")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="port to serve on")] = 8080,
    create: CreateOption = False,
) -> None:
    """Serve the teaching studio on http://HOST:PORT: look at objects, plan, try and teach."""
    if not 0 < port < 65536:
        raise ValidationError(f"--port must lie in 1-65535, got {port}")
    from gxprob.studio.app import start

    with open_kb(kb, create=create, teaches=True) as base:
        server = start(base, host=host, port=port)
        url = f"http://{host}:{server.get_port()}"
        console.print(
            f"gxprob studio on [bold]{url}[/] for {base.url}; Ctrl-C to stop", soft_wrap=True
        )
        try:
            while True:
                time.sleep(3600.0)
        except KeyboardInterrupt:
            console.print("studio stopped")
        finally:
            server.stop()
