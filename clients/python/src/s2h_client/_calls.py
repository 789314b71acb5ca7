"""What each operation sends and how its answer is read, shared by the sync and async clients.

Each operation is a :class:`Call` (method, path, body, whether it may be retried); the clients only differ in
how they send it and how they sleep.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal
from urllib.parse import quote

import httpx
from pydantic import BaseModel

from s2h_client._models import (
    FingerOverride,
    Job,
    Landmarks,
    Motion,
    RetargetResult,
    Rig,
    Side,
    dump_landmarks,
    dump_motion,
)
from s2h_client._options import RetargetFields, RetargetOptions, resolve

Accept = Literal["json", "glb"]
RigRef = str | Rig
JobRef = str | Job
FileSource = str | os.PathLike[str] | bytes
MotionLike = Motion | Mapping[str, Any]

MEDIA = {"json": "application/json", "glb": "model/gltf-binary"}
_EXTENSIONS = {".glb": "model/gltf-binary", ".vrm": "model/gltf-binary", ".gltf": "model/gltf+json"}


@dataclass
class Call:
    method: str
    path: str
    idempotent: bool
    ok: tuple[int, ...] = (200,)
    json: Any = None
    files: Any = None
    data: dict[str, str] | None = None
    headers: dict[str, str] = field(default_factory=dict)

    def request_kwargs(self) -> dict[str, Any]:
        kwargs: dict[str, Any] = {"headers": self.headers}
        if self.json is not None:
            kwargs["json"] = self.json
        if self.files is not None:
            kwargs["files"] = self.files
        if self.data is not None:
            kwargs["data"] = self.data
        return kwargs


def _id(ref: RigRef | JobRef) -> str:
    value = ref.id if isinstance(ref, BaseModel) else ref
    if not isinstance(value, str) or not value:
        raise TypeError(f"expected an id or a model with an id, got {ref!r}")
    return quote(value, safe="")


def _sniff(data: bytes, filename: str | None) -> tuple[str, str]:
    """``(filename, media type)`` for an upload: by extension, else by the first bytes."""
    if filename:
        ext = os.path.splitext(filename)[1].lower()
        return filename, _EXTENSIONS.get(ext, "application/octet-stream")
    if data[:4] == b"glTF":
        return "rig.glb", "model/gltf-binary"
    if data.lstrip()[:1] == b"{":
        return "rig.gltf", "model/gltf+json"
    return "rig.fbx", "application/octet-stream"


def read_file(file: FileSource, filename: str | None) -> tuple[bytes, str | None]:
    if isinstance(file, bytes | bytearray | memoryview):
        return bytes(file), filename
    path = Path(file)
    return path.read_bytes(), filename or path.name


def register_rig(data: bytes, filename: str | None, name: str | None) -> Call:
    # Idempotent: the id is derived from the bytes, a re-upload answers 200 with the same rig.
    filename, media = _sniff(data, filename)
    return Call(
        "POST",
        "/v1/rigs",
        idempotent=True,
        ok=(200, 201),
        files={"file": (filename, data, media)},
        data={"name": name} if name is not None else None,
    )


def get_rig(rig: RigRef) -> Call:
    return Call("GET", f"/v1/rigs/{_id(rig)}", idempotent=True)


def get_rig_file(rig: RigRef) -> Call:
    return Call("GET", f"/v1/rigs/{_id(rig)}/file", idempotent=True)


def list_rigs() -> Call:
    return Call("GET", "/v1/rigs", idempotent=True)


def delete_rig(rig: RigRef) -> Call:
    return Call("DELETE", f"/v1/rigs/{_id(rig)}", idempotent=True, ok=(204,))


def patch_rig(
    rig: RigRef,
    overrides: Mapping[Side, Mapping[str, float | FingerOverride | Mapping[str, float]]],
    if_match: str | None,
) -> Call:
    body: dict[str, dict[str, dict[str, float]]] = {}
    for side, fingers in overrides.items():
        body[side] = {}
        for finger, value in fingers.items():
            if isinstance(value, FingerOverride):
                body[side][finger] = value.model_dump()
            elif isinstance(value, Mapping):
                body[side][finger] = dict(value)
            else:
                body[side][finger] = {"splay_rotation_deg": float(value)}
    headers = {"If-Match": if_match} if if_match else {}
    return Call("PATCH", f"/v1/rigs/{_id(rig)}", idempotent=False, json={"overrides": body}, headers=headers)


def retarget_body(
    source_rig: RigRef | Landmarks,
    target_rig: RigRef,
    motion: MotionLike | None,
    options: RetargetOptions | None,
    fields: RetargetFields,
) -> dict[str, Any]:
    """The body of ``POST /v1/retarget`` and ``POST /v1/jobs``: ``options`` with ``fields`` applied on top.
    A :class:`Landmarks` source is sent as ``source_landmarks``, with no motion."""
    target = {"target_rig": target_rig.id if isinstance(target_rig, Rig) else target_rig}
    if isinstance(source_rig, Landmarks):
        if motion is not None:
            raise TypeError("landmarks are the motion: pass a Landmarks source without a motion")
        return {**target, "source_landmarks": dump_landmarks(source_rig), **resolve(options, fields).body()}
    if motion is None:
        raise TypeError("a source rig needs a motion (or pass a Landmarks source instead of the rig)")
    return {
        "source_rig": source_rig.id if isinstance(source_rig, Rig) else source_rig,
        **target,
        "motion": dump_motion(motion),
        **resolve(options, fields).body(),
    }


def _accept(accept: Accept) -> dict[str, str]:
    if accept not in MEDIA:
        raise ValueError(f"accept must be 'json' or 'glb', not {accept!r}")
    return {"Accept": MEDIA[accept]}


def retarget(body: dict[str, Any], accept: Accept) -> Call:
    return Call("POST", "/v1/retarget", idempotent=False, json=body, headers=_accept(accept))


def submit_job(body: dict[str, Any], idempotency_key: str | None) -> Call:
    # With an Idempotency-Key the service answers a repeated submission with the job it already created,
    # so the call may be retried.
    key = idempotency_key or uuid.uuid4().hex
    return Call("POST", "/v1/jobs", idempotent=True, ok=(202,), json=body, headers={"Idempotency-Key": key})


def get_job(job: JobRef) -> Call:
    return Call("GET", f"/v1/jobs/{_id(job)}", idempotent=True)


def job_result(job: JobRef, accept: Accept) -> Call:
    return Call("GET", f"/v1/jobs/{_id(job)}/result", idempotent=True, headers=_accept(accept))


# -- reading answers ---------------------------------------------------------------------------------------
def rig(response: httpx.Response) -> Rig:
    return Rig.model_validate_json(response.content)


def rigs(response: httpx.Response) -> list[Rig]:
    body = response.json()
    return [Rig.model_validate(item) for item in body["data"]]


def job(response: httpx.Response) -> Job:
    return Job.model_validate_json(response.content)


def result(response: httpx.Response, accept: Accept) -> RetargetResult | bytes:
    if accept == "glb":
        return response.content
    return RetargetResult.model_validate_json(response.content)
