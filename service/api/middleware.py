"""Pure ASGI middleware: request-body size limit (checked while streaming), request metrics, the heap
handed back after requests that grew the server, and HTTP hygiene (``OPTIONS``/``Allow``, ``nosniff``)."""

from __future__ import annotations

import time
from typing import Any

from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.errors import BodyTooLarge, problem_response
from service.api.metrics import Metrics
from service.runtime.heap import heap_trimmer


class BodyLimitMiddleware:
    """Refuse bodies over ``max_bytes``: by ``Content-Length`` before reading, else while the chunks arrive.

    A route that is mid-way through reading the body gets :class:`BodyTooLarge` from ``receive()``; nothing
    beyond ``max_bytes`` is ever buffered.
    """

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    def _error(self) -> BodyTooLarge:
        return BodyTooLarge(self.max_bytes)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for key, value in scope.get("headers", []):
            if key == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = -1
                if declared > self.max_bytes:
                    await self._reply(scope, receive, send, self._error())
                    return
        seen = 0
        started = False

        async def limited_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise self._error()
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except BodyTooLarge as exc:
            if started:
                raise
            await self._reply(scope, receive, send, exc)

    @staticmethod
    async def _reply(scope: Scope, receive: Receive, send: Send, exc: BodyTooLarge) -> None:
        body = exc.problem()
        response = problem_response(body, {"Connection": "close"}, scope.get("path"))
        await response(scope, receive, send)


class HeapTrimMiddleware:
    """After each HTTP request, ``malloc_trim`` once the server has grown by ``heap.TRIM_GROWTH_MB`` since the
    last time (:mod:`service.runtime.heap`): a large upload's buffers do not stay resident."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app
        self.trim = heap_trimmer()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        try:
            await self.app(scope, receive, send)
        finally:
            if scope["type"] == "http":
                self.trim()


class MetricsMiddleware:
    """Count requests and observe latency per route template (never per raw path: ids stay out of labels)."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = 500

        async def send_wrapper(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route = _route_template(scope)
            method = scope.get("method", "GET")
            self.metrics.requests.labels(method, route, str(status)).inc()
            self.metrics.latency.labels(method, route).observe(time.perf_counter() - start)


def _route_template(scope: dict[str, Any] | Scope) -> str:
    route = scope.get("route")
    path = getattr(route, "path", None)
    return path if isinstance(path, str) else "unmatched"


class HttpHygieneMiddleware:
    """What HTTP itself asks of every route, in one pass:

    * ``OPTIONS`` on a path some route serves is a ``204`` with ``Allow`` listing every method the path
      takes (a CORS preflight is answered before this, by the CORS middleware, when CORS is on);
    * a ``405`` carries the same ``Allow`` (Starlette's names only the methods of the first route that
      matched the path: ``Allow: POST`` on ``/v1/rigs``, though ``GET`` works);
    * every answer carries ``X-Content-Type-Options: nosniff``.

    (Paths with a trailing slash are no redirect, whose ``Location`` Starlette built from the request's
    ``Host``, but a 404 naming the path without it: ``redirect_slashes`` is off, ``service.main``.)
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope["path"]
        if scope["method"] == "OPTIONS":
            allowed = _allowed_methods(scope, path)
            if allowed:
                await _answer(send, 204, [(b"allow", allowed)])
                return

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                if message["status"] == 405:
                    headers = [(k, v) for k, v in headers if k.lower() != b"allow"]
                    headers.append((b"allow", _allowed_methods(scope, path)))
                if not any(k.lower() == b"x-content-type-options" for k, _ in headers):
                    headers.append((b"x-content-type-options", b"nosniff"))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_wrapper)


#: the methods ``Allow`` is computed over (HEAD follows GET, OPTIONS is always allowed)
_METHODS = ("GET", "POST", "PUT", "PATCH", "DELETE")


def _allowed_methods(scope: Scope, path: str) -> bytes:
    """``Allow`` for ``path``: every method some route of the app takes there (asked of the routes as the
    router asks them, ``route.matches``), plus HEAD (with GET) and OPTIONS; empty when no route has this
    path."""
    routes = getattr(scope.get("app"), "routes", ())
    methods = {
        method
        for method in _METHODS
        if any(route.matches({**scope, "path": path, "method": method})[0] == Match.FULL for route in routes)
    }
    if not methods:
        return b""
    if "GET" in methods:
        methods.add("HEAD")
    methods.add("OPTIONS")
    return ", ".join(sorted(methods)).encode()


async def _answer(send: Send, status: int, headers: list[tuple[bytes, bytes]]) -> None:
    headers = [*headers, (b"content-length", b"0"), (b"x-content-type-options", b"nosniff")]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": b""})
