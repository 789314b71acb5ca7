"""One contract suite for the Store interface, run on SQLite (temp dir) and on a real PostgreSQL database."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import pytest

from service.core.errors import IdempotencyKeyReused
from service.store import RigRow, Store
from service.store.base import record_etag
from service.store.postgres import PostgresStore

StoreFactory = Callable[..., Store]

RECORD = {"version": 1, "hands": {"left": None, "right": {"b": 1.25, "a": [0.1, 1e-300]}}, "z": "ü"}


def _put(store: Store, tenant: str, content: bytes, name: str = "hand") -> tuple[str, bool]:
    rig_id = store.rig_id(tenant, content)
    row, created = store.put_rig(
        tenant,
        rig_id,
        name=name,
        format="glb",
        content=content,
        filename="hand.glb",
        media_type="model/gltf-binary",
        record=RECORD,
    )
    assert row.id == rig_id and row.record == RECORD and row.size == len(content)
    assert list(row.record) == list(RECORD)  # key order kept as stored
    return rig_id, created


def test_ids_are_idempotent_and_tenant_scoped(store: Store) -> None:
    a1, created1 = _put(store, "a", b"bytes")
    a2, created2 = _put(store, "a", b"bytes")
    b1, _ = _put(store, "b", b"bytes")
    assert (a1, created1, created2) == (a2, True, False)
    assert a1 != b1 and len(a1) == 64
    assert store.get_rig("b", a1) is None
    assert store.get_rig_file("a", a1) == (b"bytes", "model/gltf-binary", "hand.glb")
    assert store.get_rig_file("b", a1) is None
    c1, _ = _put(store, "a", b"other bytes \x00\xff")
    assert [r.id for r in store.list_rigs("a")] == [a1, c1]
    row = store.get_rig("a", a1)
    assert row is not None and row.created_at.endswith("Z") and row.etag.startswith('"')
    assert store.ping() and store.integrity_check()


def test_same_secret_for_every_handle_on_one_database(open_store: StoreFactory) -> None:
    first = open_store()
    rig_id, _ = _put(first, "a", b"bytes")
    again = open_store()
    assert again.rig_id("a", b"bytes") == rig_id
    assert again.get_rig("a", rig_id) is not None


def test_update_changes_etag_and_delete(store: Store) -> None:
    rig_id, _ = _put(store, "a", b"x")
    before = store.get_rig("a", rig_id)
    assert before is not None
    after = store.update_rig_record("a", rig_id, {"version": 1, "hands": {"left": None}})
    assert after is not None and after.etag != before.etag and after.record["hands"] == {"left": None}
    assert store.update_rig_record("b", rig_id, {}) is None
    assert not store.delete_rig("b", rig_id)
    assert store.delete_rig("a", rig_id)
    assert store.get_rig("a", rig_id) is None and store.get_rig_file("a", rig_id) is None


def test_etag_hashes_the_record_not_its_timings(store: Store) -> None:
    """``timings_ms`` measures the registering machine: records differing only in it have one ETag (a slow
    and a fast replica agree), the timings stay stored, and a re-registration keeps the stored row."""
    slow = {**RECORD, "timings_ms": {"read": 812.5, "annotate": 1500.25, "total": 2400.0}}
    fast = {**RECORD, "timings_ms": {"read": 3.125, "total": 9.5}}
    assert record_etag("hand", slow) == record_etag("hand", fast) == record_etag("hand", RECORD)
    assert record_etag("hand", slow) != record_etag("hand", {**slow, "z": "other"})
    assert record_etag("hand", slow) != record_etag("other name", slow)

    def put(tenant: str, record: dict[str, object]) -> tuple[RigRow, bool]:
        rig_id = store.rig_id(tenant, b"rig")
        return store.put_rig(
            tenant,
            rig_id,
            name="hand",
            format="glb",
            content=b"rig",
            filename=None,
            media_type="model/gltf-binary",
            record=record,
        )

    (a, created), (b, _) = put("a", slow), put("b", fast)
    assert created and a.id != b.id and a.etag == b.etag
    assert a.record["timings_ms"] == slow["timings_ms"] and b.record["timings_ms"] == fast["timings_ms"]
    again, created_again = put("a", fast)  # the same bytes registered again: the stored row, unchanged
    assert not created_again and again.etag == a.etag and again.record == slow
    same = store.update_rig_record("a", a.id, fast)
    assert same is not None and same.etag == a.etag and same.record["timings_ms"] == fast["timings_ms"]
    changed = store.update_rig_record("a", a.id, {**fast, "z": "other"})
    assert changed is not None and changed.etag != a.etag


def test_concurrent_registration_of_the_same_bytes_gives_one_record(open_store: StoreFactory) -> None:
    stores = [open_store(), open_store()]
    content = b"the same upload" * 1000
    results: list[tuple[str, bool]] = []
    barrier = threading.Barrier(8)

    def register(k: int) -> None:
        barrier.wait()
        results.append(_put(stores[k % 2], "a", content))

    threads = [threading.Thread(target=register, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len({rig_id for rig_id, _ in results}) == 1
    assert sum(created for _, created in results) == 1
    assert len(stores[0].list_rigs("a")) == 1


def test_jobs_lifecycle(store: Store) -> None:
    job = store.create_job("a", {"mode": "copy"}, max_active=2)
    assert job is not None and job.status == "queued" and len(job.id) == 32
    assert store.create_job("a", {}, max_active=2) is not None
    assert store.create_job("a", {}, max_active=2) is None  # bounded
    claimed = store.claim_next_job()
    assert claimed is not None and claimed.id == job.id and claimed.status == "running"
    assert claimed.request == {"mode": "copy"}
    store.finish_job("a", job.id, frames=3, result_json=b"{}", result_glb=b"glb\x00")
    done = store.get_job("a", job.id)
    assert done is not None and done.status == "succeeded" and done.frames == 3 and done.has_glb
    assert store.get_job_result("a", job.id, "glb") == b"glb\x00"
    assert store.get_job_result("a", job.id, "json") == b"{}"
    assert store.get_job("b", job.id) is None and store.get_job_result("b", job.id, "json") is None
    other = store.claim_next_job()
    assert other is not None and store.claim_next_job() is None
    store.fail_job("a", other.id, {"status": 422, "title": "x"})
    failed = store.get_job("a", other.id)
    assert failed is not None and failed.status == "failed" and failed.error == {"status": 422, "title": "x"}
    assert store.get_job_result("a", other.id, "json") is None


def test_idempotency_key(store: Store) -> None:
    first = store.create_job("a", {"mode": "copy", "x": 1}, max_active=5, idempotency_key="k1")
    again = store.create_job("a", {"x": 1, "mode": "copy"}, max_active=5, idempotency_key="k1")
    assert first is not None and again is not None and again.id == first.id
    with pytest.raises(IdempotencyKeyReused):
        store.create_job("a", {"mode": "tbs_copy"}, max_active=5, idempotency_key="k1")
    other_tenant = store.create_job("b", {"mode": "copy", "x": 1}, max_active=5, idempotency_key="k1")
    assert other_tenant is not None and other_tenant.id != first.id
    plain = store.create_job("a", {"mode": "copy", "x": 1}, max_active=5)
    assert plain is not None and plain.id != first.id
    assert store.get_job("a", first.id) is not None


def test_a_dead_processes_running_job_is_run_again(backend: str, open_store: StoreFactory) -> None:
    """SQLite: the next process requeues at start-up. PostgreSQL: once the dead replica's lease expires, any
    replica claims it — but a live replica's job is never taken from it."""
    if backend == "sqlite":
        first = open_store()
        job = first.create_job("a", {}, max_active=5)
        assert job is not None and first.claim_next_job() is not None
        second = open_store()
        assert second.requeue_running_jobs() == 1
        again = second.claim_next_job()
        assert again is not None and again.id == job.id
        return
    alive = open_store(lease_s=0.6)
    other = open_store(lease_s=0.6)
    job = alive.create_job("a", {}, max_active=5)
    assert job is not None and alive.claim_next_job() is not None
    time.sleep(1.5)  # the heartbeat keeps the live replica's lease
    assert other.requeue_running_jobs() == 0 and other.claim_next_job() is None
    dead = open_store(lease_s=0.6)
    job2 = dead.create_job("a", {}, max_active=5)
    assert job2 is not None and job2.id != job.id
    claimed = dead.claim_next_job()
    assert claimed is not None and claimed.id == job2.id
    dead.close(release_jobs=False)  # type: ignore[call-arg]  # no heartbeat, no hand-back: as if killed
    time.sleep(1.0)
    again = other.claim_next_job()
    assert again is not None and again.id == job2.id and again.status == "running"
    other.finish_job("a", job2.id, frames=1, result_json=b"{}", result_glb=None)
    done = alive.get_job("a", job2.id)
    assert done is not None and done.status == "succeeded" and not done.has_glb


def test_postgres_gives_up_after_max_attempts(pg_url: str) -> None:
    """Lease expiry is PostgreSQL's alone (SQLite has one process): a job whose replicas keep dying fails."""
    survivor = PostgresStore(pg_url, lease_s=0.3, max_attempts=2)
    try:
        job = survivor.create_job("a", {}, max_active=5)
        assert job is not None
        for _ in range(2):
            dying = PostgresStore(pg_url, lease_s=0.3, max_attempts=2)
            assert dying.claim_next_job() is not None
            dying.close(release_jobs=False)
            time.sleep(0.5)
        assert survivor.claim_next_job() is None
        failed = survivor.get_job("a", job.id)
        assert failed is not None and failed.status == "failed"
        assert failed.error is not None and failed.error["status"] == 503
    finally:
        survivor.close()


def test_postgres_graceful_close_hands_jobs_back(pg_url: str) -> None:
    leaving = PostgresStore(pg_url, lease_s=30)
    staying = PostgresStore(pg_url, lease_s=30)
    try:
        job = leaving.create_job("a", {}, max_active=5)
        assert job is not None and leaving.claim_next_job() is not None
        leaving.close()  # SIGTERM path: no waiting for a 30 s lease
        again = staying.claim_next_job()
        assert again is not None and again.id == job.id
    finally:
        staying.close()


def test_postgres_queue_entry_commits_with_the_job(pg_url: str) -> None:
    """Each new job row is deferred to procrastinate in the same transaction; a replay or a refusal is not."""
    import psycopg

    store = PostgresStore(pg_url)
    try:
        job = store.create_job("a", {"m": 1}, max_active=1, idempotency_key="k")
        assert job is not None
        assert store.create_job("a", {"m": 1}, max_active=1, idempotency_key="k") is not None  # replay
        assert store.create_job("a", {"m": 2}, max_active=1) is None  # bounded: refused
        with psycopg.connect(pg_url) as conn:
            rows = conn.execute(
                "SELECT task_name, queue_name, args, status FROM procrastinate_jobs"
            ).fetchall()
        assert rows == [("s2h.retarget_job", "s2h", {"tenant": "a", "job_id": job.id}, "todo")]
    finally:
        store.close()
