"""Fast parsing of retarget request bodies (``POST /v1/retarget``, ``POST /v1/jobs``).

A 3000-frame two-hand motion is ≈ 7.5 MB of JSON (≈ 360,000 floats). Declared as a pydantic body, FastAPI
parses it with the stdlib ``json``, pydantic validates every float, ``model_dump`` rebuilds the lists and the
lists are pickled to the worker: server work of the order of the network's own time on a long clip, all of
it before the pipeline starts (CHANGELOG.md).
Here instead:

1. the raw body is parsed with orjson (with the cyclic garbage collector paused: a JSON document has no
   cycles, and the ≈ 100,000 small lists would otherwise trigger repeated full collections, ≈ 60 % of the
   parse time);
2. each rotation track becomes one numpy array; tracks must be numeric ``(T, 4)`` arrays with the same T,
   finite and non-zero — the checks ``MotionTracks`` makes;
3. the small envelope (everything but the floats: rig ids, mode, fps, flags, node names, ...) is validated by
   the same pydantic model, ``RetargetRequest``, with one placeholder frame per node, and dumped as today, so
   every field, present or future, reaches the worker without a hand-picked list.

Anything the fast path does not accept as valid — a JSON syntax orjson refuses (``NaN``, ...), another content
type, a non-numeric or ragged track, a NaN, a bad envelope field — is handed to :func:`reference_parse`, which
does exactly what FastAPI does for a declared ``body: RetargetRequest`` parameter (stdlib ``json``, pydantic
on the whole body, errors located under ``body``). So invalid requests get the same ``422``/``400``
problems as before, field for field; only valid requests take the fast path, and for those both paths
give the same motion (``tests/api/test_fast_body.py`` checks both).
"""

from __future__ import annotations

import email.message
import json
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import orjson
from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute
from pydantic import ValidationError

from service.api.schemas import RetargetRequest
from service.retarget.landmarks import POINTS, positions_array
from service.runtime.gcpause import gc_paused

#: bodies from this size on are parsed in the parser process (orjson holds the GIL: ≈ 40 ms per MiB of
#: frames, which on the event loop would stall every other request, ``/healthz`` included)
OFFLOAD_BYTES = 1 << 20

#: one valid frame: what each track is replaced by while pydantic validates the envelope
_PLACEHOLDER_FRAME = [0.0, 0.0, 0.0, 1.0]
#: numpy dtype kinds pydantic's lax ``float`` accepts the same way (float, int, unsigned, bool → 1.0/0.0)
_NUMERIC_KINDS = frozenset("fiub")

#: the requestBody FastAPI writes for a declared ``body: RetargetRequest`` (the OpenAPI stays identical)
OPENAPI_BODY: dict[str, Any] = {
    "requestBody": {
        "content": {"application/json": {"schema": {"$ref": "#/components/schemas/RetargetRequest"}}},
        "required": True,
    }
}


@dataclass
class RetargetBody:
    """A validated retarget request.

    ``request`` is ``RetargetRequest.model_dump(mode="json", exclude_none=True)`` except that, for a
    ``{"fps", "rotations"}`` motion, ``request["motion"]["rotations"]`` maps node names to float64 ``(T, 4)``
    arrays, and ``request["source_landmarks"]["positions"]`` is one float64 ``(T, P, 3)`` array (NaN
    throughout for a null frame). ``nodes`` and ``frames`` are those of the tracks (``None`` for an
    ``{"animation"}`` motion; landmarks: ``None`` and T).
    """

    request: dict[str, Any]
    nodes: int | None
    frames: int | None

    @property
    def mode(self) -> str:
        return str(self.request.get("mode", "asrn"))

    def json_request(self) -> dict[str, Any]:
        """The request with plain lists instead of arrays (what ``model_dump(mode="json")`` gave)."""
        landmarks = self.request.get("source_landmarks")
        if landmarks is not None:
            return {**self.request, "source_landmarks": {**landmarks, "positions": positions_list(landmarks)}}
        motion = self.request.get("motion", {})
        rotations = motion.get("rotations")
        if not isinstance(rotations, dict):
            return self.request
        with gc_paused():
            lists = {name: np.asarray(q).tolist() for name, q in rotations.items()}
        return {**self.request, "motion": {**motion, "rotations": lists}}


class OffloadParser(Protocol):
    """What parses big bodies off the event loop (:class:`service.api.body_process.BodyParser`)."""

    async def parse(
        self, raw: bytes, content_type: str | None, *, max_frames: int | None, sync: bool
    ) -> RetargetBody: ...


async def retarget_body(
    request: Request, parser: OffloadParser | None = None, *, max_frames: int | None = None, sync: bool = True
) -> RetargetBody:
    """Read and validate the body of ``request`` (raises what FastAPI would raise for an invalid one).

    With a ``parser``, a body of :data:`OFFLOAD_BYTES` or more is parsed in its
    process, off the event loop, and one of more than ``max_frames`` frames is refused there (413) instead
    of being sent back."""
    raw = await request.body()
    content_type = request.headers.get("content-type")
    if parser is not None and len(raw) >= OFFLOAD_BYTES:
        return await parser.parse(raw, content_type, max_frames=max_frames, sync=sync)
    return parse_body(raw, content_type)


def parse_body(raw: bytes, content_type: str | None) -> RetargetBody:
    """The validated body: the fast path, else the reference path (which raises for an invalid one)."""
    fast = parse_fast(raw, content_type)
    if fast is not None:
        return fast
    return _from_model(reference_parse(raw, content_type))


def is_json(content_type: str | None) -> bool:
    """FastAPI's test: ``application/json`` or ``application/*+json`` (no content type: not JSON)."""
    if not content_type:
        return False
    message = email.message.Message()
    message["content-type"] = content_type
    if message.get_content_maintype() != "application":
        return False
    subtype = message.get_content_subtype()
    return subtype == "json" or subtype.endswith("+json")


def parse_fast(raw: bytes, content_type: str | None) -> RetargetBody | None:
    """The validated body, or ``None`` when the body is not plainly valid (the reference path decides)."""
    if not raw or not is_json(content_type):
        return None
    arrays: dict[str, np.ndarray] | None = None
    with gc_paused():
        try:
            data = orjson.loads(raw)
        except orjson.JSONDecodeError:
            return None
        if not isinstance(data, dict):
            return None
        motion = data.get("motion")
        envelope = data
        landmarks = data.get("source_landmarks")
        positions: np.ndarray | None = None
        if isinstance(landmarks, dict) and "positions" in landmarks:
            parsed = _positions(landmarks["positions"])
            if parsed is None:
                return None
            positions, placeholder = parsed
            envelope = {**data, "source_landmarks": {**landmarks, "positions": placeholder}}
        elif isinstance(motion, dict) and "animation" not in motion:
            tracks = motion.get("rotations")
            if not isinstance(tracks, dict) or not tracks:
                return None
            arrays = _tracks(tracks)
            if arrays is None:
                return None
            # the tracks are checked: pydantic sees one placeholder frame of one node (its only other
            # checks on `rotations` are "an object" and "not empty")
            first = next(iter(tracks))
            envelope = {**data, "motion": {**motion, "rotations": {first: [_PLACEHOLDER_FRAME]}}}
            del tracks
        # free the parsed lists while the collector is paused, or its next run scans them all once more
        del data, motion, landmarks
    try:
        model = RetargetRequest.model_validate(envelope)
    except ValidationError:
        return None
    request = model.model_dump(mode="json", exclude_none=True)
    if positions is not None:
        request["source_landmarks"]["positions"] = positions
        return RetargetBody(request, None, positions.shape[0])
    if arrays is None:
        return RetargetBody(request, None, None)
    request["motion"]["rotations"] = arrays
    return RetargetBody(request, len(arrays), next(iter(arrays.values())).shape[0])


def _tracks(tracks: dict[str, Any]) -> dict[str, np.ndarray] | None:
    """Each track as a float64 ``(T, 4)`` array (views of one ``(nodes, T, 4)`` block), or ``None`` if any
    is not what ``MotionTracks`` accepts (not a list of T lists of 4 numbers, T unequal, NaN, zero)."""
    values = list(tracks.values())
    if not all(isinstance(track, list) and track for track in values):
        return None
    try:
        q = np.array(values)
    except (ValueError, TypeError):  # ragged
        return None
    if q.dtype.kind not in _NUMERIC_KINDS or q.ndim != 3 or q.shape[2] != 4:
        return None
    q = q.astype(np.float64, copy=False)
    if not np.isfinite(q).all() or (np.einsum("nti,nti->nt", q, q) < 1e-12).any():
        return None
    return dict(zip(tracks, q, strict=True))


def _positions(frames: Any) -> tuple[np.ndarray, list[Any]] | None:
    """Landmark frames as one float64 ``(T, P, 3)`` array (NaN for a null frame) and a one-frame placeholder
    for pydantic (the first tracked frame's shape, so that the layout's point count is checked), or ``None``
    when they are not what ``SourceLandmarks`` accepts (not lists of P lists of 3 finite numbers, P unequal,
    no tracked frame at all: the reference path names the problem)."""
    if not isinstance(frames, list) or not frames:
        return None
    tracked = [t for t, frame in enumerate(frames) if frame is not None]
    if not tracked or not all(isinstance(frames[t], list) and frames[t] for t in tracked):
        return None
    try:
        block = np.array([frames[t] for t in tracked])
    except (ValueError, TypeError):  # ragged
        return None
    if block.dtype.kind not in _NUMERIC_KINDS or block.ndim != 3 or block.shape[2] != 3:
        return None
    block = block.astype(np.float64, copy=False)
    if not np.isfinite(block).all():
        return None
    out = np.full((len(frames), *block.shape[1:]), np.nan)
    out[tracked] = block
    return out, [[[0.0, 0.0, 0.0]] * block.shape[1]]


def positions_list(landmarks: dict[str, Any]) -> list[Any]:
    """``source_landmarks.positions`` as JSON lists (null for a missing frame), from the array or lists."""
    positions = landmarks["positions"]
    if not isinstance(positions, np.ndarray):
        return list(positions)
    with gc_paused():
        return [frame.tolist() if np.isfinite(frame).all() else None for frame in positions]


def reference_parse(raw: bytes, content_type: str | None) -> RetargetRequest:
    """What FastAPI does for ``body: RetargetRequest``: stdlib ``json`` for JSON content types, pydantic on
    the result, ``RequestValidationError`` with locations under ``body`` (422), or 400 when the bytes are
    not text at all."""
    body: Any = None
    missing = not raw
    try:
        if not missing:
            body = json.loads(raw) if is_json(content_type) else raw
    except json.JSONDecodeError as exc:
        raise RequestValidationError(
            [
                {
                    "type": "json_invalid",
                    "loc": ("body", exc.pos),
                    "msg": "JSON decode error",
                    "input": {},
                    "ctx": {"error": exc.msg},
                }
            ],
            body=exc.doc,
        ) from exc
    except Exception as exc:  # e.g. bytes that are no UTF-8/16/32 text
        raise HTTPException(status_code=400, detail="There was an error parsing the body") from exc
    if missing:
        raise RequestValidationError(
            [{"type": "missing", "loc": ("body",), "msg": "Field required", "input": None}]
        )
    try:
        return RetargetRequest.model_validate(body, from_attributes=True)
    except ValidationError as exc:
        errors = [{**e, "loc": ("body", *e["loc"])} for e in exc.errors(include_url=False)]
        raise RequestValidationError(errors, body=body) from None


def _from_model(model: RetargetRequest) -> RetargetBody:
    """A body the reference path accepted (e.g. stdlib-only JSON): same form as the fast path's."""
    request = model.model_dump(mode="json", exclude_none=True)
    landmarks = request.get("source_landmarks")
    if landmarks is not None:
        landmarks["positions"] = positions_array(landmarks["positions"], POINTS[landmarks["layout"]])
        return RetargetBody(request, None, len(landmarks["positions"]))
    rotations = request.get("motion", {}).get("rotations")
    if not isinstance(rotations, dict):
        return RetargetBody(request, None, None)
    arrays = {name: np.asarray(q, dtype=np.float64) for name, q in rotations.items()}
    request["motion"]["rotations"] = arrays
    return RetargetBody(request, len(arrays), next(iter(arrays.values())).shape[0])


def document_request_bodies(app: FastAPI) -> None:
    """Put ``RetargetRequest`` (and the models it uses) into ``app``'s OpenAPI components.

    The routes that parse their body with :func:`retarget_body` declare it through ``openapi_extra``
    (:data:`OPENAPI_BODY`), which FastAPI copies into the operation but does not follow to the components;
    this adds the component schemas exactly as FastAPI writes them for a declared ``body: RetargetRequest``
    (they are taken from a one-route document FastAPI generates for such a declaration).
    """
    generate = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema:
            return app.openapi_schema
        schema = generate()
        components = schema.setdefault("components", {}).setdefault("schemas", {})
        for name, definition in _body_components().items():
            components.setdefault(name, definition)
        app.openapi_schema = schema
        return schema

    app.openapi = openapi  # type: ignore[method-assign]


def _body_components() -> dict[str, Any]:
    async def declared(body: RetargetRequest) -> None:  # pragma: no cover - documentation only
        return None

    route = APIRoute("/", declared, methods=["POST"])
    document = get_openapi(title="bodies", version="0", routes=[route])
    components: dict[str, Any] = document.get("components", {}).get("schemas", {})
    # FastAPI's own validation-error schemas come with any declared body; the app documents its own 422s
    return {k: v for k, v in components.items() if k not in ("HTTPValidationError", "ValidationError")}
