"""One tenant cannot lock another out (issue 23), on a real server with two workers.

Measured before: while one tenant ran 24 clients posting 2,000-frame clips in a loop, another tenant's
30-frame requests were answered 503 twenty times out of twenty. Now the flooding tenant (alice, in a
process of its own) is held to its share of the workers and of the queue (429 ``quota-exceeded`` beyond),
and the other tenant's (bob's) small requests are answered 200 at a median latency within 4× of its
latency alone.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx

from tests.reliability.motion import clip
from tests.reliability.support import KEYS, REPO, RIGS, Server, http_client

GODOT_R = RIGS / "godot-xr-hand" / "hand_r.gltf"
FLOOD_CLIENTS, FLOOD_FRAMES, SMALL_FRAMES, SAMPLES = 24, 2000, 30, 20


def _register(client: httpx.Client) -> dict[str, Any]:
    r = client.post("/v1/rigs", files={"file": (GODOT_R.name, GODOT_R.read_bytes())})
    assert r.status_code in (200, 201), r.text
    body: dict[str, Any] = r.json()
    return body


def _small_latencies(client: httpx.Client, body: dict[str, Any], n: int) -> tuple[list[float], list[int]]:
    latencies, statuses = [], []
    for _ in range(n):
        t0 = time.monotonic()
        r = client.post("/v1/retarget", json=body)
        latencies.append(time.monotonic() - t0)
        statuses.append(r.status_code)
    return latencies, statuses


def test_a_flooding_tenant_does_not_lock_another_out(tmp_path: Path, tiny_model: Path) -> None:
    server = Server(
        tmp_path / "data",
        tiny_model,
        tmp_path / "server.log",
        env={"S2H_WORKERS": "2", "S2H_QUEUE_SIZE": "8", "S2H_REQUEST_TIMEOUT_S": "60"},
    )
    try:
        server.wait_ready()
        with http_client(server.base, "alice") as alice, http_client(server.base, "bob") as bob:
            flood_rig, small_rig = _register(alice), _register(bob)
            small = {"source_rig": small_rig["id"], "target_rig": small_rig["id"]}
            small["motion"] = clip(small_rig, SMALL_FRAMES)
            _small_latencies(bob, small, 3)  # warm: the workers hold the rig afterwards
            alone, statuses = _small_latencies(bob, small, SAMPLES)
            assert statuses == [200] * SAMPLES
            flood_body, stop = tmp_path / "flood.json", tmp_path / "stop"
            motion = clip(flood_rig, FLOOD_FRAMES)
            body = {"source_rig": flood_rig["id"], "target_rig": flood_rig["id"], "motion": motion}
            flood_body.write_bytes(json.dumps(body).encode())
            t0 = time.monotonic()
            r = alice.post("/v1/retarget", json=body)
            flood_task_s = time.monotonic() - t0
            assert r.status_code == 200, r.text
            command = [
                *(sys.executable, "-m", "tests.reliability.flood", server.base, KEYS["alice"]),
                *(str(flood_body), str(FLOOD_CLIENTS), "300", str(stop)),
            ]
            flooder = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE)
            try:
                time.sleep(3.0)  # the pool is full of alice's work
                assert server.proc.poll() is None and flooder.poll() is None
                during, statuses = _small_latencies(bob, small, SAMPLES)
                stop.touch()
                out, _ = flooder.communicate(timeout=120)
            finally:
                if flooder.poll() is None:
                    flooder.kill()
            report = json.loads(out)
    finally:
        server.stop()
    median_alone, median_during = statistics.median(alone), statistics.median(during)
    flood_statuses = report["statuses"]
    print(
        f"\nbob alone: median {median_alone * 1000:.0f} ms; during alice's flood ({FLOOD_CLIENTS} clients × "
        f"{FLOOD_FRAMES} frames, one task {flood_task_s:.2f} s): median {median_during * 1000:.0f} ms, "
        f"max {max(during) * 1000:.0f} ms, statuses {sorted(set(statuses))}; alice: {flood_statuses}"
    )
    assert statuses == [200] * SAMPLES, statuses
    assert median_during <= 4 * median_alone, (median_alone, median_during)
    assert flood_statuses.get("200", 0) > 0, flood_statuses  # alice is served too
    assert flood_statuses.get("429", 0) > 0, flood_statuses  # and held to her share
    assert set(flood_statuses) <= {"200", "429", "503"}, flood_statuses
    assert "Traceback" not in server.log_text()
