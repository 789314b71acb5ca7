"""Throughput of 1 vs 2 replicas sharing one PostgreSQL, on loopback only (docs/scaling.md).

Starts a private PostgreSQL cluster and real ``python -m service serve`` replicas (shipped ASRN model, one
worker each unless told), registers two fixture rigs, then for each configuration runs ``--clients``
concurrent clients for ``--seconds`` against ``POST /v1/retarget`` (ASRN, a short godot clip), spreading
requests round-robin over the replicas as a load balancer would; then submits ``--jobs`` jobs (mode copy,
``--job-frames`` frames, JSON + GLB) to the first replica only and times them to completion (polled on the
last replica): with two replicas both replicas' workers take jobs from the shared queue. Bounded in time
and count; only 127.0.0.1.

    .venv/bin/python bench/scaling.py --seconds 30 --clients 4
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from service.settings import DEFAULT_MODEL
from tests.scaling.pgcluster import Cluster
from tests.scaling.servers import AUTH, GODOT_L, WEBXR_L, Replica, godot_clip, register

MAX_REQUESTS = 100_000  # a hard bound besides the time limit


def run_load(bases: list[str], body: dict[str, object], clients: int, seconds: float) -> dict[str, float]:
    latencies: list[float] = []
    statuses: dict[int, int] = {}
    lock = threading.Lock()
    deadline = time.monotonic() + seconds
    counter = iter(range(MAX_REQUESTS))

    def client(k: int) -> None:
        with httpx.Client(headers=AUTH, timeout=120) as http:
            while time.monotonic() < deadline:
                n = next(counter, None)
                if n is None:
                    return
                t0 = time.perf_counter()
                r = http.post(f"{bases[n % len(bases)]}/v1/retarget", json=body)
                dt = time.perf_counter() - t0
                with lock:
                    statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
                    if r.status_code == 200:
                        latencies.append(dt)

    t0 = time.monotonic()
    threads = [threading.Thread(target=client, args=(k,)) for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed = time.monotonic() - t0
    latencies.sort()
    ok = len(latencies)
    return {
        "ok": ok,
        "rps": ok / elapsed,
        "p50_ms": 1000 * statistics.median(latencies) if ok else float("nan"),
        "p95_ms": 1000 * latencies[int(0.95 * (ok - 1))] if ok else float("nan"),
        "non_200": sum(v for s, v in statuses.items() if s != 200),
    }


def run_jobs(bases: list[str], body: dict[str, object], count: int, timeout_s: float) -> dict[str, float]:
    """Submit ``count`` jobs to the first replica only; time until all are done (any replica runs them)."""
    with httpx.Client(headers=AUTH, timeout=60) as http:
        t0 = time.monotonic()
        ids = [http.post(f"{bases[0]}/v1/jobs", json=body).json()["id"] for _ in range(count)]
        pending = set(ids)
        while pending and time.monotonic() - t0 < timeout_s:
            time.sleep(0.2)
            for job_id in list(pending):
                status = http.get(f"{bases[-1]}/v1/jobs/{job_id}").json()["status"]
                if status in ("succeeded", "failed"):
                    pending.discard(job_id)
        elapsed = time.monotonic() - t0
    return {"jobs": count - len(pending), "seconds": elapsed, "jobs_per_s": (count - len(pending)) / elapsed}


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=30)
    parser.add_argument("--clients", type=int, default=4)
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--jobs", type=int, default=12, help="jobs submitted to the first replica")
    parser.add_argument("--job-frames", type=int, default=1000)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="s2h-bench-scaling-"))
    cluster = Cluster().start()
    try:
        url = cluster.create_database("bench")
        configs = [
            ("1 replica x 1 worker", 1, 1),
            ("2 replicas x 1 worker", 2, 1),
            ("1 replica x 2 workers", 1, 2),
        ]
        print(
            f"POST /v1/retarget, mode asrn, {args.frames} frames, {args.clients} clients,"
            f" {args.seconds:.0f} s each"
        )
        print(f"{'configuration':24} {'ok':>6} {'req/s':>7} {'p50 ms':>8} {'p95 ms':>8} {'non-200':>8}")
        for label, n_replicas, workers in configs:
            replicas = [
                Replica(f"{label[0]}-{workers}-{k}", url, DEFAULT_MODEL, work, workers=workers)
                for k in range(n_replicas)
            ]
            try:
                for r in replicas:
                    r.start()
                with replicas[0].client() as c:
                    source = register(c, GODOT_L).json()["id"]
                    target = register(c, WEBXR_L).json()["id"]
                body = {
                    "source_rig": source,
                    "target_rig": target,
                    "mode": "asrn",
                    "motion": godot_clip(args.frames),
                }
                run_load([r.base for r in replicas], body, args.clients, min(3.0, args.seconds))  # warm-up
                res = run_load([r.base for r in replicas], body, args.clients, args.seconds)
                job_body = {**body, "mode": "copy", "motion": godot_clip(args.job_frames)}
                jobs = run_jobs([r.base for r in replicas], job_body, args.jobs, timeout_s=300)
                print(
                    f"{label:24} {res['ok']:6.0f} {res['rps']:7.2f} {res['p50_ms']:8.0f} {res['p95_ms']:8.0f}"
                    f" {res['non_200']:8.0f}   jobs: {jobs['jobs']:.0f} in {jobs['seconds']:.1f} s"
                    f" = {jobs['jobs_per_s']:.2f}/s",
                    flush=True,
                )
            finally:
                for r in replicas:
                    r.stop()
    finally:
        cluster.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
