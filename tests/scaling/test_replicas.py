"""Two real service replicas on loopback sharing one PostgreSQL database (a private cluster).

* a rig registered on A is used on B; a job submitted to A is run by B while A is stopped; results are
  read from either;
* kill -9 of the replica running a job (its lease expires, the other replica runs it again) and of a pool
  worker mid-job (the runner retries): the job completes;
* the same rig registered concurrently on both replicas gives one record; a replica killed mid-registration
  leaves no half-written rig.
"""

from __future__ import annotations

import hashlib
import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import psycopg
import pytest

from tests.api.api_support import build_tiny_model
from tests.scaling.pgcluster import Cluster
from tests.scaling.servers import (
    FIXTURES,
    GODOT_L,
    WEBXR_L,
    Replica,
    cpu_ticks,
    godot_clip,
    register,
    wait_job,
)

SUPERHERO = FIXTURES / "rigs" / "quaternius-superhero-male" / "Superhero_Male_FullBody.glb"
JOB_FRAMES = 12_000  # in mode asrn, several seconds of work on these machines: long enough to interrupt


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_tiny_model(tmp_path_factory.mktemp("model"))


@pytest.fixture
def replicas(pg_cluster: Cluster, model: Path, tmp_path: Path) -> Iterator[tuple[str, list[Replica]]]:
    url = pg_cluster.create_database(
        f"r_{tmp_path.name[-20:].replace('-', '_').lower()}_{time.monotonic_ns()}"
    )
    started: list[Replica] = [Replica("a", url, model, tmp_path), Replica("b", url, model, tmp_path)]
    threads = [threading.Thread(target=r.start) for r in started]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    try:
        for r in started:
            r.wait_ready()
        yield url, started
    finally:
        for r in started:
            r.kill()


def _whole_rigs(url: str) -> int:
    """Every stored rig is whole: bytes match the recorded size and digest, the record is JSON; the count."""
    with psycopg.connect(url) as conn:
        rows = conn.execute(
            "SELECT size = length(original), content_sha256 = encode(sha256(original), 'hex'),"
            " (record::jsonb) IS NOT NULL FROM rigs"
        ).fetchall()
    assert all(all(r) for r in rows), rows
    return len(rows)


def _queue_status(url: str, job_id: str) -> list[str]:
    with psycopg.connect(url) as conn:
        rows = conn.execute(
            "SELECT status FROM procrastinate_jobs WHERE args->>'job_id' = %s", (job_id,)
        ).fetchall()
    return [str(r[0]) for r in rows]


def _body(source: str, target: str, frames: int, mode: str = "copy") -> dict[str, object]:
    return {"source_rig": source, "target_rig": target, "mode": mode, "motion": godot_clip(frames)}


def _rigs(client: httpx.Client) -> tuple[str, str]:
    ids = []
    for path in (GODOT_L, WEBXR_L):
        response = register(client, path)
        assert response.status_code in (200, 201), response.text
        ids.append(str(response.json()["id"]))
    return ids[0], ids[1]


def test_shared_registry_and_a_job_run_by_b_while_a_is_stopped(
    replicas: tuple[str, list[Replica]], model: Path, tmp_path: Path
) -> None:
    url, (a, b) = replicas
    with a.client() as ca, b.client() as cb:
        first = register(ca, GODOT_L)
        assert first.status_code == 201
        again = register(cb, GODOT_L)  # same bytes on the other replica: the same rig, not a new one
        assert again.status_code == 200 and again.json()["id"] == first.json()["id"]
        source, target = _rigs(ca)
        on_b = cb.get(f"/v1/rigs/{source}")
        assert on_b.status_code == 200 and on_b.json() == first.json()
        assert on_b.headers["etag"] == first.headers["etag"]
        assert cb.get(f"/v1/rigs/{source}/file").content == GODOT_L.read_bytes()
        sync = cb.post("/v1/retarget", json=_body(source, target, 6))
        assert sync.status_code == 200 and len(sync.json()["rotations"]) == 15

        submitted = ca.post(
            "/v1/jobs", json=_body(source, target, JOB_FRAMES, "asrn"), headers={"Idempotency-Key": "k-1"}
        )
        assert submitted.status_code == 202, submitted.text
        job_id = submitted.json()["id"]
        a.stop()  # graceful: A hands the job back; nothing is lost
        assert a.proc is not None and a.proc.returncode is not None
        assert cb.get(f"/v1/jobs/{job_id}").json()["status"] in ("queued", "running")  # not done by A
        # a client retrying its submission against B gets the same job, not a second one
        retried = cb.post(
            "/v1/jobs", json=_body(source, target, JOB_FRAMES, "asrn"), headers={"Idempotency-Key": "k-1"}
        )
        assert retried.status_code == 202 and retried.json()["id"] == job_id
        reused = cb.post("/v1/jobs", json=_body(source, target, 8), headers={"Idempotency-Key": "k-1"})
        assert reused.status_code == 422 and reused.json()["type"] == "urn:s2h:problem:idempotency-key-reused"
        done = wait_job(cb, job_id)
        assert done["status"] == "succeeded", done
        result_b = cb.get(f"/v1/jobs/{job_id}/result")
        assert result_b.status_code == 200 and result_b.json()["frames"] == JOB_FRAMES

    a2 = Replica("a2", url, model, tmp_path).start()  # results are readable from any replica
    try:
        with a2.client() as ca2:
            assert ca2.get(f"/v1/jobs/{job_id}/result").content == result_b.content
            glb = ca2.get(f"/v1/jobs/{job_id}/result", headers={"Accept": "model/gltf-binary"})
            assert glb.status_code == 200 and glb.content[:4] == b"glTF"
    finally:
        a2.kill()
    with psycopg.connect(url) as conn:
        assert conn.execute("SELECT count(*) FROM jobs").fetchone() == (1,)
    assert _whole_rigs(url) == 2


def _computing_replica(a: Replica, b: Replica, timeout_s: float = 20.0) -> Replica:
    """The replica whose pool worker burns CPU: in 0.3 s windows, the first in which one replica's workers
    use ≥ 5 ticks and ≥ 3× the other's (a "running" job may still be in its server's hands, and a loaded
    machine slows both; one window of either is not enough to tell)."""

    def ticks(r: Replica) -> int:
        return sum(cpu_ticks(p) for p in r.worker_pids())

    last = {r.name: ticks(r) for r in (a, b)}
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        time.sleep(0.3)
        now = {r.name: ticks(r) for r in (a, b)}
        used = {name: now[name] - last[name] for name in now}
        last = now
        for r, o in ((a, b), (b, a)):
            if used[r.name] >= 5 and used[r.name] >= 3 * used[o.name]:
                return r
    raise AssertionError(f"no replica's pool worker is clearly busy: {used}")


def test_kill_9_mid_job_then_the_job_completes(replicas: tuple[str, list[Replica]]) -> None:
    url, (a, b) = replicas
    with a.client() as ca:
        source, target = _rigs(ca)
        # mode asrn: seconds of worker time to interrupt (a copy of these frames takes 0.4 s)
        job_id = ca.post("/v1/jobs", json=_body(source, target, JOB_FRAMES, "asrn")).json()["id"]
        wait_job(ca, job_id, until=("running",))
        assert _queue_status(url, job_id) == ["doing"]  # procrastinate's worker holds it
    busy = _computing_replica(a, b)
    other = b if busy is a else a
    busy.kill()  # SIGKILL the whole replica mid-job: no shutdown code, its lease simply stops being renewed
    with other.client() as co:
        done = wait_job(co, job_id, timeout_s=120)
        assert done["status"] == "succeeded", done
        assert co.get(f"/v1/jobs/{job_id}/result").json()["frames"] == JOB_FRAMES
        with psycopg.connect(url) as conn:
            (attempts,) = conn.execute("SELECT attempts FROM jobs WHERE id = %s", (job_id,)).fetchone() or (
                0,
            )
        assert attempts == 2  # claimed by the killed replica, then retried by the survivor
        assert "stopped sending heartbeats" in other.log.read_text()  # procrastinate's stalled-job retry
        assert _queue_status(url, job_id) == []  # succeeded queue entries are deleted

        # kill -9 one pool worker of the surviving replica mid-job: the runner retries on a fresh worker
        second = co.post("/v1/jobs", json=_body(source, target, JOB_FRAMES, "asrn")).json()["id"]
        wait_job(co, second, until=("running",))
        time.sleep(0.5)
        worker = max(other.worker_pids(), key=cpu_ticks)  # the pool worker running it (not the body parser)
        os.kill(worker, signal.SIGKILL)
        done = wait_job(co, second, timeout_s=120)
        assert done["status"] == "succeeded", done
        assert worker not in other.worker_pids()  # replaced
    assert _whole_rigs(url) == 2


def test_concurrent_registration_on_both_replicas_gives_one_record(
    replicas: tuple[str, list[Replica]],
) -> None:
    url, (a, b) = replicas
    files = [GODOT_L, WEBXR_L, SUPERHERO]
    results: list[tuple[str, int, str]] = []
    barrier = threading.Barrier(2 * len(files))

    def upload(replica: Replica, path: Path) -> None:
        with replica.client(timeout=120) as client:
            barrier.wait()
            response = register(client, path)
            results.append((path.name, response.status_code, response.json().get("id", "")))

    threads = [threading.Thread(target=upload, args=(r, p)) for p in files for r in (a, b)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for path in files:
        mine = [(status, rig_id) for name, status, rig_id in results if name == path.name]
        assert sorted(s for s, _ in mine) == [200, 201], mine  # exactly one created it
        assert len({rig_id for _, rig_id in mine}) == 1
    assert _whole_rigs(url) == len(files)

    # SIGKILL a replica while it registers: every rig is whole or absent, and the registry stays usable
    digests = {hashlib.sha256(p.read_bytes()).hexdigest() for p in files}
    fbx = FIXTURES / "rigs" / "rocketbox-male-adult-01" / "Male_Adult_01.fbx"
    errors: list[BaseException] = []

    def doomed() -> None:
        try:
            with a.client(timeout=60) as client:
                register(client, fbx)
        except httpx.TransportError as exc:
            errors.append(exc)

    thread = threading.Thread(target=doomed)
    thread.start()
    time.sleep(0.3)
    a.kill()
    thread.join()
    count = _whole_rigs(url)
    assert count in (len(files), len(files) + 1)
    with b.client() as cb:
        listed = cb.get("/v1/rigs").json()
        assert listed["count"] == len(listed["data"]) == count
        for rig in listed["data"]:
            data = cb.get(f"/v1/rigs/{rig['id']}/file").content
            assert hashlib.sha256(data).hexdigest() in digests | {
                hashlib.sha256(fbx.read_bytes()).hexdigest()
            }
