"""PostgreSQL going away under load (issue 23), with a real replica and a private PostgreSQL cluster.

While the database is down the service answers 503 (never a 500), ``/readyz`` fails, and what needs no
database still works; once the database is back the service recovers by itself within
:data:`RECOVERY_S`: every acknowledged rig and job is there, and the queued jobs run.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import httpx
import psycopg
import pytest

from tests.api.api_support import build_tiny_model
from tests.scaling.pgcluster import Cluster
from tests.scaling.servers import GODOT_L, WEBXR_L, Replica, godot_clip, register, wait_job

RECOVERY_S = 10.0
OUTAGE_S = 6.0
JOB_FRAMES = 3000


@pytest.fixture
def cluster() -> Iterator[Cluster]:
    # its own cluster (halting the session's would break the other tests), committing as production does
    own = Cluster(durable=True).start()
    try:
        yield own
    finally:
        own.stop()


class Load:
    """Clients in threads looping over reads, retargets and writes; every status counted per phase."""

    def __init__(self, base: str, headers: dict[str, str], rigs: tuple[str, str]) -> None:
        self.base, self.headers, self.rigs = base, headers, rigs
        self.phase = "before"
        self.statuses: dict[str, Counter[int]] = {}
        self.slowest: dict[str, float] = {}  # the longest answer per phase, seconds
        self.acknowledged: list[str] = []  # ids of rigs answered 201/200 and jobs answered 202
        self.jobs: list[str] = []
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._loop, args=(k,)) for k in range(3)]

    def __enter__(self) -> Load:
        for t in self._threads:
            t.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(60)

    def _count(self, status: int, took_s: float) -> None:
        self.statuses.setdefault(self.phase, Counter())[status] += 1
        self.slowest[self.phase] = max(self.slowest.get(self.phase, 0.0), took_s)

    def _loop(self, k: int) -> None:
        source, target = self.rigs
        body = {"source_rig": source, "target_rig": target, "mode": "copy", "motion": godot_clip(6)}
        n = 0
        with httpx.Client(base_url=self.base, headers=self.headers, timeout=30) as client:
            while not self._stop.is_set():
                n += 1
                t0 = time.monotonic()
                try:
                    if k == 0:
                        r = client.get(f"/v1/rigs/{source}")
                    elif k == 1:
                        r = client.post("/v1/retarget", json=body)
                    elif n % 2:
                        job = {**body, "motion": godot_clip(JOB_FRAMES)}
                        r = client.post("/v1/jobs", json=job)
                        if r.status_code == 202:
                            self.jobs.append(r.json()["id"])
                    else:
                        data = GODOT_L.read_bytes() + b" " * (n % 5000 + 1)  # a new rig each time
                        r = client.post("/v1/rigs", files={"file": ("hand.gltf", data)})
                        if r.status_code in (200, 201):
                            self.acknowledged.append(r.json()["id"])
                except httpx.TransportError:
                    self._count(0, time.monotonic() - t0)
                    continue
                self._count(r.status_code, time.monotonic() - t0)
                time.sleep(0.05)


def test_postgres_stopped_under_load_then_back(cluster: Cluster, tmp_path: Path) -> None:
    url = cluster.create_database("outage")
    replica = Replica("a", url, build_tiny_model(tmp_path / "model"), tmp_path).start()
    try:
        with replica.client() as client:
            rigs = (register(client, GODOT_L).json()["id"], register(client, WEBXR_L).json()["id"])
            with Load(replica.base, dict(client.headers), rigs) as load:
                time.sleep(2.0)
                load.phase = "outage"
                cluster.halt()
                t_down = time.monotonic()
                not_ready = None
                while time.monotonic() - t_down < OUTAGE_S:
                    ready = client.get("/readyz")
                    if ready.status_code == 503 and not_ready is None:
                        not_ready = ready.json()
                    time.sleep(0.2)
                assert not_ready is not None, "/readyz never failed while the database was down"
                assert not_ready["checks"]["store"] is False, not_ready
                load.phase = "recovery"
                cluster.resume()
                t_back = time.monotonic()
                while client.get("/readyz").status_code != 200:
                    assert time.monotonic() - t_back < RECOVERY_S, "/readyz still failing"
                    time.sleep(0.1)
                recovered_s = time.monotonic() - t_back
                load.phase = "after"
                time.sleep(3.0)
            statuses = load.statuses
            print(
                f"\nPostgreSQL outage {OUTAGE_S:.0f} s: ready again {recovered_s:.2f} s after it returned; "
                f"{statuses}; slowest {load.slowest}"
            )
            for phase, counted in statuses.items():
                assert not {s for s in counted if s >= 500 and s != 503}, (phase, counted)
                assert 0 not in counted, (phase, counted)  # the server never dropped a connection
            assert statuses["outage"][503] > 0, statuses
            assert set(statuses["after"]) <= {200, 201, 202}, statuses
            for rig in load.acknowledged + list(rigs):
                assert client.get(f"/v1/rigs/{rig}").status_code == 200, rig
            assert load.jobs, "no job was acknowledged"
            for job in load.jobs:
                try:
                    done = wait_job(client, job, timeout_s=60)
                except AssertionError:
                    done = client.get(f"/v1/jobs/{job}").json()
                if done["status"] != "succeeded":
                    with psycopg.connect(url) as conn:
                        queue = conn.execute(
                            "SELECT id, status, attempts, worker_id FROM procrastinate_jobs"
                            " WHERE args->>'job_id' = %s",
                            (job,),
                        ).fetchall()
                        workers = conn.execute("SELECT * FROM procrastinate_workers").fetchall()
                    raise AssertionError((done, queue, workers))
    finally:
        replica.kill()
