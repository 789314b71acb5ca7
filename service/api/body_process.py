"""The parser process: large retarget bodies are parsed off the server's event loop.

orjson and numpy hold the GIL while they build a parsed body, so a thread would stall the event loop as
much as parsing on it (a 27 MiB body: ≈ 1 s, ``/healthz`` included). Bodies of
:data:`~service.api.body.OFFLOAD_BYTES` or more are therefore parsed by :func:`~service.api.body.parse_body`
in one spawned process of their own: the bytes go there, the validated body (its tracks as arrays) or the
problem comes back. One process parses one body at a time, which bounds the memory parsing may take to one
body's worth; it gives freed heap back after each (:mod:`service.runtime.heap`). A clip over the frame limit
is answered from the frame count alone, without sending its tracks back.
"""

from __future__ import annotations

import asyncio
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from fastapi import HTTPException
from fastapi.exceptions import RequestValidationError

from service.api.body import RetargetBody, parse_body
from service.api.errors import SHOWN_ERRORS, unwrapped_pose
from service.core.errors import TooManyFrames, WorkerCrashed
from service.runtime.heap import heap_trimmer

_trim: Callable[[], None] | None = None


def _parse(raw: bytes, content_type: str | None, max_frames: int | None) -> tuple[Any, ...]:
    """In the parser process: ``("ok", body)``, ``("too-long", frames)``, ``("invalid", errors)`` (422) or
    ``("http", status, detail)`` (400): plain data, no exception crosses the pipe."""
    global _trim
    _trim = _trim or heap_trimmer()
    try:
        body = parse_body(raw, content_type)
    except RequestValidationError as exc:
        return ("invalid", *_reduced(exc))
    except HTTPException as exc:
        return ("http", exc.status_code, exc.detail)
    finally:
        del raw
        _trim()
    if body.frames is not None and max_frames is not None and body.frames > max_frames:
        return ("too-long", body.frames)
    return ("ok", body)


def _reduced(exc: RequestValidationError) -> tuple[list[Any], int, Any, str | None]:
    """What the 422/400 handler uses of ``exc``, small enough to send back: the first errors without their
    inputs, their count, the text up to a JSON syntax error (its line and column), the pose-form hint."""
    errors = list(exc.errors())
    head = [{k: v for k, v in e.items() if k != "input"} for e in errors[:SHOWN_ERRORS]]
    doc = exc.body
    if isinstance(doc, str):
        pos = next((p for e in errors[:1] for p in e.get("loc", ())[1:] if isinstance(p, int)), len(doc))
        return head, len(errors), doc[: pos + 1], None
    return head, len(errors), None, unwrapped_pose(doc)


class OffloadedValidationError(RequestValidationError):
    """A 422/400 found in the parser process: ``errors()`` are the first ones, ``total`` their count and
    ``hint`` the detail that replaces the first error's (the handler reads both when present)."""

    def __init__(self, errors: list[Any], total: int, body: Any, hint: str | None) -> None:
        super().__init__(errors, body=body)
        self.total, self.hint = total, hint


def _ready() -> bool:
    return True


class BodyParser:
    """One spawned process that parses large bodies; :meth:`parse` awaits it without blocking the loop."""

    def __init__(self) -> None:
        self._executor: ProcessPoolExecutor | None = None

    def start(self) -> None:
        """Spawn the process and let it import the parser (in the background: ready before the first use)."""
        self._executor = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
        self._executor.submit(_ready)

    def stop(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    async def parse(
        self, raw: bytes, content_type: str | None, *, max_frames: int | None, sync: bool
    ) -> RetargetBody:
        """The validated body of ``raw``; raises what :func:`~service.api.body.parse_body` raises, or
        :class:`TooManyFrames` over ``max_frames``."""
        if self._executor is None:
            self.start()
        assert self._executor is not None
        try:
            answer = await asyncio.wrap_future(self._executor.submit(_parse, raw, content_type, max_frames))
        except BrokenProcessPool:  # killed (e.g. out of memory): the next body gets a fresh process
            self._executor = None
            raise WorkerCrashed("the process parsing this body died; it has been replaced") from None
        kind = answer[0]
        if kind == "ok":
            body: RetargetBody = answer[1]
            return body
        if kind == "too-long":
            assert max_frames is not None
            raise TooManyFrames.for_clip(answer[1], max_frames, sync=sync)
        if kind == "invalid":
            raise OffloadedValidationError(*answer[1:])
        raise HTTPException(status_code=answer[1], detail=answer[2])
