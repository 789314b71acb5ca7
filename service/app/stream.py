"""Use case: a live stream (``/v1/stream``): open it (the rigs, the hands, the mode checked in a worker),
then answer its frames one by one, in order, each a task through the pool's admission like any request.

Backpressure: a stream has at most one frame in a worker; the frames that arrive meanwhile wait, at most
``S2H_STREAM_MAX_BEHIND`` of them: beyond, the oldest waiting frame is answered ``{"seq", "dropped": true,
"reason": "behind"}``, so a slow worker costs frames, never latency that grows. A frame the pool refuses
(full, or the tenant over its share: the HTTP API keeps its place) is answered dropped with ``"reason":
"busy"``; one the worker cannot retarget gets ``{"seq", "error": problem}``. Every frame gets exactly one
answer, in the order the frames came.
"""

from __future__ import annotations

import asyncio
import secrets
import threading
from collections import deque
from collections.abc import AsyncIterator, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import orjson

from service.app.retarget import get_rig, shared_record
from service.core.errors import Overloaded, QuotaExceeded, problem_of
from service.retarget.live import LiveState
from service.runtime.pool import WorkerPool
from service.runtime.shared import Shared
from service.settings import Settings
from service.store import RigRow, Store
from service.tasks.retarget import RigRef
from service.tasks.stream import StreamSpec

#: answers a stream holds for a client that does not read them before it stops reading the client's frames
ANSWERS_HELD = 256


@dataclass(frozen=True)
class StreamRequest:
    """A stream's first message, validated by the API: the target rig, the source (``source_rig`` or
    ``landmarks`` = (layout, side)), the clip options, and ``score_every`` (0: no scores)."""

    target_rig: str
    fps: float
    source_rig: str | None = None
    landmarks: tuple[str, str] | None = None
    mode: str = "asrn"
    hands: dict[str, str] | None = None
    anatomical_clamp: bool = True
    keep_contacts: bool = True
    semantic_refinement: bool = True
    score_every: int = 0


class OpenStreams:
    """The open streams per tenant, at most ``limit`` each (thread-safe)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self._open: dict[str, int] = {}
        self._lock = threading.Lock()

    @contextmanager
    def hold(self, tenant: str) -> Iterator[None]:
        """One open stream of ``tenant`` for the block, or :class:`QuotaExceeded` (``quota: "streams"``)."""
        with self._lock:
            if self._open.get(tenant, 0) >= self.limit:
                raise QuotaExceeded(
                    f"this tenant already has {self.limit} open streams (S2H_STREAM_MAX_PER_TENANT); close "
                    "one first",
                    quota="streams",
                    limit=self.limit,
                )
            self._open[tenant] = self._open.get(tenant, 0) + 1
        try:
            yield
        finally:
            with self._lock:
                self._open[tenant] -= 1


def _answer(**fields: Any) -> bytes:
    return orjson.dumps(fields)


class Stream:
    """An open stream: :meth:`push` each frame, read the answers from :meth:`answers`, :meth:`close` at the
    end. Frames are ``{"rotations": {node: [x, y, z, w]}}`` or ``{"positions": [[x, y, z], ...]}``."""

    def __init__(
        self,
        pool: WorkerPool,
        settings: Settings,
        tenant: str,
        spec: StreamSpec,
        records: tuple[Shared, Shared | None],
        score_every: int,
    ) -> None:
        self._pool, self._tenant, self._spec, self._records = pool, tenant, spec, records
        self._timeout_s = settings.request_timeout_s
        self._max_behind = settings.stream_max_behind
        self._score_every = score_every
        self._received = 0
        self._live: LiveState | None = None  # the causal decode's state after the last frame answered
        self._order: asyncio.Queue[asyncio.Future[bytes]] = asyncio.Queue(ANSWERS_HELD)
        self._waiting: deque[tuple[int, dict[str, Any], bool, asyncio.Future[bytes]]] = deque()
        self._wake = asyncio.Event()
        self._busy = False  # a frame of this stream is in a worker
        self._worker = asyncio.create_task(self._work())

    async def push(self, seq: int, frame: dict[str, Any]) -> None:
        """Queue one frame (waits only while :data:`ANSWERS_HELD` answers are unread); the oldest waiting
        frames beyond ``S2H_STREAM_MAX_BEHIND`` are answered dropped."""
        answer: asyncio.Future[bytes] = asyncio.get_running_loop().create_future()
        await self._order.put(answer)
        scores = self._score_every > 0 and self._received % self._score_every == 0
        self._received += 1
        self._waiting.append((seq, frame, scores, answer))
        waiting = len(self._waiting) - (0 if self._busy else 1)  # an idle worker takes the first at once
        for _ in range(waiting - self._max_behind):
            old_seq, _, _, old = self._waiting.popleft()
            old.set_result(_answer(seq=old_seq, dropped=True, reason="behind"))
        self._wake.set()

    async def answers(self) -> AsyncIterator[bytes]:
        """Each frame's answer (JSON bytes), in the order the frames came."""
        while True:
            answer = await self._order.get()
            yield await answer

    async def close(self) -> None:
        self._worker.cancel()
        try:
            await self._worker
        except asyncio.CancelledError:
            pass

    async def _work(self) -> None:
        while True:
            await self._wake.wait()
            self._wake.clear()
            while self._waiting:
                seq, frame, scores, answer = self._waiting.popleft()
                self._busy = True
                try:
                    answer.set_result(await self._frame(seq, frame, scores))
                finally:
                    self._busy = False

    async def _frame(self, seq: int, frame: dict[str, Any], scores: bool) -> bytes:
        try:
            out, self._live = await self._pool.run(
                "stream_frame",
                self._spec,
                seq,
                frame,
                scores,
                self._live,
                *self._records,
                timeout_s=self._timeout_s,
                tenant=self._tenant,
                cost=1,
            )
        except Overloaded:  # the pool is full or this tenant is at its share: the HTTP API keeps its place
            return _answer(seq=seq, dropped=True, reason="busy")
        except Exception as exc:
            return _answer(seq=seq, error=problem_of(exc))
        if self._spec.landmarks is not None and self._spec.first is None:  # the hand is this frame's
            self._spec = replace(self._spec, first=np.asarray(frame["positions"], dtype=np.float64))
        answer: bytes = out
        return answer


async def open_stream(
    store: Store, pool: WorkerPool, settings: Settings, tenant: str, request: StreamRequest
) -> tuple[Stream, dict[str, Any]]:
    """Open a stream: the rigs read, the stream checked in a worker (``stream_open``). Returns the stream and
    its ``ready`` message; raises the problem (:class:`~service.core.errors.NotFound`, 422, 503...)."""

    def rows() -> tuple[RigRow, RigRow | None]:
        target = get_rig(store, tenant, request.target_rig, "target_rig")
        source_id = request.source_rig
        source = None if source_id is None else get_rig(store, tenant, source_id, "source.rig")
        return target, source

    target, source = await asyncio.to_thread(rows)
    spec = StreamSpec(
        stream=secrets.token_hex(8),
        target=RigRef((target.id, target.etag), target.filename),
        fps=request.fps,
        source=None if source is None else RigRef((source.id, source.etag), source.filename),
        landmarks=request.landmarks,
        mode=request.mode,  # type: ignore[arg-type]  # validated by the API
        hands=request.hands,
        anatomical_clamp=request.anatomical_clamp,
        keep_contacts=request.keep_contacts,
        semantic_refinement=request.semantic_refinement,
    )
    records = (shared_record(target), None if source is None else shared_record(source))
    opened: dict[str, Any] = await pool.run(
        "stream_open", spec, *records, timeout_s=settings.request_timeout_s, tenant=tenant
    )
    ready = {"type": "ready", **opened, "fps": request.fps, "max_behind": settings.stream_max_behind}
    return Stream(pool, settings, tenant, spec, records, request.score_every), ready
