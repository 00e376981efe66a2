"""The service's edge, ahead of FastAPI: the Host, the API key before anything is read, and a body
that is JSON, arrives in time and stays under the limit (counted as received, chunked bodies
included, never buffered past it).

- A Host header that names none of the service's names is a 400: a page that a rebound DNS
  name points at this port cannot reach a keyless service.
- A body must say ``Content-Type: application/json``, else 415: a browser sends a
  cross-site request without asking (no CORS preflight) only as text, a form or a file.
- A body must arrive within ``body_timeout_s``, else 408: a client that trickles a byte
  every few seconds does not hold its buffer for ever.
- A body that is not UTF-8, not JSON, nested more deeply than Python's parser goes, or
  holds a lone surrogate (``"\\ud800"``) is a 400, on every route (docs/api.md).
"""

from __future__ import annotations

import asyncio
import hmac
import json

__all__ = ["Guard", "host_name"]

OPEN_PATHS = ("/health", "/", "/ui")
#: The dashboard's static files hold no data: they load without the key (the page asks for it).
OPEN_PREFIXES = ("/ui/",)
_BODY_METHODS = (b"POST", b"PUT", b"PATCH")


def host_name(header: str) -> str:
    """The name of a Host header, without its port (``[::1]:8000`` → ``::1``)."""
    header = header.strip().lower()
    if header.startswith("["):
        return header[1:].split("]", 1)[0]
    return header.rsplit(":", 1)[0] if header.count(":") == 1 else header


class Guard:
    """ASGI middleware.

    Args:
        app: The application behind it.
        api_key: If set, every request but ``OPEN_PATHS`` needs it in ``X-API-Key``.
        max_body: Largest body, in bytes, announced or sent.
        allowed_hosts: Host names the service answers to (``None``: any).
        body_timeout_s: Longest a body may take to arrive.
    """

    def __init__(self, app, api_key: str | None, max_body: int, allowed_hosts: frozenset[str] | None = None,
                 body_timeout_s: float = 30.0) -> None:
        self.app, self.max_body, self.allowed_hosts, self.body_timeout_s = app, max_body, allowed_hosts, body_timeout_s
        self.key = api_key.encode() if api_key else None

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope["headers"])
        path = scope["path"]
        host = headers.get(b"host", b"").decode("latin-1")
        if self.allowed_hosts is not None and host_name(host) not in self.allowed_hosts:
            await _reply(send, 400, f"Host {host[:100]!r} is not a name of this service (VIAPOINT_ALLOWED_HOSTS)")
            return
        if self.key is not None and path not in OPEN_PATHS and not path.startswith(OPEN_PREFIXES):
            given = headers.get(b"x-api-key", b"")
            if not hmac.compare_digest(given, self.key):
                await _reply(send, 401, "missing or wrong X-API-Key", [(b"www-authenticate", b"X-API-Key")])
                return
        length = headers.get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_body):
            await _reply(send, 413, f"body larger than {self.max_body} bytes")
            return
        try:
            async with asyncio.timeout(self.body_timeout_s):
                body = await self._body(receive, send)
        except TimeoutError:
            await _reply(send, 408, f"the body did not arrive within {self.body_timeout_s:g} s")
            return
        if body is None:
            return
        if body and scope["method"].encode() in _BODY_METHODS:
            refusal = _json_refusal(headers.get(b"content-type", b""), bytes(body))
            if refusal is not None:
                await _reply(send, *refusal)
                return
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": bytes(body), "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _body(self, receive, send) -> bytearray | None:
        """The whole body, or None when the client left or it grew past the limit (answered)."""
        body, more = bytearray(), True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            body += message.get("body", b"")
            if len(body) > self.max_body:
                await _reply(send, 413, f"body larger than {self.max_body} bytes")
                return None
            more = message.get("more_body", False)
        return body


def _json_refusal(content_type: bytes, body: bytes) -> tuple[int, str] | None:
    """(status, reason) for a body this service does not read, or None."""
    media = content_type.split(b";", 1)[0].strip().lower()
    if media != b"application/json" and not media.endswith(b"+json"):
        return 415, "the body must be JSON, sent as Content-Type: application/json"
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as error:
        return 400, f"the body is not UTF-8 (byte {error.start})"
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        return 400, f"the body is not valid JSON: {error.msg} at character {error.pos}"
    except RecursionError:
        return 400, "the body is nested too deeply"
    if _has_lone_surrogate(data):
        return 400, "the body holds a lone UTF-16 surrogate (\\ud800-\\udfff), which is not text"
    return None


def _has_lone_surrogate(data) -> bool:
    pending = [data]
    while pending:
        value = pending.pop()
        if isinstance(value, dict):
            pending.extend(value.keys())
            pending.extend(value.values())
        elif isinstance(value, list):
            pending.extend(value)
        elif isinstance(value, str):
            try:
                value.encode("utf-8")
            except UnicodeEncodeError:
                return True
    return False


async def _reply(send, status: int, detail: str, headers: list | None = None) -> None:
    payload = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(payload)).encode()),
                            *(headers or [])]})
    await send({"type": "http.response.body", "body": payload})
