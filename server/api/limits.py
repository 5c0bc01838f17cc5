"""A pure ASGI middleware refusing request bodies over the configured size with 413.

A declared ``Content-Length`` over the cap is refused before anything is read. A body without one (``Transfer-
Encoding: chunked``) is counted while it streams in: the message that crosses the cap is not handed on, the
application sees the body end there (an exception in its ``receive``), and whatever it answers to that (FastAPI
turns a failed body read into a 400) is replaced by the 413. So no more than the cap plus one chunk is ever read.
"""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Message, Receive, Scope, Send


class BodyTooLarge(Exception):
    pass


class BodySizeLimit:
    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def _refuse(self, send: Send) -> None:
        mib = self.max_bytes / (1024 * 1024)
        payload = json.dumps(
            {
                "detail": f"body: request larger than the {mib:g} MiB limit (TEXTPNP_MAX_UPLOAD_MB)",
                "errors": [{"field": "body", "message": f"larger than {mib:g} MiB"}],
            }
        ).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [(b"content-type", b"application/json")],
            }
        )
        await send({"type": "http.response.body", "body": payload})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", []):
            if name == b"content-length" and value.isdigit() and int(value) > self.max_bytes:
                await self._refuse(send)
                return
        received = 0
        started = False
        too_large = False

        async def counting_receive() -> Message:
            nonlocal received, too_large
            if too_large:
                raise BodyTooLarge
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    too_large = True
                    raise BodyTooLarge
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if too_large:
                # the application's answer to a body cut short; the 413 is sent instead, once
                if not started and message["type"] == "http.response.start":
                    started = True
                    await self._refuse(send)
                return
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counting_receive, tracking_send)
        except BodyTooLarge:
            if not started:
                started = True
                await self._refuse(send)


class PointBudget:
    """Refuse a single-label write (``POST /api/v1/labels``, ``PATCH /api/v1/labels/{id}``) whose body holds more
    points than one label may have, before the JSON is parsed: parsing a 100,000-point polygon (100,000 Python
    lists) costs tens of milliseconds of the GIL that every other request shares, counting its brackets does not.

    Such a body has one ``[`` for the polygon, one per part and one per point, and no other lists or free text, so
    more than ``1 + max_parts + max_vertices`` of them means too many parts or too many points either way. The
    precise check (naming the part) still runs on everything that passes. The body is already capped by
    :class:`BodySizeLimit` outside this middleware, so holding it whole here is bounded.
    """

    def __init__(self, app: ASGIApp, max_vertices: int, max_parts: int, prefix: str, max_request_vertices: int) -> None:
        self.app = app
        self.max_vertices = max_vertices
        self.max_brackets = 1 + max_parts + max_vertices
        self.max_request_vertices = max_request_vertices
        self.path = f"{prefix}/labels"
        self.views = f"{prefix}/views/"

    def _budget(self, scope: Scope) -> tuple[int, str, str] | None:
        """(most ``[`` the body may hold, the refused field, the message) for a label write, None for anything else.

        A save of a view's labels (``PUT`` / ``PATCH /views/{id}/labels``) holds one ``[`` per point plus one or two
        per label and a few for its lists: it is held to ``max_request_vertices`` of them in all, so that one request
        cannot keep the server busy for seconds however its points are spread over labels."""
        path: str = scope.get("path", "")
        method = scope["method"]
        one = f"has more than {self.max_vertices} vertices; a label may have at most {self.max_vertices}"
        if method == "POST" and path == self.path:
            return self.max_brackets, "polygon", one
        rest = path.removeprefix(self.path + "/")
        if method == "PATCH" and rest != path and rest.isdigit():
            return self.max_brackets, "polygon", one
        view = path.removeprefix(self.views).removesuffix("/labels")
        if method in ("PUT", "PATCH") and path.startswith(self.views) and path.endswith("/labels") and view.isdigit():
            many = self.max_request_vertices
            return (
                many,
                "labels",
                (
                    f"holds more than {many:,} vertices in all; one save of a view's labels may hold at most {many:,} "
                    "(TEXTPNP_MAX_REQUEST_VERTICES): save in parts"
                ),
            )
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        budget = self._budget(scope) if scope["type"] == "http" else None
        if budget is None:
            await self.app(scope, receive, send)
            return
        max_brackets, field, message_text = budget
        chunks: list[bytes] = []
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                await self.app(scope, receive, send)
                return
            chunks.append(message.get("body", b""))
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        if body.count(b"[") > max_brackets:
            payload = json.dumps(
                {"detail": f"{field}: {message_text}", "errors": [{"field": field, "message": message_text}]}
            ).encode()
            headers = [(b"content-type", b"application/json"), (b"content-length", str(len(payload)).encode())]
            await send({"type": "http.response.start", "status": 422, "headers": headers})
            await send({"type": "http.response.body", "body": payload})
            return
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)
