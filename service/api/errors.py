"""The HTTP side of the problem+json errors (:mod:`service.core.errors`): responses and FastAPI handlers."""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response

from service.core.errors import (
    INTERNAL_ERROR,
    PROBLEM_JSON,
    TYPE_PREFIX,
    PayloadTooLarge,
    S2HError,
    problem_from_exception,
    slug,
)
from service.retarget.errors import RetargetInputError
from service.rigs.errors import RigError

log = logging.getLogger("s2h.errors")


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


def problem_response(
    body: dict[str, Any], headers: dict[str, str] | None = None, instance: str | None = None
) -> Response:
    if instance is not None:
        body.setdefault("instance", instance)
    return Response(
        orjson.dumps(body), status_code=int(body["status"]), media_type=PROBLEM_JSON, headers=headers or None
    )


def internal_error_response(instance: str | None = None) -> Response:
    return problem_response(dict(INTERNAL_ERROR), instance=instance)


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
        body = {"type": TYPE_PREFIX + slug(phrase), "title": phrase, "status": status, "detail": detail}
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
    return [RigError, RetargetInputError]
