"""Service errors and their ``application/problem+json`` bodies (RFC 9457; HTTP: ``service.api.errors``).

Every error a client can cause is a 4xx with a problem body ``{type, title, status, detail, instance, ...}``;
anything else is a 500 whose body names no file, line or exception text (the traceback goes to the log).

::

    S2HError (500)                      base: status, title, type (urn:s2h:problem:<slug>), detail, extensions
    ├── BadRequest (400)
    ├── Unauthorized (401)              missing or unknown bearer key (WWW-Authenticate: Bearer)
    ├── NotFound (404)                  unknown rig or job, or another tenant's
    ├── NotAcceptable (406)             Accept names no representation we produce
    ├── Conflict (409)                  e.g. a job result requested before the job succeeded
    ├── StorageQuotaExceeded (409)      a tenant's stored rigs at S2H_TENANT_MAX_RIGS / _MAX_STORED_MB
    ├── PayloadTooLarge (413)           request body over S2H_MAX_UPLOAD_MB (checked while streaming)
    ├── TooManyFrames (413)             clip over S2H_SYNC_MAX_FRAMES; the body points to /v1/jobs
    ├── UnsupportedMediaType (415)
    ├── InvalidInput (422)              a motion or request that is well-formed JSON but unusable
    ├── IdempotencyKeyReused (422)      an Idempotency-Key sent again with a different job body
    ├── Overloaded (503)                the worker queue is full (Retry-After)
    │   └── QuotaExceeded (429)         a tenant over its share of the pool or a per-tenant quota
    ├── WorkerCrashed (503)             the worker running the request died; it has been replaced
    ├── ModelUnavailable (503)          mode "asrn" without a loaded model
    ├── StoreUnavailable (503)          the data directory is full or read-only
    └── TaskTimeout (504)               the task ran past its time limit and its worker was replaced

Errors raised by other packages are rendered too when they carry an integer ``status`` and a ``title``
(``service.rigs.errors.RigError``, ``service.retarget.RetargetInputError``): ``detail`` is their message and
``code`` (if any) their type slug.
"""

from __future__ import annotations

import re
import sys
import traceback
from typing import Any

import orjson

PROBLEM_JSON = "application/problem+json"
TYPE_PREFIX = "urn:s2h:problem:"


class S2HError(Exception):
    """Base class. ``detail`` is client-facing; ``extensions`` become extra members of the problem body."""

    status: int = 500
    title: str = "Internal error"
    slug: str = "internal"

    def __init__(
        self,
        detail: str | None = None,
        *,
        headers: dict[str, str] | None = None,
        **extensions: Any,
    ) -> None:
        super().__init__(detail or self.title)
        self.detail = detail or self.title
        self.headers = headers or {}
        self.extensions = extensions

    @property
    def type(self) -> str:
        return TYPE_PREFIX + self.slug

    def problem(self) -> dict[str, Any]:
        return {"type": self.type, "title": self.title, "status": self.status, "detail": self.detail}


class BadRequest(S2HError):
    status, title, slug = 400, "Bad request", "bad-request"


class Unauthorized(S2HError):
    status, title, slug = 401, "Unauthorized", "unauthorized"

    def __init__(self, detail: str = "a valid 'Authorization: Bearer <key>' header is required") -> None:
        super().__init__(detail, headers={"WWW-Authenticate": 'Bearer realm="s2h"'})


class NotFound(S2HError):
    status, title, slug = 404, "Not found", "not-found"


class NotAcceptable(S2HError):
    status, title, slug = 406, "Not acceptable", "not-acceptable"


class Conflict(S2HError):
    status, title, slug = 409, "Conflict", "conflict"


class PayloadTooLarge(S2HError):
    status, title, slug = 413, "Request body too large", "payload-too-large"


class TooManyFrames(S2HError):
    status, title, slug = 413, "Clip too long for a synchronous request", "too-many-frames"

    @classmethod
    def for_clip(cls, frames: int, max_frames: int, *, sync: bool) -> TooManyFrames:
        """The problem for a clip of ``frames`` over ``max_frames``; a synchronous one points to /v1/jobs."""
        what = "synchronous requests" if sync else "jobs"
        detail = f"the clip has {frames} frames; {what} take at most {max_frames}"
        if not sync:
            return cls(detail, frames=frames, max_frames=max_frames)
        detail += ": POST the same body to /v1/jobs"
        return cls(detail, jobs="/v1/jobs", frames=frames, max_frames=max_frames)


class UnsupportedMediaType(S2HError):
    status, title, slug = 415, "Unsupported media type", "unsupported-media-type"


class InvalidInput(S2HError):
    status, title, slug = 422, "Invalid input", "invalid-input"


class IdempotencyKeyReused(S2HError):
    status, title, slug = 422, "Idempotency key reused", "idempotency-key-reused"

    def __init__(
        self, detail: str = "this Idempotency-Key was already used with a different request body"
    ) -> None:
        super().__init__(detail)


class Overloaded(S2HError):
    status, title, slug = 503, "Service overloaded", "overloaded"

    def __init__(
        self, detail: str = "all workers are busy and the queue is full", retry_after: int = 1
    ) -> None:
        super().__init__(detail, headers={"Retry-After": str(retry_after)})


class QuotaExceeded(Overloaded):
    """A tenant over one of its quotas (``quota`` names it: ``share``, ``tasks``, ``frames``,
    ``requests-per-minute``); an :class:`Overloaded` so that whoever waits and retries on a full pool (the job
    runner) does the same here."""

    status, title, slug = 429, "Quota exceeded", "quota-exceeded"

    def __init__(self, detail: str, *, quota: str, limit: int, retry_after: int = 1) -> None:
        super().__init__(detail, retry_after=retry_after)
        self.extensions = {"quota": quota, "limit": limit}


class StorageQuotaExceeded(S2HError):
    """A tenant's stored rigs at one of its quotas (``quota``: ``rigs`` or ``stored-bytes``); deleting a rig
    frees its share."""

    status, title, slug = 409, "Storage quota exceeded", "storage-quota-exceeded"

    def __init__(self, detail: str, *, quota: str, limit: int, used: int) -> None:
        super().__init__(detail, quota=quota, limit=limit, used=used)


class WorkerCrashed(S2HError):
    status, title, slug = 503, "Worker failed", "worker-crashed"

    def __init__(self, detail: str = "the worker running this request died; it has been replaced") -> None:
        super().__init__(detail, headers={"Retry-After": "1"})


class ModelUnavailable(S2HError):
    status, title, slug = 503, "Model unavailable", "model-unavailable"


class StoreUnavailable(S2HError):
    status, title, slug = 503, "Storage unavailable", "store-unavailable"

    def __init__(self, detail: str = "the registry cannot be written right now") -> None:
        super().__init__(detail, headers={"Retry-After": "30"})


class TaskTimeout(S2HError):
    status, title, slug = 504, "Task timed out", "timeout"


#: a run of non-space characters of a problem's text longer than this is cut to its start and its length
#: (a 100,000-character node name is named, not echoed), and a whole text to :data:`MAX_TEXT_CHARS`
MAX_TOKEN_CHARS = 120
MAX_TEXT_CHARS = 2000
_LONG_TOKEN = re.compile(rf"\S{{{MAX_TOKEN_CHARS + 1},}}")


def shorten(text: str) -> str:
    """``text`` with every over-long token and the whole over-long text cut, saying how long they were."""
    if len(text) <= MAX_TOKEN_CHARS:
        return text
    text = _LONG_TOKEN.sub(lambda m: f"{m.group(0)[:60]}…({len(m.group(0))} characters)", text)
    if len(text) > MAX_TEXT_CHARS:
        text = f"{text[:MAX_TEXT_CHARS]}…({len(text) - MAX_TEXT_CHARS} more characters)"
    return text


def shorten_problem(value: Any, _depth: int = 0) -> Any:
    """A problem body (or a member of one) with :func:`shorten` applied to every string in it but the
    fixed ``type`` and ``title``."""
    if isinstance(value, str):
        return shorten(value)
    if _depth > 4:
        return value
    if isinstance(value, dict):
        return {k: v if k in ("type", "title") else shorten_problem(v, _depth + 1) for k, v in value.items()}
    if isinstance(value, list):
        return [shorten_problem(v, _depth + 1) for v in value]
    return value


def problem_from_exception(exc: BaseException) -> tuple[dict[str, Any], dict[str, str]] | None:
    """A problem body and headers for any exception with integer ``status`` + string ``title``; else None.
    Long inputs quoted in it are cut (:func:`shorten_problem`)."""
    rendered = _problem_from_exception(exc)
    if rendered is None:
        return None
    body, headers = rendered
    return shorten_problem(body), headers


def _problem_from_exception(exc: BaseException) -> tuple[dict[str, Any], dict[str, str]] | None:
    if isinstance(exc, S2HError):
        body = exc.problem()
        body.update(_jsonable(exc.extensions))
        return body, dict(exc.headers)
    status = getattr(exc, "status", None)
    title = getattr(exc, "title", None)
    if (
        isinstance(status, int)
        and not isinstance(status, bool)
        and 400 <= status < 600
        and isinstance(title, str)
    ):
        name = getattr(exc, "code", None) or getattr(exc, "slug", None) or slug(title)
        detail = getattr(exc, "detail", None) or str(exc) or title
        body = {"type": TYPE_PREFIX + str(name), "title": title, "status": status, "detail": str(detail)}
        extension = getattr(exc, "extension", None)
        if isinstance(extension, str):
            body["extension"] = extension
        return body, {}
    return None


INTERNAL_ERROR: dict[str, Any] = {
    "type": TYPE_PREFIX + "internal",
    "title": "Internal error",
    "status": 500,
    "detail": "the server failed to handle this request; the incident has been logged",
}
"""The body of every 500: it names no file, line or exception text."""


def slug(text: str) -> str:
    return "-".join("".join(c if c.isalnum() else " " for c in text.lower()).split()) or "error"


def _jsonable(values: dict[str, Any]) -> dict[str, Any]:
    result: dict[str, Any] = orjson.loads(orjson.dumps(values, default=str))
    return result


def problem_of(exc: BaseException) -> dict[str, Any]:
    """The problem dict a worker sends back for ``exc`` (typed 4xx/5xx as is; anything else a bare 500)."""
    rendered = problem_from_exception(exc)
    if rendered is not None:
        return rendered[0]
    traceback.print_exception(exc, file=sys.stderr)
    return {
        **INTERNAL_ERROR,
        "detail": "the worker failed to handle this request; the incident has been logged",
    }
