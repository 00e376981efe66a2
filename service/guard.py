"""The service's edge, ahead of FastAPI: the API key before anything is read, and a body limit
that counts the bytes actually received (chunked bodies included), never buffering past it."""

from __future__ import annotations

import hmac
import json

__all__ = ["Guard"]

OPEN_PATHS = ("/health", "/", "/ui")
#: The dashboard's static files hold no data: they load without the key (the page asks for it).
OPEN_PREFIXES = ("/ui/",)


class Guard:
    """ASGI middleware.

    Args:
        app: The application behind it.
        api_key: If set, every request but ``OPEN_PATHS`` needs it in ``X-API-Key``.
        max_body: Largest body, in bytes, announced or sent.
    """

    def __init__(self, app, api_key: str | None, max_body: int) -> None:
        self.app, self.max_body = app, max_body
        self.key = api_key.encode() if api_key else None

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope["headers"])
        path = scope["path"]
        if self.key is not None and path not in OPEN_PATHS and not path.startswith(OPEN_PREFIXES):
            given = headers.get(b"x-api-key", b"")
            if not hmac.compare_digest(given, self.key):
                await _reply(send, 401, "missing or wrong X-API-Key", [(b"www-authenticate", b"X-API-Key")])
                return
        length = headers.get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_body):
            await _reply(send, 413, f"body larger than {self.max_body} bytes")
            return
        body, more = bytearray(), True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body += message.get("body", b"")
            if len(body) > self.max_body:
                await _reply(send, 413, f"body larger than {self.max_body} bytes")
                return
            more = message.get("more_body", False)
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": bytes(body), "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


async def _reply(send, status: int, detail: str, headers: list | None = None) -> None:
    payload = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(payload)).encode()),
                            *(headers or [])]})
    await send({"type": "http.response.body", "body": payload})
