"""uvicorn's HTTP/1.1 protocol with one change: a request its parser refuses (a header value holding a byte
HTTP does not allow, such as 0x7f in an ``Idempotency-Key``, or a malformed request line) is answered with a
problem+json 400 like every other error, instead of uvicorn's plain-text "Invalid HTTP request received."
(``s2h serve`` passes :func:`protocol_class` to uvicorn)."""

from __future__ import annotations

import asyncio

import orjson

from service.core.errors import PROBLEM_JSON, TYPE_PREFIX

_BODY = orjson.dumps(
    {
        "type": TYPE_PREFIX + "bad-request",
        "title": "Bad request",
        "status": 400,
        "detail": "the request is not valid HTTP/1.1: a header holds a byte HTTP does not allow (a control "
        "character such as 0x00-0x1f or 0x7f) or the request line is malformed",
    }
)
_HEADERS = [
    (b"content-type", PROBLEM_JSON.encode()),
    (b"content-length", str(len(_BODY)).encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"connection", b"close"),
]


def _response(default_headers: list[tuple[bytes, bytes]]) -> bytes:
    lines = [b"HTTP/1.1 400 Bad Request\r\n"]
    lines += [name + b": " + value + b"\r\n" for name, value in [*default_headers, *_HEADERS]]
    return b"".join([*lines, b"\r\n", _BODY])


def protocol_class() -> type[asyncio.Protocol]:
    """The httptools protocol when httptools is installed (uvicorn's own choice), else the h11 one, each
    answering a request it cannot parse with a problem."""
    try:
        from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol
    except ImportError:  # pragma: no cover - httptools is in the lock
        from uvicorn.protocols.http.h11_impl import H11Protocol

        class ProblemH11Protocol(H11Protocol):
            def send_400_response(self, msg: str) -> None:
                self.transport.write(_response(list(self.server_state.default_headers)))
                self.transport.close()

        return ProblemH11Protocol

    class ProblemHttpToolsProtocol(HttpToolsProtocol):
        def send_400_response(self, msg: str) -> None:
            self.transport.write(_response(list(self.server_state.default_headers)))
            self.transport.close()

    return ProblemHttpToolsProtocol
