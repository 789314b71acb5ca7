"""Errors raised by the client, built from the service's ``application/problem+json`` bodies (RFC 9457).

Our exception hierarchy::

    S2HError                    type, title, status, detail, instance, problem (the whole body), response
    ├── BadRequest              400, and any other 4xx without its own class (406, 412, 415, ...)
    ├── Unauthorized            401 (and 403): missing or unknown API key
    ├── NotFound                404: unknown rig or job, or another tenant's
    ├── Conflict                409: e.g. a job result asked for before the job succeeded
    ├── PayloadTooLarge         413: upload too big, or a clip too long for /v1/retarget (use jobs)
    ├── Unprocessable           422: well-formed but unusable input (unknown node, bad quaternion, ...)
    ├── Overloaded              503: queue full, worker replaced, model not loaded; ``retry_after`` seconds
    ├── ServerError             500 and any other 5xx
    ├── JobFailed               a job ended ``failed``; the job's own problem is the error
    ├── JobTimeout              ``wait_job`` gave up (also a ``TimeoutError``)
    └── Unreachable             no answer: connection refused, DNS, TLS, timeout (``status`` 0)

Network failures are wrapped once retries are spent: :class:`Unreachable`, whose ``__cause__`` is the
``httpx.TransportError``.
"""

from __future__ import annotations

import email.utils
import time
from typing import TYPE_CHECKING, Any

import httpx

if TYPE_CHECKING:
    from s2h_client._models import Job

__all__ = [
    "BadRequest",
    "Conflict",
    "JobFailed",
    "JobTimeout",
    "NotFound",
    "Overloaded",
    "PayloadTooLarge",
    "S2HError",
    "ServerError",
    "Unauthorized",
    "Unprocessable",
    "Unreachable",
]


class S2HError(Exception):
    """Base class: the problem's ``type``, ``title``, ``status``, ``detail`` (and ``instance``).

    ``problem`` is the whole problem body (extension members included, e.g. ``jobs`` on a 413 for a long
    clip); ``response`` is the HTTP response it came from, when there was one.
    """

    def __init__(
        self,
        *,
        status: int,
        title: str,
        detail: str,
        type: str = "about:blank",
        instance: str | None = None,
        problem: dict[str, Any] | None = None,
        response: httpx.Response | None = None,
    ) -> None:
        super().__init__(f"{status} {title}: {detail}")
        self.status = status
        self.title = title
        self.detail = detail
        self.type = type
        self.instance = instance
        self.problem: dict[str, Any] = problem if problem is not None else {}
        self.response = response


class BadRequest(S2HError):
    """400, and any other 4xx without a class of its own."""


class Unauthorized(S2HError):
    """401/403: ``Authorization: Bearer <key>`` missing or not valid."""


class NotFound(S2HError):
    """404: unknown rig or job (another tenant's rigs and jobs are unknown too)."""


class Conflict(S2HError):
    """409: the resource is not in a state that allows this (e.g. a job that has not succeeded)."""


class PayloadTooLarge(S2HError):
    """413: upload over the limit, or a clip longer than the synchronous limit (submit a job instead)."""


class Unprocessable(S2HError):
    """422: the request is well-formed but unusable."""


class Overloaded(S2HError):
    """503: the service cannot take the request now; ``retry_after`` is the server's hint in seconds."""

    def __init__(self, *, retry_after: float | None = None, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.retry_after = retry_after


class ServerError(S2HError):
    """500 and any other 5xx."""


class JobFailed(S2HError):
    """The job ended ``failed``; ``status``/``title``/``detail`` are the job's problem, ``job`` the job."""

    def __init__(self, job: Job) -> None:
        error = job.error
        super().__init__(
            status=error.status if error else 500,
            title=error.title if error else "Job failed",
            detail=error.detail if error else f"job {job.id} failed",
            type=error.type if error else "about:blank",
            instance=error.instance if error else None,
            problem=error.model_dump() if error else {},
        )
        self.job = job


class JobTimeout(S2HError, TimeoutError):
    """``wait_job`` ran past its timeout; ``job`` is the last state seen."""

    def __init__(self, job: Job, timeout: float) -> None:
        super().__init__(
            status=0,
            title="Timed out waiting for the job",
            detail=f"job {job.id} is still {job.status} after {timeout:g} s",
        )
        self.job = job


class Unreachable(S2HError, ConnectionError):
    """The service did not answer (``httpx.TransportError``: refused, DNS, TLS, timeout), retries spent."""

    def __init__(self, url: str, error: Exception) -> None:
        kind = type(error).__name__
        reason = str(error) or kind
        super().__init__(
            status=0,
            title="Service unreachable",
            detail=f"no answer from {url} ({kind}: {reason}); is the service running there (make serve)?",
        )
        self.url = url


_BY_STATUS: dict[int, type[S2HError]] = {
    400: BadRequest,
    401: Unauthorized,
    403: Unauthorized,
    404: NotFound,
    409: Conflict,
    413: PayloadTooLarge,
    422: Unprocessable,
    503: Overloaded,
}


def parse_retry_after(value: str | None) -> float | None:
    """Seconds from a ``Retry-After`` header (delta-seconds or an HTTP date); ``None`` when absent or bad."""
    if value is None or not value.strip():
        return None
    value = value.strip()
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


def error_from_response(response: httpx.Response) -> S2HError:
    """The typed error for a non-success response; the body need not be a problem (a proxy's page)."""
    status = response.status_code
    problem: dict[str, Any] = {}
    try:
        body = response.json()
    except ValueError:
        body = None
    if isinstance(body, dict):
        problem = body
    title = str(problem.get("title") or response.reason_phrase or "HTTP error")
    detail = problem.get("detail")
    if not isinstance(detail, str) or not detail:
        detail = response.text[:500] if not problem else title
    cls = _BY_STATUS.get(status) or (ServerError if status >= 500 else BadRequest)
    kwargs: dict[str, Any] = {
        "status": status,
        "title": title,
        "detail": detail,
        "type": str(problem.get("type") or "about:blank"),
        "instance": problem.get("instance") if isinstance(problem.get("instance"), str) else None,
        "problem": problem,
        "response": response,
    }
    if cls is Overloaded:
        return Overloaded(retry_after=parse_retry_after(response.headers.get("retry-after")), **kwargs)
    return cls(**kwargs)
