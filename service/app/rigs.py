"""Use cases on the rig registry: register an upload (parse, map, annotate once) and patch a rig's frames."""

from __future__ import annotations

from starlette.concurrency import run_in_threadpool

from service.core.errors import NotFound
from service.runtime.pool import Reservation, WorkerPool
from service.settings import Settings
from service.store import RigQuota, RigRow, Store

#: the media type a stored rig is served with, by format
MEDIA_TYPES = {
    "glb": "model/gltf-binary",
    "vrm": "model/gltf-binary",
    "gltf": "model/gltf+json",
    "fbx": "application/octet-stream",
}


async def register_rig(
    store: Store,
    pool: WorkerPool,
    settings: Settings,
    tenant: str,
    data: bytes,
    *,
    filename: str | None,
    name: str,
    reservation: Reservation | None = None,
) -> tuple[RigRow, bool]:
    """The stored rig for these bytes and whether it is new: the same bytes are registered once per tenant
    (the id is a keyed hash of them), a new upload is parsed, mapped and annotated by a worker. A new rig
    past the tenant's storage quota (``S2H_TENANT_MAX_RIGS`` / ``_MAX_STORED_MB``) is refused before the
    worker is asked, and again when it is stored (:class:`StorageQuotaExceeded`, 409)."""
    rig_id = await run_in_threadpool(store.rig_id, tenant, data)
    row = await run_in_threadpool(store.get_rig, tenant, rig_id)
    if row is not None:
        return row, False
    quota = RigQuota(settings.tenant_max_rigs, settings.tenant_max_stored_bytes)
    if quota != RigQuota():
        quota.check(*await run_in_threadpool(store.rig_usage, tenant), len(data))
    registered = await pool.run(
        "register",
        data,
        filename,
        settings.read_limits(),
        timeout_s=settings.request_timeout_s,
        tenant=tenant,
        reservation=reservation,
    )
    fmt = str(registered.get("format") or "glb")
    return await run_in_threadpool(
        lambda: store.put_rig(
            tenant,
            rig_id,
            name=name[:200],
            format=fmt,
            content=data,
            filename=filename,
            media_type=MEDIA_TYPES.get(fmt, "application/octet-stream"),
            record=registered["record"],
            quota=quota,
        )
    )


async def patch_rig(
    store: Store,
    pool: WorkerPool,
    settings: Settings,
    row: RigRow,
    overrides: dict[str, dict[str, float]],
) -> RigRow:
    """Rotate fingers' splay/bend axes about their twist axes (``{side: {finger: degrees}}``); the stored
    frames and the ETag change."""
    record = await pool.run(
        "override", row.record, overrides, timeout_s=settings.request_timeout_s, tenant=row.tenant
    )
    updated = await run_in_threadpool(store.update_rig_record, row.tenant, row.id, record)
    if updated is None:
        raise NotFound(f"no rig with id {row.id!r}")
    return updated
