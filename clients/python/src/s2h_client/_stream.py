"""Live streams (``/v1/stream``, a WebSocket): :class:`Stream` (sync) and :class:`AsyncStream`.

Needs the ``websockets`` package (``pip install 's2h-client[stream]'``). One answer per frame, in order:
``rotations`` (target node → ``[x, y, z, w]``), ``translations`` for flat hands, ``scores`` every
``score_every`` frames; a frame the service could not keep up with comes back ``dropped``; one it could
not retarget carries ``error`` (the problem). A stream the service refuses or closes raises the typed
:class:`~s2h_client.S2HError` of its problem (:class:`StreamClosed` when it gave none).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import httpx

from s2h_client._errors import _BY_STATUS, BadRequest, S2HError, ServerError, Unauthorized

Vec3 = Sequence[float]


class StreamClosed(S2HError):
    """The stream was closed by the service (``code``, ``reason``) without a problem message."""

    def __init__(self, code: int | None, reason: str) -> None:
        super().__init__(status=0, title="Stream closed", detail=f"close code {code}: {reason or '(none)'}")
        self.code = code
        self.reason = reason


@dataclass(frozen=True)
class StreamAnswer:
    """The answer to one frame: ``seq``; ``rotations`` {target node: [x, y, z, w]} (glTF node-local),
    ``translations`` {node: [x, y, z]} (flat hands), ``scores`` {target side: {score: value}} (every
    ``score_every`` frames); or ``dropped`` (with ``reason``: ``behind`` or ``busy``); or ``error``."""

    seq: int
    rotations: dict[str, list[float]] = field(default_factory=dict)
    translations: dict[str, list[float]] = field(default_factory=dict)
    scores: dict[str, dict[str, float]] | None = None
    dropped: bool = False
    reason: str | None = None
    error: dict[str, Any] | None = None

    @classmethod
    def of(cls, data: Mapping[str, Any]) -> StreamAnswer:
        return cls(
            seq=int(data["seq"]),
            rotations=data.get("rotations") or {},
            translations=data.get("translations") or {},
            scores=data.get("scores"),
            dropped=bool(data.get("dropped", False)),
            reason=data.get("reason"),
            error=data.get("error"),
        )


def stream_url(base_url: str | httpx.URL) -> str:
    """``ws(s)://host/v1/stream`` for an ``http(s)://host`` base URL."""
    url = httpx.URL(str(base_url))
    scheme = {"http": "ws", "https": "wss"}.get(url.scheme, url.scheme)
    return str(url.copy_with(scheme=scheme, path=url.path.rstrip("/") + "/v1/stream"))


def start_message(
    target: str,
    *,
    source_rig: str | None,
    landmarks: tuple[str, str] | Mapping[str, str] | None,
    fps: float,
    options: Mapping[str, Any],
) -> dict[str, Any]:
    """The first message: ``{"target_rig", "source", "fps", ...options}``."""
    if (source_rig is None) == (landmarks is None):
        raise ValueError("pass exactly one of source_rig= and landmarks= (layout, side)")
    if landmarks is not None:
        if isinstance(landmarks, Mapping):
            spec = dict(landmarks)
        else:
            spec = {"layout": landmarks[0], "side": landmarks[1]}
        source: dict[str, Any] = {"landmarks": spec}
    else:
        source = {"rig": source_rig}
    return {
        "target_rig": target,
        "source": source,
        "fps": fps,
        **{k: v for k, v in options.items() if v is not None},
    }


def frame_message(
    seq: int, rotations: Mapping[str, Sequence[float]] | None, positions: Sequence[Vec3] | None
) -> str:
    if (rotations is None) == (positions is None):
        raise ValueError("send exactly one of rotations= ({node: [x, y, z, w]}) and positions= ([[x, y, z]])")
    if rotations is not None:
        return json.dumps({"seq": seq, "rotations": {k: [float(c) for c in q] for k, q in rotations.items()}})
    assert positions is not None
    return json.dumps({"seq": seq, "positions": [[float(c) for c in p] for p in positions]})


def problem_error(problem: Mapping[str, Any]) -> S2HError:
    """The typed error of a problem the stream sent (``{"type": "error", "status", "title", "detail"}``)."""
    status = int(problem.get("status", 500))
    cls = _BY_STATUS.get(status) or (ServerError if status >= 500 else BadRequest)
    kwargs: dict[str, Any] = {
        "status": status,
        "title": str(problem.get("title", "Stream error")),
        "detail": str(problem.get("detail", "")),
        "type": str(problem.get("problem", "about:blank")),
        "problem": dict(problem),
    }
    if status == 503:
        return _BY_STATUS[503](retry_after=None, **kwargs)  # type: ignore[call-arg]
    return cls(**kwargs)


def parse_message(text: str | bytes) -> dict[str, Any]:
    """A message of the service; raises the problem of an ``error`` message."""
    data: dict[str, Any] = json.loads(text)
    if data.get("type") == "error":
        raise problem_error(data)
    return data


def _closed(exc: Exception) -> S2HError:
    """The error of a stream closed without a problem message: :class:`Unauthorized` for 1008 (a missing or
    bad key), else :class:`StreamClosed` with the close code and reason."""
    close = getattr(exc, "rcvd", None)
    code, reason = getattr(close, "code", None), str(getattr(close, "reason", ""))
    if code == 1008:
        return Unauthorized(status=401, title="Unauthorized", detail=reason)
    return StreamClosed(code, reason)


class _Opened:
    """What both kinds of stream hold: the socket, the ``ready`` message, the next frame's seq."""

    def __init__(self, ws: Any, ready: dict[str, Any]) -> None:
        self._ws = ws
        self.ready = ready
        self.target_nodes: list[str] = list(ready.get("target_nodes", []))
        self._seq = 0

    def _message(
        self,
        rotations: Mapping[str, Sequence[float]] | None,
        positions: Sequence[Vec3] | None,
        seq: int | None,
    ) -> tuple[int, str]:
        """The seq of the frame to send (``seq``, else the one after the last) and its message."""
        seq = self._seq if seq is None else seq
        self._seq = seq + 1
        return seq, frame_message(seq, rotations, positions)


class Stream(_Opened):
    """An open stream (sync). ``send`` a frame, ``recv`` its answer (or ``frame`` = both); iterate for the
    answers as they come; ``target_nodes`` names the nodes every answer rotates."""

    def send(
        self,
        rotations: Mapping[str, Sequence[float]] | None = None,
        *,
        positions: Sequence[Vec3] | None = None,
        seq: int | None = None,
    ) -> int:
        """Send one frame (source node rotations ``[x, y, z, w]``, or landmark ``positions``); its seq."""
        seq, message = self._message(rotations, positions, seq)
        self._ws.send(message)
        return seq

    def recv(self, timeout: float | None = None) -> StreamAnswer:
        """The next answer (raises the stream's problem, or :class:`StreamClosed`)."""
        from websockets.exceptions import ConnectionClosed

        try:
            return StreamAnswer.of(parse_message(self._ws.recv(timeout)))
        except ConnectionClosed as exc:
            raise _closed(exc) from None

    def frame(
        self,
        rotations: Mapping[str, Sequence[float]] | None = None,
        *,
        positions: Sequence[Vec3] | None = None,
    ) -> StreamAnswer:
        """Send one frame and wait for its answer."""
        self.send(rotations, positions=positions)
        return self.recv()

    def __iter__(self) -> Iterator[StreamAnswer]:
        from websockets.exceptions import ConnectionClosedOK

        while True:
            try:
                yield self.recv()
            except StreamClosed as exc:
                if exc.code in (1000, None) or isinstance(exc.__cause__, ConnectionClosedOK):
                    return
                raise

    def close(self) -> None:
        self._ws.close()

    def __enter__(self) -> Stream:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class AsyncStream(_Opened):
    """An open stream (async twin of :class:`Stream`; ``async for answer in stream``)."""

    async def send(
        self,
        rotations: Mapping[str, Sequence[float]] | None = None,
        *,
        positions: Sequence[Vec3] | None = None,
        seq: int | None = None,
    ) -> int:
        seq, message = self._message(rotations, positions, seq)
        await self._ws.send(message)
        return seq

    async def recv(self) -> StreamAnswer:
        from websockets.exceptions import ConnectionClosed

        try:
            return StreamAnswer.of(parse_message(await self._ws.recv()))
        except ConnectionClosed as exc:
            raise _closed(exc) from None

    async def frame(
        self,
        rotations: Mapping[str, Sequence[float]] | None = None,
        *,
        positions: Sequence[Vec3] | None = None,
    ) -> StreamAnswer:
        await self.send(rotations, positions=positions)
        return await self.recv()

    async def __aiter__(self) -> AsyncIterator[StreamAnswer]:
        while True:
            try:
                yield await self.recv()
            except StreamClosed as exc:
                if exc.code in (1000, None):
                    return
                raise

    async def aclose(self) -> None:
        await self._ws.close()

    async def __aenter__(self) -> AsyncStream:
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.aclose()


def open_sync(url: str, headers: Mapping[str, str], start: Mapping[str, Any], open_timeout: float) -> Stream:
    """Connect, send the first message, wait for ``ready``."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    ws = connect(url, additional_headers=dict(headers), open_timeout=open_timeout)
    try:
        try:
            ws.send(json.dumps(start))
        except ConnectionClosed:
            pass  # refused on the upgrade's key: its problem message is read below
        ready = parse_message(ws.recv(open_timeout))
    except ConnectionClosed as exc:
        raise _closed(exc) from None
    except BaseException:
        ws.close()
        raise
    return Stream(ws, ready)


async def open_async(
    url: str, headers: Mapping[str, str], start: Mapping[str, Any], open_timeout: float
) -> AsyncStream:
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    ws = await connect(url, additional_headers=dict(headers), open_timeout=open_timeout)
    try:
        try:
            await ws.send(json.dumps(start))
        except ConnectionClosed:
            pass  # refused on the upgrade's key: its problem message is read below
        ready = parse_message(await asyncio.wait_for(ws.recv(), open_timeout))
    except ConnectionClosed as exc:
        raise _closed(exc) from None
    except BaseException:
        await ws.close()
        raise
    return AsyncStream(ws, ready)
