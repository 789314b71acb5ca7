"""``S2HClient`` (sync) and ``AsyncS2HClient``: the s2h HTTP contract as typed methods."""

from __future__ import annotations

import time
from collections.abc import Mapping
from types import TracebackType
from typing import TYPE_CHECKING, Any, Literal, overload

import anyio
import httpx

from s2h_client import _calls
from s2h_client._calls import Accept, Call, FileSource, JobRef, MotionLike, RigRef
from s2h_client._config import DEFAULT_BASE_URL, DEFAULT_TIMEOUT, Retry
from s2h_client._errors import JobFailed, JobTimeout, Unreachable, error_from_response, parse_retry_after
from s2h_client._models import FingerOverride, Job, Landmarks, RetargetResult, Rig, Side
from s2h_client._options import RetargetFields, RetargetOptions
from s2h_client._stream import AsyncStream, Stream, open_async, open_sync, start_message, stream_url
from s2h_client._version import __version__

if TYPE_CHECKING:  # typing.Unpack is 3.11+; typing_extensions comes with pydantic
    from typing_extensions import Unpack

__all__ = ["AsyncS2HClient", "S2HClient"]

Overrides = Mapping[Side, Mapping[str, float | FingerOverride | Mapping[str, float]]]
#: Poll interval of ``wait_job`` when the service sends no ``Retry-After``.
DEFAULT_POLL_S = 1.0


class _Base:
    def __init__(self, api_key: str | None, retry: Retry | int | None, headers: Mapping[str, str] | None):
        self._retry = Retry.coerce(retry)
        self._headers = {"User-Agent": f"s2h-client-python/{__version__}", **(headers or {})}
        if api_key:
            self._headers["Authorization"] = f"Bearer {api_key}"

    def _stream_start(
        self,
        target: RigRef,
        source_rig: RigRef | None,
        landmarks: tuple[str, str] | Mapping[str, str] | None,
        fps: float,
        options: Mapping[str, Any],
    ) -> dict[str, Any]:
        def raw(ref: RigRef) -> str:
            return ref.id if isinstance(ref, Rig) else ref

        return start_message(
            raw(target),
            source_rig=None if source_rig is None else raw(source_rig),
            landmarks=landmarks,
            fps=fps,
            options=options,
        )

    def _kwargs(self, call: Call) -> dict[str, Any]:
        kwargs = call.request_kwargs()
        kwargs["headers"] = {**self._headers, **call.headers}
        return kwargs

    def _next_delay(
        self, call: Call, attempt: int, response: httpx.Response | None
    ) -> tuple[float | None, Exception | None]:
        """``(delay or None to stop, error to raise when stopping)`` after a failed try."""
        if response is None:  # a transport error
            return (self._retry.delay(attempt) if call.idempotent else None), None
        error = error_from_response(response)
        if not call.idempotent or response.status_code not in self._retry.statuses:
            return None, error
        retry_after = parse_retry_after(response.headers.get("retry-after"))
        return self._retry.delay(attempt, retry_after), error

    @staticmethod
    def _poll_delay(response: httpx.Response, poll_interval: float | None, remaining: float) -> float:
        if poll_interval is None:
            hint = parse_retry_after(response.headers.get("retry-after"))
            poll_interval = DEFAULT_POLL_S if hint is None else hint
        return max(0.0, min(poll_interval, remaining))


class S2HClient(_Base):
    """Synchronous client.

    >>> with S2HClient("http://127.0.0.1:8000", api_key="...") as s2h:   # doctest: +SKIP
    ...     src = s2h.register_rig("hand_l.gltf")
    ...     out = s2h.retarget(src, dst, MotionTracks.from_pose(pose), mode="asrn")

    ``http`` injects a configured ``httpx.Client`` (its ``base_url`` points at the service; e.g. FastAPI's
    ``TestClient(app)``); the client then does not close it. ``transport`` injects an httpx transport into
    the client built here (``base_url``, ``timeout`` apply). ``retry`` is a :class:`Retry`, a number of
    retries (``0``: never retry) or ``None`` (the default ``Retry()``); only idempotent calls are retried
    (see :class:`Retry`).
    """

    def __init__(
        self,
        base_url: str | httpx.URL = DEFAULT_BASE_URL,
        *,
        api_key: str | None = None,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        retry: Retry | int | None = None,
        headers: Mapping[str, str] | None = None,
        http: httpx.Client | None = None,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        if http is not None and transport is not None:
            raise ValueError("pass either http or transport, not both")
        super().__init__(api_key, Retry() if retry is None else retry, headers)
        self._owns_http = http is None
        self._http = http or httpx.Client(base_url=base_url, timeout=timeout, transport=transport)

    def __enter__(self) -> S2HClient:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Close the underlying ``httpx.Client`` unless it was injected."""
        if self._owns_http:
            self._http.close()

    def _send(self, call: Call) -> httpx.Response:
        attempt = 0
        while True:
            response: httpx.Response | None = None
            try:
                response = self._http.request(call.method, call.path, **self._kwargs(call))
            except httpx.TransportError as exc:
                delay, _ = self._next_delay(call, attempt, None)
                if delay is None:
                    raise Unreachable(str(self._http.base_url.join(call.path)), exc) from exc
            else:
                if response.status_code in call.ok:
                    return response
                delay, error = self._next_delay(call, attempt, response)
                if delay is None:
                    assert error is not None
                    raise error
            attempt += 1
            time.sleep(delay)

    # -- rigs ----------------------------------------------------------------------------------------------
    def register_rig(self, file: FileSource, name: str | None = None, *, filename: str | None = None) -> Rig:
        """Upload a rig (a path or the bytes of a GLB, glTF with embedded buffers, VRM or FBX).

        Registering the same bytes again returns the same rig (the id is content-derived), so this call is
        retried like a GET.
        """
        data, filename = _calls.read_file(file, filename)
        return _calls.rig(self._send(_calls.register_rig(data, filename, name)))

    def get_rig(self, rig: RigRef) -> Rig:
        return _calls.rig(self._send(_calls.get_rig(rig)))

    def get_rig_file(self, rig: RigRef) -> bytes:
        """The original upload, byte for byte."""
        return self._send(_calls.get_rig_file(rig)).content

    def list_rigs(self) -> list[Rig]:
        """This tenant's rigs."""
        return _calls.rigs(self._send(_calls.list_rigs()))

    def delete_rig(self, rig: RigRef) -> None:
        self._send(_calls.delete_rig(rig))

    def patch_rig(self, rig: RigRef, overrides: Overrides, *, if_match: str | None = None) -> Rig:
        """Rotate fingers' splay/bend axes about their twist axis: ``{"left": {"thumb": 12.5}}`` (degrees).

        A value may also be ``{"splay_rotation_deg": 12.5}`` or a :class:`FingerOverride`. Not retried.
        """
        return _calls.rig(self._send(_calls.patch_rig(rig, overrides, if_match)))

    # -- retarget ------------------------------------------------------------------------------------------
    @overload
    def retarget(
        self,
        source_rig: RigRef | Landmarks,
        target_rig: RigRef,
        motion: MotionLike | None = None,
        *,
        options: RetargetOptions | None = ...,
        accept: Literal["json"] = ...,
        **fields: Unpack[RetargetFields],
    ) -> RetargetResult: ...
    @overload
    def retarget(
        self,
        source_rig: RigRef | Landmarks,
        target_rig: RigRef,
        motion: MotionLike | None = None,
        *,
        options: RetargetOptions | None = ...,
        accept: Literal["glb"],
        **fields: Unpack[RetargetFields],
    ) -> bytes: ...
    def retarget(
        self,
        source_rig: RigRef | Landmarks,
        target_rig: RigRef,
        motion: MotionLike | None = None,
        *,
        options: RetargetOptions | None = None,
        accept: Accept = "json",
        **fields: Unpack[RetargetFields],
    ) -> RetargetResult | bytes:
        """Retarget a clip synchronously: a :class:`RetargetResult` (``accept="json"``) or GLB bytes.

        The source is a registered rig and its ``motion``, or tracked positions: a :class:`Landmarks` in
        place of the rig, with no motion (``s2h.retarget(Landmarks.mediapipe(frames, "left"), target)``).

        How: a :class:`RetargetOptions` (``options=``), its fields as keywords (``mode="tbs_copy"``,
        ``hands=``, ``frame_policy=``, ``anatomical_clamp=``, ``keep_contacts=``, ``semantic_refinement=``,
        ``target_animation=``),
        or both, the keywords applied on top of ``options``; a field left out is the default of
        :class:`RetargetOptions` (mode asrn, the rest the service's). Not retried.
        Clips longer than the service's synchronous limit raise :class:`PayloadTooLarge`: use
        :meth:`submit_job`.
        """
        body = _calls.retarget_body(source_rig, target_rig, motion, options, fields)
        return _calls.result(self._send(_calls.retarget(body, accept)), accept)

    # -- jobs ----------------------------------------------------------------------------------------------
    def submit_job(
        self,
        source_rig: RigRef | Landmarks,
        target_rig: RigRef,
        motion: MotionLike | None = None,
        *,
        options: RetargetOptions | None = None,
        idempotency_key: str | None = None,
        **fields: Unpack[RetargetFields],
    ) -> Job:
        """Start an asynchronous retarget (same arguments as :meth:`retarget`).

        The request carries an ``Idempotency-Key`` (``idempotency_key``, or a fresh random one), so it is
        retried like a GET: a repeated submission answers the job the first one created.
        """
        body = _calls.retarget_body(source_rig, target_rig, motion, options, fields)
        return _calls.job(self._send(_calls.submit_job(body, idempotency_key)))

    def get_job(self, job: JobRef) -> Job:
        return _calls.job(self._send(_calls.get_job(job)))

    def wait_job(self, job: JobRef, *, timeout: float = 600.0, poll_interval: float | None = None) -> Job:
        """Poll until the job is done, sleeping ``Retry-After`` (or ``poll_interval``) between polls.

        Returns the succeeded job; raises :class:`JobFailed` if it failed, :class:`JobTimeout` after
        ``timeout`` seconds.
        """
        deadline = time.monotonic() + timeout
        while True:
            response = self._send(_calls.get_job(job))
            current = _calls.job(response)
            if current.status == "succeeded":
                return current
            if current.status == "failed":
                raise JobFailed(current)
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise JobTimeout(current, timeout)
            time.sleep(self._poll_delay(response, poll_interval, remaining))

    @overload
    def job_result(self, job: JobRef, *, accept: Literal["json"] = ...) -> RetargetResult: ...
    @overload
    def job_result(self, job: JobRef, *, accept: Literal["glb"]) -> bytes: ...
    def job_result(self, job: JobRef, *, accept: Accept = "json") -> RetargetResult | bytes:
        """A succeeded job's result (:class:`Conflict` while it is queued or running)."""
        return _calls.result(self._send(_calls.job_result(job, accept)), accept)

    def stream(
        self,
        target: RigRef,
        *,
        source_rig: RigRef | None = None,
        landmarks: tuple[str, str] | Mapping[str, str] | None = None,
        fps: float = 60.0,
        open_timeout: float = 30.0,
        **options: Any,
    ) -> Stream:
        """Open a live stream onto ``target`` (``/v1/stream``; needs ``s2h-client[stream]``): from
        ``source_rig`` (frames of node rotations) or ``landmarks`` = ``(layout, side)`` (frames of
        positions). ``options``: ``mode``, ``hands``, ``score_every``, ``keep_contacts``,
        ``anatomical_clamp``, ``semantic_refinement``. Use as a context manager::

            with s2h.stream(target, source_rig=source) as live:
                answer = live.frame({"Index_Proximal_L": [0, 0, 0.26, 0.97]})
        """
        start = self._stream_start(target, source_rig, landmarks, fps, options)
        return open_sync(stream_url(self._http.base_url), self._headers, start, open_timeout)


class AsyncS2HClient(_Base):
    """Asynchronous twin of :class:`S2HClient` (same methods, awaited; runs on asyncio or trio).

    ``http`` injects an ``httpx.AsyncClient``; ``transport`` an async transport such as
    ``httpx.ASGITransport(app)`` (the app's lifespan is the caller's to run).
    """

    def __init__(
        self,
        base_url: str | httpx.URL = DEFAULT_BASE_URL,
        *,
        api_key: str | None = None,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        retry: Retry | int | None = None,
        headers: Mapping[str, str] | None = None,
        http: httpx.AsyncClient | None = None,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        if http is not None and transport is not None:
            raise ValueError("pass either http or transport, not both")
        super().__init__(api_key, Retry() if retry is None else retry, headers)
        self._owns_http = http is None
        self._http = http or httpx.AsyncClient(base_url=base_url, timeout=timeout, transport=transport)

    async def __aenter__(self) -> AsyncS2HClient:
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Close the underlying ``httpx.AsyncClient`` unless it was injected."""
        if self._owns_http:
            await self._http.aclose()

    async def _send(self, call: Call) -> httpx.Response:
        attempt = 0
        while True:
            try:
                response = await self._http.request(call.method, call.path, **self._kwargs(call))
            except httpx.TransportError as exc:
                delay, _ = self._next_delay(call, attempt, None)
                if delay is None:
                    raise Unreachable(str(self._http.base_url.join(call.path)), exc) from exc
            else:
                if response.status_code in call.ok:
                    return response
                delay, error = self._next_delay(call, attempt, response)
                if delay is None:
                    assert error is not None
                    raise error
            attempt += 1
            await anyio.sleep(delay)

    # -- rigs ----------------------------------------------------------------------------------------------
    async def register_rig(
        self, file: FileSource, name: str | None = None, *, filename: str | None = None
    ) -> Rig:
        """See :meth:`S2HClient.register_rig` (a path is read synchronously before sending)."""
        data, filename = _calls.read_file(file, filename)
        return _calls.rig(await self._send(_calls.register_rig(data, filename, name)))

    async def get_rig(self, rig: RigRef) -> Rig:
        return _calls.rig(await self._send(_calls.get_rig(rig)))

    async def get_rig_file(self, rig: RigRef) -> bytes:
        return (await self._send(_calls.get_rig_file(rig))).content

    async def list_rigs(self) -> list[Rig]:
        return _calls.rigs(await self._send(_calls.list_rigs()))

    async def delete_rig(self, rig: RigRef) -> None:
        await self._send(_calls.delete_rig(rig))

    async def patch_rig(self, rig: RigRef, overrides: Overrides, *, if_match: str | None = None) -> Rig:
        return _calls.rig(await self._send(_calls.patch_rig(rig, overrides, if_match)))

    # -- retarget ------------------------------------------------------------------------------------------
    @overload
    async def retarget(
        self,
        source_rig: RigRef | Landmarks,
        target_rig: RigRef,
        motion: MotionLike | None = None,
        *,
        options: RetargetOptions | None = ...,
        accept: Literal["json"] = ...,
        **fields: Unpack[RetargetFields],
    ) -> RetargetResult: ...
    @overload
    async def retarget(
        self,
        source_rig: RigRef | Landmarks,
        target_rig: RigRef,
        motion: MotionLike | None = None,
        *,
        options: RetargetOptions | None = ...,
        accept: Literal["glb"],
        **fields: Unpack[RetargetFields],
    ) -> bytes: ...
    async def retarget(
        self,
        source_rig: RigRef | Landmarks,
        target_rig: RigRef,
        motion: MotionLike | None = None,
        *,
        options: RetargetOptions | None = None,
        accept: Accept = "json",
        **fields: Unpack[RetargetFields],
    ) -> RetargetResult | bytes:
        """See :meth:`S2HClient.retarget`."""
        body = _calls.retarget_body(source_rig, target_rig, motion, options, fields)
        return _calls.result(await self._send(_calls.retarget(body, accept)), accept)

    # -- jobs ----------------------------------------------------------------------------------------------
    async def submit_job(
        self,
        source_rig: RigRef | Landmarks,
        target_rig: RigRef,
        motion: MotionLike | None = None,
        *,
        options: RetargetOptions | None = None,
        idempotency_key: str | None = None,
        **fields: Unpack[RetargetFields],
    ) -> Job:
        """See :meth:`S2HClient.submit_job`."""
        body = _calls.retarget_body(source_rig, target_rig, motion, options, fields)
        return _calls.job(await self._send(_calls.submit_job(body, idempotency_key)))

    async def get_job(self, job: JobRef) -> Job:
        return _calls.job(await self._send(_calls.get_job(job)))

    # ``timeout`` is a polling deadline, the same argument as the sync client's
    async def wait_job(
        self,
        job: JobRef,
        *,
        timeout: float = 600.0,  # noqa: ASYNC109
        poll_interval: float | None = None,
    ) -> Job:
        deadline = time.monotonic() + timeout
        while True:
            response = await self._send(_calls.get_job(job))
            current = _calls.job(response)
            if current.status == "succeeded":
                return current
            if current.status == "failed":
                raise JobFailed(current)
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise JobTimeout(current, timeout)
            await anyio.sleep(self._poll_delay(response, poll_interval, remaining))

    @overload
    async def job_result(self, job: JobRef, *, accept: Literal["json"] = ...) -> RetargetResult: ...
    @overload
    async def job_result(self, job: JobRef, *, accept: Literal["glb"]) -> bytes: ...
    async def job_result(self, job: JobRef, *, accept: Accept = "json") -> RetargetResult | bytes:
        return _calls.result(await self._send(_calls.job_result(job, accept)), accept)

    async def stream(
        self,
        target: RigRef,
        *,
        source_rig: RigRef | None = None,
        landmarks: tuple[str, str] | Mapping[str, str] | None = None,
        fps: float = 60.0,
        open_timeout: float = 30.0,
        **options: Any,
    ) -> AsyncStream:
        """:meth:`S2HClient.stream`, awaited: ``async with await s2h.stream(...) as live`` (on asyncio only:
        the stream is websockets' asyncio client, where the other methods run on trio too)."""
        start = self._stream_start(target, source_rig, landmarks, fps, options)
        return await open_async(stream_url(self._http.base_url), self._headers, start, open_timeout)
