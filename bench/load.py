"""Bounded overload test on loopback: N concurrent httpx clients for D seconds against one real server.

    .venv/bin/python bench/load.py [--clients 200] [--duration 30] [--model models/asrn.onnx] [--json out]

Starts ``python -m service serve`` (1 worker process, small queue) on 127.0.0.1, registers two fixture rigs,
computes a reference result for each of K distinct clips sequentially, then lets every client loop
``POST /v1/retarget`` (modes copy/tbs_copy/asrn, clip chosen per request) and ``GET /v1/rigs/{id}`` as fast
as it can; a client that gets 503 sleeps a short random back-off (not the full Retry-After: the point is to
keep the service beyond capacity). It checks:

* every request got an HTTP answer (no connection error, no client timeout): nothing dropped;
* every answer is 200 or 503 with ``Retry-After`` and a problem body;
* every 200 retarget equals its reference (rotations to 1e-9): nothing corrupted;
* latency is bounded (p99 and max below the request timeout);
* recovery: after the load, sequential requests all succeed, ``/readyz`` is 200, the queue is empty.

``make load`` runs 200 clients x 30 s; the test suite runs 50 x 5 s through :func:`run` (same code).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import random
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.reliability.motion import clip  # noqa: E402
from tests.reliability.support import KEYS, RIGS, Server  # noqa: E402

MODES = ("copy", "tbs_copy", "asrn")
CLIPS = 4
FRAMES = 24


@dataclass
class Report:
    clients: int
    duration_s: float
    requests: int = 0
    ok: int = 0
    overloaded: int = 0
    other: dict[str, int] = field(default_factory=dict)
    dropped: int = 0
    corrupted: int = 0
    retry_after_missing: int = 0
    latency_ok_s: dict[str, float] = field(default_factory=dict)
    latency_503_s: dict[str, float] = field(default_factory=dict)
    throughput_rps: float = 0.0
    recovery_ok: int = 0
    recovery_requests: int = 0
    queue_depth_after: float = -1.0
    server_mean_retarget_s: float = -1.0  # from /metrics: time inside the server (middleware to last byte)
    client_mean_retarget_s: float = -1.0  # the same requests as the clients saw them (includes client lag)
    failures: list[str] = field(default_factory=list)

    def check(self, request_timeout_s: float) -> list[str]:
        problems = list(self.failures)
        if self.dropped:
            problems.append(f"{self.dropped} requests dropped")
        if self.corrupted:
            problems.append(f"{self.corrupted} results differ from their reference")
        if self.other:
            problems.append(f"unexpected statuses {self.other}")
        if self.retry_after_missing:
            problems.append(f"{self.retry_after_missing} 503 without Retry-After")
        if self.ok == 0:
            problems.append("no request succeeded under load")
        worst = max(self.latency_ok_s.get("max", 0.0), self.latency_503_s.get("max", 0.0))
        if worst >= request_timeout_s:
            problems.append(f"latency {worst:.2f} s reached the request timeout")
        if self.recovery_ok != self.recovery_requests:
            problems.append(f"recovery: {self.recovery_ok}/{self.recovery_requests} succeeded")
        if self.queue_depth_after != 0:
            problems.append(f"queue depth {self.queue_depth_after} after the load")
        return problems


def _summary(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    ordered = sorted(values)

    def pct(p: float) -> float:
        return ordered[min(len(ordered) - 1, math.ceil(p * len(ordered)) - 1)]

    return {
        "n": float(len(values)),
        "p50": round(pct(0.50), 4),
        "p95": round(pct(0.95), 4),
        "p99": round(pct(0.99), 4),
        "max": round(ordered[-1], 4),
        "mean": round(statistics.fmean(values), 4),
    }


def _same(result: dict[str, Any], reference: dict[str, Any]) -> bool:
    if result.get("frames") != reference["frames"] or set(result["rotations"]) != set(reference["rotations"]):
        return False
    for name, track in reference["rotations"].items():
        got = result["rotations"][name]
        if len(got) != len(track):
            return False
        for q, r in zip(got, track, strict=True):
            if any(abs(a - b) > 1e-9 for a, b in zip(q, r, strict=True)):
                return False
    return True


async def _register(client: httpx.AsyncClient, path: Path) -> dict[str, Any]:
    data = await asyncio.to_thread(path.read_bytes)
    r = await client.post("/v1/rigs", files={"file": (path.name, data)})
    r.raise_for_status()
    body: dict[str, Any] = r.json()
    return body


async def run(base: str, clients: int, duration_s: float, *, seed: int = 0) -> Report:
    """Drive an already running server at ``base`` (tenant alice); returns the report (not yet checked)."""
    report = Report(clients=clients, duration_s=duration_s)
    headers = {"Authorization": f"Bearer {KEYS['alice']}"}
    # idle connections expire on the client before uvicorn's 5 s keep-alive timeout closes them: otherwise a
    # request sent on a connection the server is closing at that instant fails (a client-side race)
    limits = httpx.Limits(
        max_connections=clients + 4, max_keepalive_connections=clients + 4, keepalive_expiry=2.0
    )
    async with httpx.AsyncClient(base_url=base, headers=headers, timeout=60, limits=limits) as http:
        source = await _register(http, RIGS / "godot-xr-hand" / "hand_r.gltf")
        target = await _register(http, RIGS / "webxr-generic-hand" / "right.glb")
        # the clients send pre-encoded bodies and compare the answer's bytes first: the less CPU the clients
        # spend on JSON (they share the machine with the server), the further the load goes past capacity
        bodies: list[bytes] = []
        references: list[dict[str, Any]] = []
        reference_bytes: list[bytes] = []
        for k in range(CLIPS):
            mode = MODES[k % len(MODES)]
            body = {
                "source_rig": source["id"],
                "target_rig": target["id"],
                "mode": mode,
                "motion": clip(source, FRAMES, seed=k),
            }
            r = await http.post("/v1/retarget", json=body)
            if r.status_code != 200:
                report.failures.append(f"reference {k} ({mode}): {r.status_code} {r.text[:200]}")
                return report
            bodies.append(json.dumps(body).encode())
            references.append(r.json())
            reference_bytes.append(r.content)

        def post_clip(k: int) -> Any:
            return http.post("/v1/retarget", content=bodies[k], headers={"content-type": "application/json"})

        def same_clip(r: httpx.Response, k: int) -> bool:
            return r.content == reference_bytes[k] or _same(r.json(), references[k])

        ok_lat: list[float] = []
        retarget_lat: list[float] = []
        busy_lat: list[float] = []
        rng = random.Random(seed)
        stop_at = time.monotonic() + duration_s

        async def one_client(n: int) -> None:
            local = random.Random(rng.random())
            while time.monotonic() < stop_at:
                k = local.randrange(CLIPS)
                t0 = time.monotonic()
                try:
                    if local.random() < 0.15:
                        r = await http.get(f"/v1/rigs/{target['id']}")
                        kind = "read"
                    else:
                        r = await post_clip(k)
                        kind = "retarget"
                except httpx.HTTPError as exc:
                    report.dropped += 1
                    report.failures.append(
                        f"client {n}: {type(exc).__name__} after {time.monotonic() - t0:.2f} s"
                    )
                    continue
                elapsed = time.monotonic() - t0
                report.requests += 1
                if kind == "retarget":
                    retarget_lat.append(elapsed)
                if r.status_code == 200:
                    report.ok += 1
                    ok_lat.append(elapsed)
                    if kind == "retarget" and not same_clip(r, k):
                        report.corrupted += 1
                    elif kind == "read" and r.json()["id"] != target["id"]:
                        report.corrupted += 1
                elif r.status_code == 503:
                    report.overloaded += 1
                    busy_lat.append(elapsed)
                    if not r.headers.get("retry-after", "").isdigit():
                        report.retry_after_missing += 1
                    if not r.headers.get("content-type", "").startswith("application/problem+json"):
                        report.other["503-not-problem"] = report.other.get("503-not-problem", 0) + 1
                    await asyncio.sleep(local.uniform(0.02, 0.2))
                else:
                    report.other[str(r.status_code)] = report.other.get(str(r.status_code), 0) + 1

        t_start = time.monotonic()
        await asyncio.gather(*(one_client(n) for n in range(clients)))
        wall = time.monotonic() - t_start
        report.throughput_rps = round(report.ok / wall, 2)
        report.latency_ok_s = _summary(ok_lat)
        report.latency_503_s = _summary(busy_lat)

        # recovery: the service answers normally once the load is gone
        await asyncio.sleep(0.5)
        for k in range(2 * CLIPS):
            report.recovery_requests += 1
            r = await post_clip(k % CLIPS)
            if r.status_code == 200 and same_clip(r, k % CLIPS):
                report.recovery_ok += 1
        if (await http.get("/readyz")).status_code != 200:
            report.failures.append("/readyz is not 200 after the load")
        metrics = (await http.get("/metrics")).text
        for line in metrics.splitlines():
            if line.startswith("s2h_pool_queue_depth "):
                report.queue_depth_after = float(line.split()[-1])
        key = 'method="POST",route="/v1/retarget"'
        sums = [
            float(ln.split()[-1])
            for ln in metrics.splitlines()
            if ln.startswith("s2h_http_request_duration_seconds_sum{") and key in ln
        ]
        counts = [
            float(ln.split()[-1])
            for ln in metrics.splitlines()
            if ln.startswith("s2h_http_request_duration_seconds_count{") and key in ln
        ]
        if sums and counts and counts[0]:
            report.server_mean_retarget_s = round(sums[0] / counts[0], 4)
        if retarget_lat:
            report.client_mean_retarget_s = round(statistics.fmean(retarget_lat), 4)
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--clients", type=int, default=200)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--model", type=Path, default=REPO / "models" / "asrn.onnx")
    parser.add_argument("--queue-size", type=int, default=8)
    parser.add_argument("--request-timeout", type=float, default=30.0)
    parser.add_argument("--json", type=Path, default=None, help="write the report here")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="s2h-load-") as tmp:
        server = Server(
            Path(tmp) / "data",
            args.model,
            Path(tmp) / "server.log",
            env={"S2H_QUEUE_SIZE": str(args.queue_size), "S2H_REQUEST_TIMEOUT_S": str(args.request_timeout)},
        )
        try:
            server.wait_ready()
            report = asyncio.run(run(server.base, args.clients, args.duration))
        finally:
            server.stop()
    problems = report.check(args.request_timeout)
    text = json.dumps(asdict(report), indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    for problem in problems:
        print(f"FAIL: {problem}", file=sys.stderr)
    print("load: OK" if not problems else "load: FAILED", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
