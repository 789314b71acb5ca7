"""``/v1/stream``: the live WebSocket stream (docs/api.md, "Live stream"): the key, the first message, then
frames in and answers out, until either side closes. Parsing here, the stream itself in
:mod:`service.app.stream`."""

from __future__ import annotations

import asyncio
import contextlib

import orjson
from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from service.api.deps import OPEN_TENANT, tenant_of_key
from service.api.stream_messages import (
    IDLE,
    TOO_BIG,
    UNSUPPORTED,
    UpgradeRequired,
    close_code,
    parse_frame,
    parse_start,
)
from service.app import stream as app_stream
from service.core.errors import Unauthorized, problem_of
from service.settings import Settings

router = APIRouter()

#: the longest close reason a WebSocket close frame carries, in UTF-8 bytes
REASON_BYTES = 123


class Closing(Exception):
    """End the stream with ``code`` and ``reason``."""

    def __init__(self, code: int, reason: str) -> None:
        super().__init__(reason)
        self.code, self.reason = code, reason


def close_reason(detail: str) -> str:
    """``detail`` cut to :data:`REASON_BYTES` UTF-8 bytes (ending in "…" where cut)."""
    data = detail.encode()
    if len(data) <= REASON_BYTES:
        return detail
    return data[: REASON_BYTES - 3].decode(errors="ignore") + "…"


async def _receive(ws: WebSocket, settings: Settings) -> str:
    """The next text message; :class:`Closing` when idle too long, binary or too big;
    :class:`WebSocketDisconnect` when the client left."""
    try:
        message = await asyncio.wait_for(ws.receive(), settings.stream_idle_s)
    except TimeoutError:
        raise Closing(
            IDLE, f"no message for {settings.stream_idle_s:g} s (S2H_STREAM_IDLE_S): the stream is closed"
        ) from None
    if message["type"] == "websocket.disconnect":
        raise WebSocketDisconnect(message.get("code", 1000))
    text = message.get("text")
    if text is None:
        raise Closing(UNSUPPORTED, "send text messages (JSON), not binary ones")
    if len(text) > settings.stream_max_message_bytes:
        raise Closing(
            TOO_BIG, f"a message is over {settings.stream_max_message_kb:g} KiB (S2H_STREAM_MAX_MESSAGE_KB)"
        )
    return str(text)


def _header_tenant(ws: WebSocket) -> str | None:
    """The tenant of the upgrade's bearer key; None without one (open mode: everyone's)."""
    keys = ws.app.state.api_keys
    if not keys:
        return OPEN_TENANT
    header = ws.headers.get("authorization")
    if header is None:
        return None
    scheme, _, token = header.partition(" ")
    if scheme.lower() != "bearer" or not token.strip():
        raise Unauthorized("the Authorization header must be 'Bearer <key>'")
    return tenant_of_key(keys, token)


def _message_tenant(ws: WebSocket, api_key: str | None) -> str:
    if not api_key:
        raise Unauthorized(
            "this server needs an API key: send 'Authorization: Bearer <key>' on the upgrade, or "
            '"api_key" in the first message'
        )
    return tenant_of_key(ws.app.state.api_keys, api_key)


async def _frames_in(ws: WebSocket, stream: app_stream.Stream, settings: Settings) -> None:
    while True:
        seq, frame = parse_frame(await _receive(ws, settings))
        await stream.push(seq, frame)


async def _answers_out(ws: WebSocket, stream: app_stream.Stream) -> None:
    async for answer in stream.answers():
        await ws.send_text(answer.decode())


@router.websocket("/v1/stream")
async def stream(ws: WebSocket) -> None:
    """Retarget a live hand: the first message opens the stream, then one answer per frame, in order."""
    state = ws.app.state
    settings: Settings = state.settings
    await ws.accept()
    try:
        header_tenant = _header_tenant(ws)
        start = parse_start(await _receive(ws, settings))
        tenant = header_tenant or _message_tenant(ws, start.api_key)
        state.request_rate.hit(tenant)  # S2H_TENANT_REQUESTS_PER_MINUTE counts a stream as one request
        with state.streams.hold(tenant):
            live, ready = await app_stream.open_stream(
                state.store, state.pool, settings, tenant, start.request()
            )
            await ws.send_text(orjson.dumps(ready).decode())
            try:
                async with asyncio.TaskGroup() as group:
                    group.create_task(_frames_in(ws, live, settings))
                    group.create_task(_answers_out(ws, live))
            finally:
                await live.close()
    except* WebSocketDisconnect:
        pass  # the client left
    except* Closing as group:
        closing = group.exceptions[0]
        assert isinstance(closing, Closing)
        await _close(ws, closing.code, closing.reason)
    except* Exception as group:
        await _close_with_problem(ws, group.exceptions[0])


@router.get("/v1/stream", include_in_schema=False)
async def not_a_websocket() -> None:
    """A plain GET: the 426 that says how to connect."""
    raise UpgradeRequired()


async def _close_with_problem(ws: WebSocket, exc: BaseException) -> None:
    """Send the problem (``{"type": "error", ...}``), then close with its code and detail."""
    problem = problem_of(exc)
    status = int(problem.get("status", 500))
    with contextlib.suppress(Exception):
        await ws.send_text(orjson.dumps({**problem, "type": "error", "problem": problem["type"]}).decode())
    await _close(ws, close_code(status), str(problem.get("detail", problem.get("title", ""))))


async def _close(ws: WebSocket, code: int, reason: str) -> None:
    with contextlib.suppress(Exception):  # the client may be gone already
        await ws.close(code, close_reason(reason))
