"""Cross-site request forgery: a state change that a browser's session cookie authorises must come from a page of
this server. SameSite=Lax alone lets a page on another port of the same host (same site, other origin) post with
the cookie. So every unsafe request that carries the session cookie, and every login, must name this origin in
``Origin`` (or, where a browser leaves it out, ``Referer``); a login from another origin is refused too (login
forgery), one naming no origin (a script) is not. API tokens (``Authorization: Bearer``) are exempt, since no
other page can make a browser send them."""

from __future__ import annotations

import json
from urllib.parse import urlsplit

from starlette.types import ASGIApp, Receive, Scope, Send

SAFE_METHODS = frozenset({b"GET", b"HEAD", b"OPTIONS"})
LOGIN_PATHS = frozenset({"/login", "/api/v1/auth/login"})


def _origin_of(url: str) -> str | None:
    parts = urlsplit(url)
    if not parts.scheme or not parts.netloc:
        return None
    return f"{parts.scheme}://{parts.netloc}".lower()


class OriginCheck:
    def __init__(self, app: ASGIApp, session_cookie: str) -> None:
        self.app = app
        self.cookie = session_cookie.encode()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"].encode() in SAFE_METHODS:
            await self.app(scope, receive, send)
            return
        headers = {name.lower(): value for name, value in scope.get("headers", [])}
        cookies = headers.get(b"cookie", b"")
        by_cookie = self.cookie + b"=" in cookies and b"authorization" not in headers
        if not by_cookie and scope["path"] not in LOGIN_PATHS:
            await self.app(scope, receive, send)
            return
        host = headers.get(b"host", b"").decode("latin-1").lower()
        own = {f"{scheme}://{host}" for scheme in ("http", "https")}
        claimed = headers.get(b"origin") or headers.get(b"referer")
        origin = _origin_of(claimed.decode("latin-1")) if claimed and claimed != b"null" else None
        login = scope["path"] in LOGIN_PATHS  # a login's cookie authorises nothing: only a foreign page is refused
        # ... and "Origin: null" is a foreign page too (a sandboxed frame, a data: page, a cross-origin redirect)
        if origin in own or (login and claimed is None):
            await self.app(scope, receive, send)
            return
        reason = (
            f"comes from {origin}"
            if origin
            else "comes from an opaque origin (Origin: null)"
            if claimed == b"null"
            else "names no Origin"
        )
        body = json.dumps(
            {
                "detail": f"origin: a request made with this site's login cookie {reason}, not from this server's "
                "pages; scripts send an API token (Authorization: Bearer) instead",
                "errors": [{"field": "origin", "message": f"must be this server ({host})"}],
            }
        ).encode()
        await send({"type": "http.response.start", "status": 403, "headers": [(b"content-type", b"application/json")]})
        await send({"type": "http.response.body", "body": body})
