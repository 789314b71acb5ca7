"""The SQLite store: atomic, idempotent, tenant-scoped, durable across reopen."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from service.errors import StoreUnavailable
from service.store import SQLiteStore


def _put(store: SQLiteStore, tenant: str, content: bytes, name: str = "hand") -> tuple[str, bool]:
    rig_id = store.rig_id(tenant, content)
    row, created = store.put_rig(
        tenant,
        rig_id,
        name=name,
        format="glb",
        content=content,
        filename="hand.glb",
        media_type="model/gltf-binary",
        record={"version": 1, "hands": {}},
    )
    assert row.id == rig_id
    return rig_id, created


def test_ids_are_idempotent_and_tenant_scoped(tmp_path: Path) -> None:
    store = SQLiteStore(tmp_path)
    a1, created1 = _put(store, "a", b"bytes")
    a2, created2 = _put(store, "a", b"bytes")
    b1, _ = _put(store, "b", b"bytes")
    assert (a1, created1, created2) == (a2, True, False)
    assert a1 != b1 and len(a1) == 64
    assert store.get_rig("b", a1) is None
    assert store.get_rig_file("a", a1) == (b"bytes", "model/gltf-binary", "hand.glb")
    assert [r.id for r in store.list_rigs("a")] == [a1]


def test_secret_survives_reopen_and_differs_between_stores(tmp_path: Path) -> None:
    first = SQLiteStore(tmp_path / "one")
    rig_id, _ = _put(first, "a", b"bytes")
    first.close()
    again = SQLiteStore(tmp_path / "one")
    assert again.rig_id("a", b"bytes") == rig_id
    assert again.get_rig("a", rig_id) is not None
    assert again.integrity_check()
    assert SQLiteStore(tmp_path / "two").rig_id("a", b"bytes") != rig_id


def test_update_changes_etag_and_delete(tmp_path: Path) -> None:
    store = SQLiteStore(tmp_path)
    rig_id, _ = _put(store, "a", b"x")
    before = store.get_rig("a", rig_id)
    assert before is not None
    after = store.update_rig_record("a", rig_id, {"version": 1, "hands": {"left": None}})
    assert after is not None and after.etag != before.etag and after.record["hands"] == {"left": None}
    assert store.update_rig_record("b", rig_id, {}) is None
    assert not store.delete_rig("b", rig_id)
    assert store.delete_rig("a", rig_id)
    assert store.get_rig("a", rig_id) is None


def test_jobs_lifecycle_and_requeue(tmp_path: Path) -> None:
    store = SQLiteStore(tmp_path)
    job = store.create_job("a", {"mode": "copy"}, max_active=2)
    assert job is not None and job.status == "queued"
    assert store.create_job("a", {}, max_active=2) is not None
    assert store.create_job("a", {}, max_active=2) is None  # bounded
    claimed = store.claim_next_job()
    assert claimed is not None and claimed.id == job.id and claimed.status == "running"
    assert store.requeue_running_jobs() == 1
    claimed = store.claim_next_job()
    assert claimed is not None
    store.finish_job("a", job.id, frames=3, result_json=b"{}", result_glb=b"glb")
    done = store.get_job("a", job.id)
    assert done is not None and done.status == "succeeded" and done.frames == 3 and done.has_glb
    assert store.get_job_result("a", job.id, "glb") == b"glb"
    assert store.get_job("b", job.id) is None
    other = store.claim_next_job()
    assert other is not None
    store.fail_job("a", other.id, {"status": 422, "title": "x"})
    failed = store.get_job("a", other.id)
    assert failed is not None and failed.status == "failed" and failed.error == {"status": 422, "title": "x"}


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_read_only_data_dir_is_a_clear_503(tmp_path: Path) -> None:
    store = SQLiteStore(tmp_path)
    _put(store, "a", b"x")
    store.close()
    db = tmp_path / "s2h.sqlite3"
    for path in [db, *tmp_path.glob("s2h.sqlite3-*")]:
        path.chmod(stat.S_IRUSR)
    tmp_path.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        with pytest.raises(StoreUnavailable) as err:
            ro = SQLiteStore(tmp_path)
            _put(ro, "a", b"y")
        assert str(tmp_path) not in err.value.detail
    finally:
        tmp_path.chmod(stat.S_IRWXU)
        for path in tmp_path.iterdir():
            path.chmod(stat.S_IRUSR | stat.S_IWUSR)
