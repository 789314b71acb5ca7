"""The messages of ``/v1/stream`` (docs/api.md, "Live stream"): the first message (:class:`StreamStart`,
pydantic) and the frames (:func:`parse_frame`: plain JSON, nothing per float), and the close codes."""

from __future__ import annotations

from typing import Any, Literal

import orjson
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from service.api.schemas import Mode, Side
from service.app.stream import StreamRequest
from service.core.errors import S2HError

#: close codes: 1008 a missing or bad API key, 1009 a message over S2H_STREAM_MAX_MESSAGE_KB, 1003 a binary
#: message; otherwise 4000 + the problem's HTTP status (4400 a malformed message, 4404 an unknown rig, 4408
#: idle, 4422 a stream that cannot be retargeted, 4429 too many streams, 4503 no worker)
POLICY, TOO_BIG, UNSUPPORTED = 1008, 1009, 1003
IDLE = 4408


def close_code(status: int) -> int:
    """The close code of a problem with HTTP ``status`` (4000 + status; 401 is 1008)."""
    return POLICY if status == 401 else 4000 + status


class StreamError(S2HError):
    """A message the stream cannot take (4400)."""

    status, title, slug = 400, "Bad stream message", "bad-stream-message"


class UpgradeRequired(S2HError):
    """A plain HTTP request to ``/v1/stream`` (426): it is a WebSocket."""

    status, title, slug = 426, "Upgrade required", "websocket-required"

    def __init__(self) -> None:
        super().__init__(
            "/v1/stream is a WebSocket: connect with ws:// (wss:// behind TLS) and send the first message "
            '{"target_rig", "source", "fps"} (docs/api.md, "Live stream")',
            headers={"Upgrade": "websocket", "Connection": "Upgrade"},
        )


class RigSource(BaseModel):
    model_config = ConfigDict(extra="forbid")
    rig: str = Field(min_length=1, max_length=128, description="id of the source rig")


class LandmarkSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")
    layout: Literal["mediapipe-21", "webxr-25"]
    side: Side


class LandmarkSource(BaseModel):
    model_config = ConfigDict(extra="forbid")
    landmarks: LandmarkSpec


class StreamStart(BaseModel):
    """The first message: ``{"target_rig", "source": {"rig"} | {"landmarks": {"layout", "side"}}, "fps",
    "mode", "hands", "score_every", "api_key"?}`` and the decode switches of ``POST /v1/retarget``."""

    model_config = ConfigDict(extra="forbid")
    target_rig: str = Field(min_length=1, max_length=128)
    source: RigSource | LandmarkSource
    fps: float = Field(gt=0, le=1000)
    mode: Mode = "asrn"
    hands: dict[Side, Side] | None = None
    anatomical_clamp: bool = True
    keep_contacts: bool = True
    semantic_refinement: bool = True
    score_every: int = Field(default=0, ge=0, le=1_000_000)
    api_key: str | None = Field(default=None, max_length=1024)

    @model_validator(mode="before")
    @classmethod
    def _source_hint(cls, data: Any) -> Any:
        if isinstance(data, dict) and "source" not in data and ("source_rig" in data or "landmarks" in data):
            raise ValueError(
                'the source goes in "source": {"rig": "<id>"} or {"landmarks": {"layout", "side"}}'
            )
        return data

    def request(self) -> StreamRequest:
        source = self.source
        return StreamRequest(
            target_rig=self.target_rig,
            fps=self.fps,
            source_rig=source.rig if isinstance(source, RigSource) else None,
            landmarks=(source.landmarks.layout, source.landmarks.side)
            if isinstance(source, LandmarkSource)
            else None,
            mode=self.mode,
            hands=None if self.hands is None else {str(k): str(v) for k, v in self.hands.items()},
            anatomical_clamp=self.anatomical_clamp,
            keep_contacts=self.keep_contacts,
            semantic_refinement=self.semantic_refinement,
            score_every=self.score_every,
        )


def _json(text: str, what: str) -> Any:
    try:
        return orjson.loads(text)
    except orjson.JSONDecodeError as exc:
        raise StreamError(f"{what} is not JSON ({exc}); send one JSON object per message") from None


def parse_start(text: str) -> StreamStart:
    """The first message, or :class:`StreamError` naming the field and the fix."""
    data = _json(text, "the first message")
    try:
        return StreamStart.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "the message"
        raise StreamError(
            f'first message: {where}: {first["msg"]}; it is {{"target_rig", "source": {{"rig": id}} | '
            '{"landmarks": {"layout", "side"}}, "fps", "mode", "hands"} (docs/api.md, "Live stream")'
        ) from None


def parse_frame(text: str) -> tuple[int, dict[str, Any]]:
    """A frame message: ``(seq, {"rotations": {...}} | {"positions": [...]})``; the values are checked by the
    worker. :class:`StreamError` for anything that is not such an object."""
    data = _json(text, "a frame")
    if not isinstance(data, dict):
        raise StreamError('a frame must be a JSON object {"seq": n, "rotations" | "positions": ...}')
    seq = data.get("seq")
    if not isinstance(seq, int) or isinstance(seq, bool):
        raise StreamError(f'a frame needs an integer "seq" (got {seq!r:.40}); number the frames 0, 1, 2, ...')
    rotations, positions = data.get("rotations"), data.get("positions")
    if (rotations is None) == (positions is None):
        raise StreamError(
            f'frame {seq}: send exactly one of "rotations" ({{node: [x, y, z, w]}}, a rig source) and '
            '"positions" ([[x, y, z], ...], a landmark source)'
        )
    if rotations is not None:
        if not isinstance(rotations, dict):
            raise StreamError(f'frame {seq}: "rotations" must be an object {{node: [x, y, z, w]}}')
        return seq, {"rotations": rotations}
    if not isinstance(positions, list):
        raise StreamError(f'frame {seq}: "positions" must be a list of [x, y, z]')
    return seq, {"positions": positions}
