"""Service errors and their ``application/problem+json`` rendering (RFC 9457).

Every error a client can cause is a 4xx with a problem body ``{type, title, status, detail, instance, ...}``;
anything else is a 500 whose body names no file, line or exception text (the traceback goes to the log).

::

    S2HError (500)                      base: status, title, type (urn:s2h:problem:<slug>), detail, extensions
    ├── BadRequest (400)
    ├── Unauthorized (401)              missing or unknown bearer key (WWW-Authenticate: Bearer)
    ├── NotFound (404)                  unknown rig or job, or another tenant's
    ├── NotAcceptable (406)             Accept names no representation we produce
    ├── Conflict (409)                  e.g. a job result requested before the job succeeded
    ├── PayloadTooLarge (413)           request body over S2H_MAX_UPLOAD_MB (checked while streaming)
    ├── TooManyFrames (413)             clip over S2H_SYNC_MAX_FRAMES; the body points to /v1/jobs
    ├── UnsupportedMediaType (415)
    ├── InvalidInput (422)              a motion or request that is well-formed JSON but unusable
    ├── IdempotencyKeyReused (422)      an Idempotency-Key sent again with a different job body
    ├── Overloaded (503)                the worker queue is full (Retry-After)
    ├── WorkerCrashed (503)             the worker running the request died; it has been replaced
    ├── ModelUnavailable (503)          mode "asrn" without a loaded model
    ├── StoreUnavailable (503)          the data directory is full or read-only
    └── TaskTimeout (504)               the task ran past its time limit and its worker was replaced

Errors raised by other packages are rendered too when they carry an integer ``status`` and a ``title``
(``service.rigs.errors.RigError``, ``service.retarget.RetargetInputError``): ``detail`` is their message and
``code`` (if any) their type slug.
"""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response

log = logging.getLogger("s2h.errors")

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


class BodyTooLarge(StarletteHTTPException):
    """Raised from ``receive()`` by the body-limit middleware; an HTTPException so that FastAPI's body
    parsing lets it through instead of turning it into a 400."""

    title, slug = PayloadTooLarge.title, PayloadTooLarge.slug

    def __init__(self, limit: int) -> None:
        super().__init__(413, f"the request body is larger than the limit of {limit} bytes")

    def problem(self) -> dict[str, Any]:
        return {
            "type": TYPE_PREFIX + self.slug,
            "title": self.title,
            "status": 413,
            "detail": str(self.detail),
        }


class TooManyFrames(S2HError):
    status, title, slug = 413, "Clip too long for a synchronous request", "too-many-frames"

    @classmethod
    def for_clip(cls, frames: int, max_frames: int, *, sync: bool, semantic: bool = False) -> TooManyFrames:
        """The problem for a clip of ``frames`` over ``max_frames``; a synchronous one points to /v1/jobs.
        ``semantic``: the limit is the one for requests with ``semantic_refinement``."""
        what = "synchronous requests" if sync else "jobs"
        if semantic:
            what += " with semantic_refinement"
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


def problem_from_exception(exc: BaseException) -> tuple[dict[str, Any], dict[str, str]] | None:
    """A problem body and headers for any exception with integer ``status`` + string ``title``; else None."""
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
        slug = getattr(exc, "code", None) or getattr(exc, "slug", None) or _slug(title)
        detail = getattr(exc, "detail", None) or str(exc) or title
        body = {"type": TYPE_PREFIX + str(slug), "title": title, "status": status, "detail": str(detail)}
        extension = getattr(exc, "extension", None)
        if isinstance(extension, str):
            body["extension"] = extension
        return body, {}
    return None


def _slug(text: str) -> str:
    return "-".join("".join(c if c.isalnum() else " " for c in text.lower()).split()) or "error"


def _jsonable(values: dict[str, Any]) -> dict[str, Any]:
    result: dict[str, Any] = orjson.loads(orjson.dumps(values, default=str))
    return result


def problem_response(
    body: dict[str, Any], headers: dict[str, str] | None = None, instance: str | None = None
) -> Response:
    if instance is not None:
        body.setdefault("instance", instance)
    return Response(
        orjson.dumps(body), status_code=int(body["status"]), media_type=PROBLEM_JSON, headers=headers or None
    )


def internal_error_response(instance: str | None = None) -> Response:
    return problem_response(
        {
            "type": TYPE_PREFIX + "internal",
            "title": "Internal error",
            "status": 500,
            "detail": "the server failed to handle this request; the incident has been logged",
        },
        instance=instance,
    )


def _field_path(loc: tuple[Any, ...] | list[Any]) -> str:
    parts = [str(p) for p in loc if p not in ("body",)]
    return ".".join(parts) or "body"


def install_error_handlers(app: FastAPI) -> None:
    """Register the problem+json handlers on ``app``."""

    async def on_s2h_error(request: Request, exc: Exception) -> Response:
        rendered = problem_from_exception(exc)
        if rendered is None:  # pragma: no cover - registered only for S2HError
            return internal_error_response(request.url.path)
        body, headers = rendered
        if body["status"] >= 500:
            log.warning("%s %s -> %s %s", request.method, request.url.path, body["status"], body["title"])
        return problem_response(body, headers, request.url.path)

    async def on_validation_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, RequestValidationError)
        errors = []
        for err in exc.errors()[:20]:
            loc = err.get("loc", ())
            errors.append({"field": _field_path(loc), "message": str(err.get("msg", "invalid"))})
        first = errors[0] if errors else {"field": "body", "message": "invalid request"}
        detail = f"{first['field']}: {first['message']}"
        if len(errors) > 1:
            detail += f" (and {len(exc.errors()) - 1} more)"
        body = {
            "type": TYPE_PREFIX + "validation",
            "title": "Request validation failed",
            "status": 422,
            "detail": detail,
            "errors": errors,
        }
        return problem_response(body, instance=request.url.path)

    async def on_http_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, StarletteHTTPException)
        if isinstance(exc, BodyTooLarge):
            return problem_response(exc.problem(), {"Connection": "close"}, request.url.path)
        status = exc.status_code
        try:
            phrase = HTTPStatus(status).phrase
        except ValueError:
            phrase = "Error"
        detail = exc.detail if isinstance(exc.detail, str) else phrase
        body = {"type": TYPE_PREFIX + _slug(phrase), "title": phrase, "status": status, "detail": detail}
        if status == 405:
            body["detail"] = f"method {request.method} is not allowed on {request.url.path}"
        return problem_response(body, dict(exc.headers or {}), request.url.path)

    async def on_unexpected(request: Request, exc: Exception) -> Response:
        rendered = problem_from_exception(exc)
        if rendered is not None:
            body, headers = rendered
            return problem_response(body, headers, request.url.path)
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return internal_error_response(request.url.path)

    app.add_exception_handler(S2HError, on_s2h_error)
    app.add_exception_handler(RequestValidationError, on_validation_error)
    app.add_exception_handler(StarletteHTTPException, on_http_error)
    app.add_exception_handler(Exception, on_unexpected)
    for foreign in _foreign_error_classes():
        app.add_exception_handler(foreign, on_s2h_error)


def _foreign_error_classes() -> list[type[Exception]]:
    """Other packages' typed errors (``status`` + ``title``), rendered like ours when they reach a route."""
    classes: list[type[Exception]] = []
    try:
        from service.rigs.errors import RigError

        classes.append(RigError)
    except ImportError:  # pragma: no cover - the rigs package is always there
        pass
    try:
        from service.retarget import RetargetInputError  # type: ignore[attr-defined,unused-ignore]

        classes.append(RetargetInputError)
    except ImportError:
        pass
    return classes
