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

from service.api.body import is_json
from service.core.errors import (
    INTERNAL_ERROR,
    PROBLEM_JSON,
    TYPE_PREFIX,
    PayloadTooLarge,
    S2HError,
    UnsupportedMediaType,
    problem_from_exception,
    shorten_problem,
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
    body = shorten_problem(body)  # no 100,000-character input echoed back in full
    return Response(
        orjson.dumps(body), status_code=int(body["status"]), media_type=PROBLEM_JSON, headers=headers or None
    )


def internal_error_response(instance: str | None = None) -> Response:
    return problem_response(dict(INTERNAL_ERROR), instance=instance)


#: the tags of the ``motion`` union (schemas.Motion) that pydantic puts into error locations, not sent
_MOTION_TAGS = ("tracks", "animation")


def _field_path(loc: tuple[Any, ...] | list[Any]) -> str:
    """The location as the client sent it: ``motion.rotations``, not ``body.motion.tracks.rotations``."""
    parts = [p for p in loc if p != "body"]
    for i in range(len(parts) - 1):
        if parts[i] == "motion" and parts[i + 1] in _MOTION_TAGS:
            del parts[i + 1]
            break
    return ".".join(str(p) for p in parts) or "body"


def _malformed_json(error: dict[str, Any], doc: Any) -> dict[str, Any]:
    """400 for a body that is not JSON at all, with the line and column where the parser stopped."""
    pos = next((p for p in error.get("loc", ())[1:] if isinstance(p, int)), None)
    reason = str((error.get("ctx") or {}).get("error", "invalid JSON"))
    body: dict[str, Any] = {"type": TYPE_PREFIX + "malformed-json", "title": "Malformed JSON", "status": 400}
    if isinstance(pos, int) and isinstance(doc, str):
        line = doc.count("\n", 0, pos) + 1
        column = pos - (doc.rfind("\n", 0, pos) + 1) + 1
        body["detail"] = f"the body is not valid JSON: {reason} at line {line}, column {column}"
        body.update(line=line, column=column, position=pos)
    else:
        body["detail"] = f"the body is not valid JSON: {reason}"
    return body


def _not_json(request: Request, errors: list[dict[str, Any]]) -> dict[str, Any] | None:
    """415 for a JSON endpoint's body sent with another content type (curl ``-d`` without a header sends
    ``application/x-www-form-urlencoded``): pydantic then reports the whole body as "not an object"."""
    content_type = request.headers.get("content-type")
    if is_json(content_type) or not any(tuple(e.get("loc", ())) == ("body",) for e in errors):
        return None
    if all(e.get("type") == "missing" for e in errors):
        return None  # no body at all: a 422 "body: Field required"
    media = content_type.split(";")[0].strip() if content_type else None
    sent = f"sent as {media!r}" if media else "sent without a Content-Type"
    return {
        "type": TYPE_PREFIX + UnsupportedMediaType.slug,
        "title": UnsupportedMediaType.title,
        "status": 415,
        "detail": f"this endpoint takes a JSON body, {sent}: send it with the header "
        "Content-Type: application/json (curl: -H 'Content-Type: application/json')",
    }


#: the validation errors a 422 lists
SHOWN_ERRORS = 20


def unwrapped_pose(body: Any) -> str | None:
    """The detail for a pose sent as ``{node: [x, y, z, w]}`` (the form of a pose file) instead of tracks."""
    motion = body.get("motion") if isinstance(body, dict) else None
    rotations = motion.get("rotations") if isinstance(motion, dict) else None
    if not isinstance(rotations, dict):
        return None
    for node, track in rotations.items():
        if isinstance(track, list) and track and all(_number(v) for v in track):
            return (
                f"motion.rotations[{node!r}] is one quaternion; each node takes a track, a list of frames "
                "[[x, y, z, w], ...]: send a single pose as one frame per node, "
                '{"fps": 30, "rotations": {node: [[x, y, z, w]], ...}}'
            )
    return None


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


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
        raw = list(exc.errors())
        bad_json = next((e for e in raw if e.get("type") == "json_invalid"), None)
        if bad_json is not None:
            return problem_response(_malformed_json(bad_json, exc.body), instance=request.url.path)
        wrong_type = _not_json(request, raw)
        if wrong_type is not None:
            return problem_response(wrong_type, instance=request.url.path)
        errors = []
        for err in raw[:SHOWN_ERRORS]:
            loc = err.get("loc", ())
            errors.append({"field": _field_path(loc), "message": str(err.get("msg", "invalid"))})
        first = errors[0] if errors else {"field": "body", "message": "invalid request"}
        detail = f"{first['field']}: {first['message']}"
        if len(errors) > 1:
            detail += f" (and {getattr(exc, 'total', len(raw)) - 1} more)"
        detail = getattr(exc, "hint", None) or unwrapped_pose(exc.body) or detail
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
        elif status == 404 and detail == phrase:  # no route at all
            path = request.url.path
            text = f"no route {request.method} {path}"
            if len(path) > 1 and path.endswith("/"):
                text += f": paths take no trailing slash ({path.rstrip('/')})"
            body["detail"] = text + "; GET / lists the ways in"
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
