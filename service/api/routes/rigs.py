"""``/v1/rigs``: register (upload), list, read, download the original, correct (PATCH), delete."""

from __future__ import annotations

import re
from typing import Any

import orjson
from fastapi import APIRouter, Header, Query, Request, Response
from starlette.datastructures import UploadFile

from service.api.deps import MetricsDep, PoolDep, SettingsDep, StoreDep, TenantDep, in_thread
from service.api.schemas import Problem, Rig, RigList, RigPatch
from service.api.views import rig_view
from service.app.rigs import MEDIA_TYPES, patch_rig, register_rig
from service.core.errors import BadRequest, NotFound, S2HError, UnsupportedMediaType

router = APIRouter(prefix="/v1/rigs", tags=["rigs"])

RAW_TYPES = {"model/gltf-binary", "model/gltf+json", "application/octet-stream", "application/json"}
_ID = re.compile(r"^[0-9a-f]{64}$")

PROBLEMS: dict[int | str, dict[str, Any]] = {
    code: {"model": Problem, "content": {"application/problem+json": {}}}
    for code in (400, 401, 404, 409, 413, 415, 422, 429, 503)
}

_UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "description": "the rig file: multipart/form-data with a part `file` (and optional field `name`), or "
        "the raw bytes (GLB, glTF with embedded data: buffers, VRM 0.x/1.0, FBX)",
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {"type": "string", "format": "binary"},
                        "name": {"type": "string", "maxLength": 200},
                    },
                }
            },
            "model/gltf-binary": {"schema": {"type": "string", "format": "binary"}},
            "model/gltf+json": {"schema": {"type": "string", "format": "binary"}},
            "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
        },
    }
}


class PreconditionFailed(S2HError):
    status, title, slug = 412, "Precondition failed", "precondition-failed"


def _json(body: Any, status: int = 200, headers: dict[str, str] | None = None) -> Response:
    return Response(orjson.dumps(body), status_code=status, media_type="application/json", headers=headers)


def _filename_from_disposition(value: str | None) -> str | None:
    if not value:
        return None
    match = re.search(r'filename="?([^";]+)"?', value)
    return match.group(1) if match else None


async def _read_upload(request: Request) -> tuple[bytes, str | None, str | None, str]:
    """``(bytes, filename, name, media type)`` from a multipart or raw upload."""
    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if content_type == "multipart/form-data":
        async with request.form(max_files=1, max_fields=4) as form:
            part = form.get("file")
            if not isinstance(part, UploadFile):
                raise BadRequest("the multipart body needs a file part named 'file'")
            data = await part.read()
            name = form.get("name")
            return data, part.filename, name if isinstance(name, str) else None, part.content_type or ""
    if content_type in RAW_TYPES:
        chunks = [chunk async for chunk in request.stream()]
        return (
            b"".join(chunks),
            _filename_from_disposition(request.headers.get("content-disposition")),
            None,
            content_type,
        )
    raise UnsupportedMediaType(
        "upload the rig as multipart/form-data (part 'file') or as a raw model/gltf-binary, model/gltf+json "
        f"or application/octet-stream body, not {content_type or 'a body without Content-Type'}"
    )


def _default_name(filename: str | None) -> str:
    if filename:
        base = re.split(r"[\\/]", filename)[-1]
        stem = base.rsplit(".", 1)[0] if "." in base else base
        if stem:
            return stem[:200]
    return "rig"


def _etag_matches(header: str | None, etag: str) -> bool:
    if header is None:
        return False
    tags = [t.strip() for t in header.split(",")]
    return "*" in tags or any(t.removeprefix("W/") == etag for t in tags)


async def _row(store: Any, tenant: str, rig_id: str) -> Any:
    row = await in_thread(store.get_rig, tenant, rig_id) if _ID.match(rig_id) else None
    if row is None:
        raise NotFound(f"no rig with id {rig_id!r}")
    return row


@router.post(
    "",
    status_code=201,
    response_model=Rig,
    responses={200: {"model": Rig, "description": "the same bytes were already registered"}, **PROBLEMS},
    openapi_extra=_UPLOAD_BODY,
    summary="Register a rig",
)
async def create_rig(
    request: Request,
    tenant: TenantDep,
    store: StoreDep,
    pool: PoolDep,
    settings: SettingsDep,
    metrics: MetricsDep,
    name: str | None = Query(default=None, max_length=200, description="display name (raw uploads)"),
) -> Response:
    """Upload and register a rig: parse, hand mapping, TBS annotation and shape parameters happen once, here.

    ``201`` for a new rig, ``200`` when the same bytes are already registered for this tenant (same id).
    """
    with pool.reserve(tenant) as place:  # refuse before receiving a body we could not register now
        data, filename, form_name, _ = await _read_upload(request)
        if not data:
            raise BadRequest("the upload is empty")
        row, created = await register_rig(
            store,
            pool,
            settings,
            tenant,
            data,
            filename=filename,
            name=form_name or name or _default_name(filename),
            reservation=place,
        )
    if created:
        metrics.rigs_registered.inc()
    headers = {"Location": f"/v1/rigs/{row.id}", "ETag": row.etag}
    return _json(rig_view(row), 201 if created else 200, headers)


@router.get("", response_model=RigList, responses=PROBLEMS, summary="List this tenant's rigs")
async def list_rigs(tenant: TenantDep, store: StoreDep) -> Response:
    rows = await in_thread(store.list_rigs, tenant)
    return _json({"data": [rig_view(r) for r in rows], "count": len(rows)})


@router.get(
    "/{rig_id}",
    response_model=Rig,
    responses={304: {"description": "If-None-Match matched the current ETag"}, **PROBLEMS},
    summary="Read a rig",
)
async def read_rig(
    rig_id: str,
    tenant: TenantDep,
    store: StoreDep,
    if_none_match: str | None = Header(default=None),
) -> Response:
    row = await _row(store, tenant, rig_id)
    if _etag_matches(if_none_match, row.etag):
        return Response(status_code=304, headers={"ETag": row.etag})
    return _json(rig_view(row), headers={"ETag": row.etag})


@router.get(
    "/{rig_id}/file",
    responses={
        200: {
            "description": "the original upload, byte for byte",
            "content": {
                t: {"schema": {"type": "string", "format": "binary"}}
                for t in sorted(set(MEDIA_TYPES.values()))
            },
        },
        **PROBLEMS,
    },
    response_class=Response,
    summary="Download the original upload",
)
async def read_rig_file(rig_id: str, tenant: TenantDep, store: StoreDep) -> Response:
    row = await _row(store, tenant, rig_id)
    stored = await in_thread(store.get_rig_file, tenant, rig_id)
    if stored is None:
        raise NotFound(f"no rig with id {rig_id!r}")
    data, media_type, filename = stored
    ext = {"glb": "glb", "vrm": "vrm", "gltf": "gltf", "fbx": "fbx"}.get(row.format, "bin")
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", _default_name(filename))
    return Response(
        data,
        media_type=media_type,
        headers={
            "Content-Disposition": f'attachment; filename="{safe}.{ext}"',
            "ETag": f'"{row.content_sha256[:32]}"',
        },
    )


@router.patch(
    "/{rig_id}",
    response_model=Rig,
    responses={412: {"model": Problem, "content": {"application/problem+json": {}}}, **PROBLEMS},
    summary="Correct a finger's twist-bend-splay frame",
)
async def update_rig(
    rig_id: str,
    patch: RigPatch,
    tenant: TenantDep,
    store: StoreDep,
    pool: PoolDep,
    settings: SettingsDep,
    if_match: str | None = Header(default=None),
) -> Response:
    """Rotate a finger's splay/bend axes about its twist axis.

    The stored frames, the ETag and later retargets change accordingly.
    """
    row = await _row(store, tenant, rig_id)
    if if_match is not None and not _etag_matches(if_match, row.etag):
        raise PreconditionFailed("the rig changed since the ETag given in If-Match")
    overrides: dict[str, dict[str, float]] = {
        side: {finger: o.splay_rotation_deg for finger, o in fingers.items()}
        for side, fingers in patch.overrides.items()
    }
    updated = await patch_rig(store, pool, settings, row, overrides)
    return _json(rig_view(updated), headers={"ETag": updated.etag, "Location": f"/v1/rigs/{rig_id}"})


@router.delete(
    "/{rig_id}", status_code=204, response_class=Response, responses=PROBLEMS, summary="Delete a rig"
)
async def delete_rig(rig_id: str, tenant: TenantDep, store: StoreDep) -> Response:
    if not _ID.match(rig_id) or not await in_thread(store.delete_rig, tenant, rig_id):
        raise NotFound(f"no rig with id {rig_id!r}")
    return Response(status_code=204)
