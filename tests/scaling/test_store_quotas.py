"""Storage quotas and idempotency-key expiry on both backends (SQLite in a temp dir, a real PostgreSQL)."""

from __future__ import annotations

import time

import pytest

from service.core.errors import StorageQuotaExceeded
from service.store import RigQuota, Store


def _put(store: Store, tenant: str, content: bytes, quota: RigQuota) -> bool:
    rig_id = store.rig_id(tenant, content)
    _, created = store.put_rig(
        tenant,
        rig_id,
        name="hand",
        format="glb",
        content=content,
        filename=None,
        media_type="model/gltf-binary",
        record={"version": 1},
        quota=quota,
    )
    return created


def test_rig_count_and_bytes_quotas(store: Store) -> None:
    count = RigQuota(max_rigs=2)
    assert _put(store, "a", b"one", count) and _put(store, "a", b"two", count)
    assert not _put(store, "a", b"one", count)  # a re-upload of a stored rig is not a new one
    with pytest.raises(StorageQuotaExceeded) as refused:
        _put(store, "a", b"three", count)
    assert refused.value.extensions == {"quota": "rigs", "limit": 2, "used": 2}
    assert _put(store, "b", b"three", count)  # another tenant's quota
    store.delete_rig("a", store.rig_id("a", b"two"))  # deleting frees it
    assert _put(store, "a", b"three", count)
    assert store.rig_usage("a") == (2, len(b"one") + len(b"three"))

    size = RigQuota(max_bytes=10)
    assert _put(store, "c", b"12345678", size)
    with pytest.raises(StorageQuotaExceeded) as refused:
        _put(store, "c", b"abc", size)
    assert refused.value.extensions == {"quota": "stored-bytes", "limit": 10, "used": 8}
    assert _put(store, "c", b"ab", size)
    assert store.rig_usage("c") == (2, 10)


def test_idempotency_keys_expire(store: Store) -> None:
    first = store.create_job("a", {"x": 1}, max_active=9, idempotency_key="k", idempotency_ttl_s=0.5)
    again = store.create_job("a", {"x": 1}, max_active=9, idempotency_key="k", idempotency_ttl_s=0.5)
    assert first is not None and again is not None and again.id == first.id
    time.sleep(0.8)
    later = store.create_job("a", {"x": 2}, max_active=9, idempotency_key="k", idempotency_ttl_s=0.5)
    assert later is not None and later.id != first.id  # expired: the key names a new job (any body)
    replay = store.create_job("a", {"x": 2}, max_active=9, idempotency_key="k", idempotency_ttl_s=0.5)
    assert replay is not None and replay.id == later.id
    kept = store.create_job("a", {"x": 2}, max_active=9, idempotency_key="k")  # no ttl: remembered
    assert kept is not None and kept.id == later.id
