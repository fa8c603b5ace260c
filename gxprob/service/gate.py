"""The service's outer ASGI layer: the bearer token and the body-size cap, checked before the
application (and before any byte of the body is read).

A request to any path but the public ones (``/health`` and the offline docs) without
``Authorization: Bearer <token>`` is answered 401 at once; the token is compared with
:func:`hmac.compare_digest`. A ``Content-Length`` over the cap is answered 413 at once, the body
unread (uvicorn's flow control then stops reading the socket, so the server's memory does not take
it); a body without a length (chunked) is counted as it streams and answered 413 when it passes
the cap, the application's own response then dropped.

This layer needs no FastAPI: it is plain ASGI (a scope, ``receive`` and ``send``).
"""

from __future__ import annotations

import hmac
import json
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

__all__ = ["PUBLIC_PATHS", "PUBLIC_PREFIXES", "RequestGate", "error_body", "token_matches"]

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

PUBLIC_PATHS = frozenset({"/health", "/docs", "/docs/oauth2-redirect", "/openapi.json"})
"""Paths answered without the token: they hold no knowledge (the API's description only)."""

PUBLIC_PREFIXES = ("/static-offline-docs/",)
"""Path prefixes answered without the token: the Swagger UI's own JavaScript and CSS."""


def token_matches(authorization: bytes, token: str) -> bool:
    """Whether an ``Authorization`` header value is ``Bearer <token>`` (constant time)."""
    return hmac.compare_digest(authorization.strip(), b"Bearer " + token.encode("ascii"))


def error_body(error: str, message: str, **extra: Any) -> bytes:
    """The JSON of every error the service answers: ``{"error": type, "message": text, ...}``."""
    return json.dumps({"error": error, "message": message, **extra}).encode()


async def _answer(send: Send, status: int, body: bytes, headers: list[tuple[bytes, bytes]]) -> None:
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
                *headers,
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class RequestGate:
    """ASGI middleware: the token, then the body cap, then ``app``.

    Parameters
    ----------
    app : ASGI application
    token : str
        The bearer token every non-public request must carry.
    max_body : int
        The largest request body accepted (bytes).
    """

    def __init__(self, app: ASGIApp, *, token: str, max_body: int) -> None:
        self.app = app
        self._token = token
        self.max_body = int(max_body)

    @staticmethod
    def is_public(path: str) -> bool:
        """Whether ``path`` is served without the token."""
        return path in PUBLIC_PATHS or path.startswith(PUBLIC_PREFIXES)

    def authorised(self, headers: list[tuple[bytes, bytes]]) -> bool:
        """Whether the request's ``Authorization`` header carries the token (constant time)."""
        given = b""
        for key, value in headers:
            if key.lower() == b"authorization":
                given = value
        return token_matches(given, self._token)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = list(scope.get("headers", []))
        if not self.is_public(scope.get("path", "")) and not self.authorised(headers):
            body = error_body(
                "Unauthorized",
                "this request lacks the service's bearer token: send the header "
                "'Authorization: Bearer <token>' with the token of the server's --token-file",
            )
            await _answer(send, 401, body, [(b"www-authenticate", b"Bearer")])
            return
        declared = self._declared_length(headers)
        if declared is None:
            body = error_body("BadRequest", "the Content-Length header is not a whole number")
            await _answer(send, 400, body, [])
            return
        if declared > self.max_body:
            await _answer(send, 413, self._too_large(f"{declared} bytes"), [])
            return
        await self._capped(scope, receive, send)

    @staticmethod
    def _declared_length(headers: list[tuple[bytes, bytes]]) -> int | None:
        """The Content-Length (0 when absent), None when it is not a non-negative integer."""
        for key, value in headers:
            if key.lower() == b"content-length":
                text = value.decode("latin-1").strip()
                return int(text) if text.isdigit() else None
        return 0

    def _too_large(self, size: str) -> bytes:
        return error_body(
            "PayloadTooLarge",
            f"the request body is {size}, more than this server's limit of {self.max_body} "
            "bytes; send a smaller cloud (voxel-downsample it: the knowledge base keeps a 3 mm "
            "grid) or start the server with a larger --max-body-mb",
        )

    async def _capped(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Run the app, counting the body as it streams; past the cap, answer 413 and stop."""
        seen = 0
        started = answered = False

        async def counted_receive() -> Message:
            nonlocal seen, answered
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_body and not answered:
                    answered = True
                    if not started:
                        await _answer(send, 413, self._too_large(f"over {seen} bytes"), [])
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if answered:
                return  # the 413 went out: the app's own answer is dropped
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        await self.app(scope, counted_receive, guarded_send)
